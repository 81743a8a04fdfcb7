"""A user's control law in a few lines: :class:`Law`, :class:`Param`, and laws named on a
command line as ``FILE.py:Class`` or ``module:Class``.

A :class:`Law` subclass declares its parameters once, as class attributes with their unit
and bounds (``kp = Param("V/N", 0.01, 100.0)``), and writes the scalar form's
``update(signals, active)`` (and ``reset()`` if it keeps state): the parameter space, its
point type (a frozen dataclass ``Class.Params``) and the :class:`~pso_mujoco.control.protocol.
ControlLaw` members come from the base class. Inside ``update`` the parameters are
attributes (``self.kp``), and so are ``self.period`` (s) and ``self.context``
(:class:`~pso_mujoco.control.protocol.LawContext`). The vector form (batch mode) is optional:
a law without one runs online, and batch mode refuses it in one line.

Pure Python: no mujoco (a law file that imports ``pso_mujoco`` gets the lazy top level).
"""

from __future__ import annotations

import copy
import dataclasses
import difflib
import hashlib
import importlib
import importlib.util
import inspect
import math
import os
import sys
from typing import ClassVar

from pso_mujoco.control.controller import CONTROLLERS, ControllerPreset
from pso_mujoco.control.protocol import ControlLaw, LawContext, ScalarLaw, Signals, VectorLaw
from pso_mujoco.control.types import ParameterSpace
from pso_mujoco.model.params import _unknown_name_message

__all__ = ["Law", "Param", "batch_refusal", "controller_law", "has_vector_form", "is_law_spec",
           "resolve_controller", "law_identity", "law_label", "load_law"]


@dataclasses.dataclass(frozen=True)
class Param:
    """One tunable parameter of a :class:`Law`: its unit and the tuner's box."""

    unit: str  # e.g. "V/N"
    lower: float  # the box's lower bound, in ``unit`` (> 0 for a log-space search)
    upper: float  # the box's upper bound, in ``unit``

    def __post_init__(self) -> None:
        if not (math.isfinite(self.lower) and math.isfinite(self.upper)
                and self.lower < self.upper):
            raise ValueError(f"Param bounds must be finite with lower < upper, got "
                             f"[{self.lower!r}, {self.upper!r}]")


def _point_type(cls: type, names: tuple[str, ...]) -> type:
    """The frozen dataclass of a law's parameters, ``cls.Params`` (picklable by name)."""

    def from_array(kind, values):
        return kind(*(float(v) for v in values))

    def as_tuple(self) -> tuple[float, ...]:
        return tuple(getattr(self, name) for name in names)

    point = dataclasses.make_dataclass(
        "Params", [(name, float) for name in names], frozen=True,
        namespace={"from_array": classmethod(from_array), "as_tuple": as_tuple,
                   "__doc__": f"The parameters of {cls.__qualname__} ({', '.join(names)})."})
    point.__module__ = cls.__module__
    point.__qualname__ = f"{cls.__qualname__}.Params"
    return point


class Law:
    """Base class of a user's force law inside the error band (module doc).

    Subclasses declare ``Param`` class attributes and define ``update(self, s, active)``
    returning the voltage (V) for the tick's :class:`Signals` ``s``; ``reset(self)`` clears
    their state (called when the controller resets, before the first tick). Bumpless entry
    (``active`` turning on) is the law's to handle. Define ``vector(self, context, n)``
    too (a :class:`VectorLaw`) for batch mode.
    """

    parameters: ClassVar[ParameterSpace]
    vectorised: ClassVar[bool] = False  # True where the subclass defines vector()
    context: LawContext
    period: float  # s, the control period (set in the scalar form)

    def __init_subclass__(cls, **kwargs) -> None:
        super().__init_subclass__(**kwargs)
        params = {}
        for base in reversed(cls.__mro__):
            params.update({name: value for name, value in vars(base).items()
                           if isinstance(value, Param)})
        if not params:
            raise TypeError(f"{cls.__qualname__}: a Law declares its parameters as class "
                            "attributes, e.g. kp = Param('V/N', 0.01, 100.0)")
        names = tuple(params)
        cls.Params = _point_type(cls, names)
        cls.parameters = ParameterSpace(
            names=names, units=tuple(p.unit for p in params.values()),
            lower=tuple(float(p.lower) for p in params.values()),
            upper=tuple(float(p.upper) for p in params.values()), type=cls.Params)
        cls.vectorised = cls.vector is not Law.vector

    # --- ControlLaw ---
    def scalar(self, context: LawContext) -> ScalarLaw:
        """A copy of this law as one plant's form: parameters, period and state its own."""
        form = copy.copy(self)
        form.context = context
        form.period = context.period
        form.set_params(self.parameters.lower)  # a point of the box until the tuner's
        form.reset()
        return form

    def vector(self, context: LawContext, n: int) -> VectorLaw:
        raise ValueError(batch_refusal(self))

    # --- ScalarLaw ---
    def set_params(self, values) -> None:
        names = self.parameters.names
        values = tuple(float(v) for v in values)
        if len(values) != len(names):
            raise ValueError(f"{type(self).__qualname__}: parameters {', '.join(names)} "
                             f"must be {len(names)} values, got {list(values)!r}")
        for name, value in zip(names, values, strict=True):
            setattr(self, name, value)

    def reset(self) -> None:
        """Start afresh (a law with state overrides this)."""

    def update(self, s: Signals, active: bool) -> float:
        raise NotImplementedError(f"{type(self).__qualname__} must define "
                                  "update(self, s, active) -> volts")

    def state(self) -> dict[str, float]:
        """The law's float state variables (its attributes other than the parameters)."""
        skip = {*self.parameters.names, "period"}
        return {name: value for name, value in vars(self).items()
                if name not in skip and isinstance(value, float)}

    # --- identity: the study key and the summary read repr ---
    def _settings(self) -> dict:
        skip = {*self.parameters.names, "context", "period"}
        return {k: v for k, v in sorted(vars(self).items()) if k not in skip}

    def __repr__(self) -> str:
        settings = ", ".join(f"{k}={v!r}" for k, v in self._settings().items())
        return f"{type(self).__qualname__}({settings})"

    def __eq__(self, other) -> bool:
        return type(other) is type(self) and other._settings() == self._settings()

    def __hash__(self) -> int:
        return hash(repr(self))

    def __reduce_ex__(self, protocol):
        # A law from a FILE.py is no importable module's: a spawned worker (a study's) loads
        # the file again by its path, and gets this law's settings.
        path = _PATHS.get(type(self).__module__)
        if path is None:
            return object.__reduce_ex__(self, protocol)
        return _rebuild, (path, type(self).__qualname__, dict(vars(self)))


def has_vector_form(law: ControlLaw) -> bool:
    """False for a :class:`Law` that defines no vector form (batch mode refuses it)."""
    return not isinstance(law, Law) or law.vectorised


def batch_refusal(law: ControlLaw) -> str:
    """The one line batch mode gives a law without a vector form."""
    name = type(law).__qualname__
    return (f"controller {name}: mode='batch' needs the law's vector form, vector(context, "
            f"n); {name} has only its scalar form (run it online)")


# --- laws named on a command line ---------------------------------------------------------
#: Module names of the law files loaded, to their paths (the label names the file).
_FILES: dict[str, str] = {}
#: ... and to their absolute paths (a worker process loads the file from there).
_PATHS: dict[str, str] = {}


def _rebuild(path: str, qualname: str, state: dict) -> Law:
    """A law loaded from ``path`` (FILE.py) with ``state``: Law.__reduce_ex__'s inverse."""
    kind = getattr(_module(f"{path}:{qualname}", path), qualname)
    law = kind.__new__(kind)
    vars(law).update(state)
    return law


def is_law_spec(text: str) -> bool:
    """``FILE.py:Class`` or ``module:Class`` (a preset name has no colon)."""
    return ":" in text


def _module(spec: str, where: str):
    if where.endswith(".py"):
        path = os.path.abspath(where)
        if not os.path.isfile(path):
            raise ValueError(f"controller {spec!r}: no file {where!r}")
        name = "pso_mujoco_user_law_" + hashlib.sha256(path.encode()).hexdigest()[:12]
        if name not in sys.modules:
            loader = importlib.util.spec_from_file_location(name, path)
            module = importlib.util.module_from_spec(loader)
            sys.modules[name] = module  # dataclasses and pickle look classes up here
            try:
                loader.loader.exec_module(module)
            except Exception as error:
                del sys.modules[name]
                raise ValueError(f"controller {spec!r}: {where} raised "
                                 f"{type(error).__name__}: {error}") from None
            _FILES[name] = where
            _PATHS[name] = path
        return sys.modules[name]
    try:
        return importlib.import_module(where)
    except ImportError as error:
        raise ValueError(f"controller {spec!r}: cannot import module {where!r} ({error}); "
                         "expected FILE.py:Class or module:Class") from None


def load_law(spec: str) -> ControlLaw:
    """The law ``FILE.py:Class`` or ``module:Class`` names, made with no arguments."""
    where, _, name = spec.rpartition(":")
    if not where or not name.isidentifier():
        raise ValueError(f"controller {spec!r}: expected FILE.py:Class or module:Class")
    module = _module(spec, where)
    kind = getattr(module, name, None)
    if not isinstance(kind, type):
        classes = [n for n, v in vars(module).items() if isinstance(v, type)]
        close = difflib.get_close_matches(name, classes, n=1)
        hint = f": did you mean {close[0]!r}?" if close else ""
        raise ValueError(f"controller {spec!r}: {where} has no class {name!r}{hint}")
    try:
        law = kind()
    except Exception as error:
        raise ValueError(f"controller {spec!r}: {name}() raised {type(error).__name__}: "
                         f"{error}") from None
    return _check_law(law, f"controller {spec!r}")


def law_label(law: ControlLaw) -> str:
    """A law's name in summaries and tables: ``FILE.py:Class`` or ``module:Class``."""
    kind = type(law)
    module = _FILES.get(kind.__module__, kind.__module__)
    main = sys.modules.get("__main__")
    if module == "__main__" and getattr(main, "__file__", None):  # a script's own law
        module = os.path.relpath(main.__file__)
    return f"{module}:{kind.__qualname__}"


def law_identity(law: ControlLaw) -> dict:
    """What identifies a user's law in a study run's key: its class, repr and source."""
    try:
        source = inspect.getsource(sys.modules[type(law).__module__])
    except (OSError, TypeError, KeyError):
        source = ""
    return {"class": law_label(law), "repr": repr(law),
            "source_sha256": hashlib.sha256(source.encode()).hexdigest()}


def _check_law(value, what: str) -> ControlLaw:
    if isinstance(value, type):
        raise ValueError(f"{what}: got the class {value.__qualname__}; give an instance "
                         f"({value.__qualname__}())")
    if not (isinstance(getattr(value, "parameters", None), ParameterSpace)
            and callable(getattr(value, "scalar", None))):
        raise ValueError(f"{what} must be a preset name, FILE.py:Class, module:Class or a "
                         f"control law (a pso_mujoco.Law), got {value!r}")
    return value


def controller_law(value) -> ControlLaw | None:
    """The user's law a controller value names (None for a preset name: the caller's
    registry checks it); ``FILE.py:Class`` and ``module:Class`` are loaded here, once."""
    if isinstance(value, str):
        return load_law(value) if is_law_spec(value) else None
    return _check_law(value, "controller")


def resolve_controller(value) -> ControllerPreset:
    """A controller, as the job and the studies take it (the one rule): a preset of
    CONTROLLERS by name (a "did you mean" on a typo), or a user's law (an object,
    ``FILE.py:Class`` or ``module:Class``) with the bang-bang envelope, tuned, its
    identity (class, repr, source's hash) kept for a study run's key."""
    law = controller_law(value)
    if law is None:
        if value not in CONTROLLERS:
            raise ValueError(_unknown_name_message("controller", value, CONTROLLERS))
        return CONTROLLERS[value]
    label = law_label(law)
    return ControllerPreset(name=label, law=law, bang_bang=True, tuned=True,
                            description=f"bang-bang + the PSO-tuned {label}",
                            identity=law_identity(law))
