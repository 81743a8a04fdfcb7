"""The hybrid controller and the grip cycle in C, inside the physics step (``native_control.c``).

The C callback is the twin of the Python reference (:mod:`pso_mujoco.control.controller`,
:mod:`pso_mujoco.control.cycle`, :class:`~pso_mujoco.evaluate.online.InStepControl`,
:class:`~pso_mujoco.evaluate.batch.BatchEvaluator`'s loop), operation for operation:
the tests hold the two to bit-identical ticks, metrics and trajectories. It is built with
the motor's machinery (:mod:`pso_mujoco.model.native.build`: the installed MuJoCo's
headers, ``-ffp-contract=off``, a cache keyed by the MuJoCo version and the source's hash)
and installed with ``mujoco.set_mjcb_control`` as a ctypes pointer, so it holds no GIL and
runs inside ``mujoco.batch`` threads.

**Where the state lives.** Each simulation's controller, law, cycle and particle live in
its ``mjData.userdata`` as the doubles of the C struct ``pso_state`` (:data:`FIELDS`, read
from the C source, so the two cannot disagree): nothing global, so many simulations step
at once on several threads. A :class:`~pso_mujoco.model.plant.Plant` reserves the room
(``SceneConfig.userdata``, by default :data:`~pso_mujoco.model.scene.CONTROLLER_USERDATA`,
however the plant is built; with less, "auto" runs Python and warns; MuJoCo's physics never
reads userdata: the trajectories are the same with any size). A simulation is the controller's
while ``userdata[0]`` holds :data:`TAG`.

**What it covers.** The paper's :class:`~pso_mujoco.control.Impedance` law (indirect and
direct), with or without bang-bang, any :class:`~pso_mujoco.control.ControllerConfig` and
:class:`~pso_mujoco.control.cycle.GripCycle` (force limit, load-cell plausibility, travel
guards, retreat), ideal sensors, no faults. :func:`coverage` says why anything else (a user's
:class:`~pso_mujoco.control.ControlLaw`, realistic sensors, whose noise comes from a
numpy Generator, fault injection) runs on the Python path; the evaluators choose it
automatically and say so (``evaluator.control_code``, ``evaluator.control_code_reason``).

**mj_resetData zeroes userdata.** :meth:`Plant.reset_open` keeps it. MuJoCo's own reset
inside a step (a bad-qacc or bad-qvel warning) wipes it, tag included, and the C
controller stops: online, :class:`NativeInStepControl` restores the step chunk's start and
runs that chunk again on the Python path (which keeps its state through the reset),
then goes on in C; in swarm mode that simulation's cycle runs again on the numpy loop.
Both give what the Python path gives (tested). The one thing that differs: MuJoCo's
warning counters count the re-run chunk's warnings twice (only "did it warn" is read).
"""

from __future__ import annotations

import contextlib
import ctypes
import re
import threading
import warnings
from collections.abc import Iterator, Mapping
from pathlib import Path

import mujoco
import numpy as np

from pso_mujoco import firmware
from pso_mujoco.control import (
    ControlLaw,
    HybridForceController,
    Impedance,
    ScalarHybridForceController,
)
from pso_mujoco.control.cycle import CycleMetrics, GripCycleRunner, Phase, ScalarGripCycleRunner
from pso_mujoco.control.protocol import _check_params
from pso_mujoco.control.sensors import SensorModel
from pso_mujoco.control.servo import _smoothing
from pso_mujoco.control.types import IMPEDANCE_SPACE, Trace
from pso_mujoco.model import callbacks
from pso_mujoco.model.native import build as _build
from pso_mujoco.model.native.build import CannotChain, NativeUnavailable
from pso_mujoco.model.params import _unknown_name_message
from pso_mujoco.model.plant import NAMES
from pso_mujoco.model.scene import current_address

__all__ = ["CONTROL_CODES", "FIELDS", "SIZE", "SLOT", "TAG", "CannotChain",
           "NativeInStepControl", "NativeUnavailable", "choose", "coverage", "installed",
           "library", "unavailable_reason"]

#: What ``control_code`` may ask for: the C controller where it covers the configuration,
#: C or an error, or the Python reference.
CONTROL_CODES = ("auto", "c", "python")
#: userdata[0] of a simulation the C controller owns ("PSOc" as an integer; exact).
TAG = float(int.from_bytes(b"PSOc", "big"))
SOURCE = Path(__file__).with_name("native_control.c")
DEFINES = {"PSO_CONTROL_TAG": TAG}
#: The integration state: what a chunk's snapshot holds (userdata included).
STATE = mujoco.mjtState.mjSTATE_INTEGRATION

_ONLINE, _SWARM = 1.0, 2.0
_FORMS = {"indirect": 1.0, "direct": 2.0}
_DONE = int(Phase.DONE)


def _structs(*sources: str) -> dict[str, list[tuple[str, str]]]:
    """Every ``typedef struct { type name; ... } name;`` of the C sources: (type, name)."""
    structs = {}
    for source in sources:
        text = re.sub(r"/\*.*?\*/", "", source, flags=re.DOTALL)
        for body, name in re.findall(r"typedef struct\s*\w*\s*\{([^{}]*)\}\s*(\w+);", text):
            structs[name] = re.findall(r"^\s*(\w+)\s+(\w+);", body, flags=re.MULTILINE)
    return structs


def _fields(source: str, *headers: str) -> tuple[str, ...]:
    """``pso_state``'s doubles in order, the nested structs (the core's) expanded: the
    state is doubles only, so a field's slot is its index (the library checks the count)."""
    block = source.split("/* BEGIN STATE", 1)[1].split("/* END STATE", 1)[0]
    structs = _structs(*headers, block)

    def expand(name: str) -> list[str]:
        out = []
        for kind, field in structs[name]:
            if kind == "double":
                out.append(field)
            elif kind in structs:
                out.extend(expand(kind))
            else:
                raise ValueError(f"{name}.{field}: a {kind}; the state holds doubles only")
        return out

    return tuple(expand("pso_state"))


#: The fields of ``pso_state``, in order: the doubles at the start of userdata.
FIELDS = _fields(SOURCE.read_text(), firmware.CORE_HEADER.read_text())
SLOT = {name: index for index, name in enumerate(FIELDS)}
#: Doubles of userdata the C controller needs.
SIZE = len(FIELDS)

#: mjfGeneric: void (*)(const mjModel*, mjData*).
ControlPointer = ctypes.CFUNCTYPE(None, ctypes.c_void_p, ctypes.c_void_p)


class _CallableControl(ControlPointer):
    """The C callback's pointer, also callable from Python with MjModel and MjData, so a
    Python dispatcher that displaced it (callbacks.control_owner) can chain into it."""

    _flags_ = ControlPointer._flags_
    _restype_ = ControlPointer._restype_
    _argtypes_ = ControlPointer._argtypes_

    def __call__(self, m, d):
        if isinstance(m, mujoco.MjModel):
            m, d = ctypes.c_void_p(m._address), ctypes.c_void_p(d._address)
        return ControlPointer.__call__(self, m, d)


class _Library(_build.ChainedLibrary):
    def __init__(self, path: Path) -> None:
        super().__init__(path, set_previous="pso_control_set_previous")
        size = self.cdll.pso_control_state_size
        size.restype = ctypes.c_int
        if size() != SIZE:
            raise OSError(f"{path.name}: state of {size()} doubles, the source parses as {SIZE}")
        self.control = _CallableControl(("pso_control", self.cdll))
        self.tick = self.cdll.pso_control_tick
        self.tick.argtypes = [ctypes.c_void_p, ctypes.c_double, ctypes.c_double, ctypes.c_int]
        self.tick.restype = ctypes.c_double


_LOCK = threading.Lock()
_LOADER = _build.Loader(SOURCE, DEFINES, make=_Library, error=NativeUnavailable,
                        what="the C controller", fallback="the Python controller",
                        sources=firmware.CORE_SOURCES, includes=(firmware.DIR,))


def library() -> _Library:
    """The C controller library, built (first use) and loaded; NativeUnavailable if not."""
    return _LOADER.get()


def unavailable_reason() -> str | None:
    """None if the C controller is there (building it on first use), else the one-line why."""
    return _LOADER.unavailable_reason()


@contextlib.contextmanager
def installed() -> Iterator[_Library]:
    """The C controller as ``mjcb_control`` for the block (counted: nested blocks share it).

    Chains to the C callback installed before; :class:`CannotChain` (nothing changed) if
    a Python one is installed. What was there is put back when the last block leaves,
    unless somebody replaced the C callback meanwhile.
    """
    lib = library()
    with _LOCK:
        if lib.installs == 0:
            current = mujoco.get_mjcb_control()
            if current is not lib.control:  # else: left in place by a dispatcher: keep its chain
                if current is not None and not isinstance(current, ctypes._CFuncPtr):
                    raise CannotChain(f"a Python mjcb_control ({current!r}) is installed; the C "
                                      "controller cannot chain to it")
                lib.chain_to(current)
                mujoco.set_mjcb_control(lib.control)
        lib.installs += 1
    try:
        yield lib
    finally:
        with _LOCK:
            lib.installs -= 1
            if lib.installs == 0 and mujoco.get_mjcb_control() is lib.control:
                mujoco.set_mjcb_control(lib.previous[0])
                lib.chain_to(None)


# --- which path ------------------------------------------------------------------------
def coverage(*, law: ControlLaw, sensors: SensorModel = SensorModel(),
             faults: object = None) -> str | None:
    """None where the C controller covers the configuration, else why not (one line)."""
    if type(law) is not Impedance:
        return (f"the control law {type(law).__name__} is not the paper's Impedance: it runs "
                "in Python")
    if not sensors.is_ideal:
        return ("sensor realism (noise from a numpy Generator, filter, encoder counts) runs "
                "in Python")
    if faults:
        return "fault injection runs in Python"
    return None


def choose(requested: str, *, law: ControlLaw, sensors: SensorModel = SensorModel(),
           faults: object = None, model: mujoco.MjModel | None = None
           ) -> tuple[str, str | None]:
    """(code, why auto fell back) for an evaluator: "c" or "python", and None or the reason.

    ``requested`` "c" insists: ValueError where the configuration is not covered,
    :class:`NativeUnavailable` where the library is not there.
    """
    if requested not in CONTROL_CODES:
        raise ValueError(_unknown_name_message("control_code", requested, CONTROL_CODES))
    if requested == "python":
        return "python", None
    reason = coverage(law=law, sensors=sensors, faults=faults)
    if reason is None and model is not None and model.nuserdata < SIZE:
        reason = (f"the model reserves {model.nuserdata} doubles of mjData.userdata, the C "
                  f"controller needs {SIZE} (SceneConfig / Plant.make userdata=...)")
        if requested == "auto":  # a plant built without room: said out loud, never silent
            warnings.warn(f"control_code='auto' runs the Python controller: {reason}; give "
                          "control_code='python' to choose it", RuntimeWarning, stacklevel=3)
    if reason is not None:
        if requested == "c":
            raise ValueError(f"control_code='c': {reason}")
        return "python", reason
    reason = unavailable_reason()
    if reason is not None:
        if requested == "c":
            raise NativeUnavailable(reason)
        return "python", reason
    return "c", None


# --- the state block -------------------------------------------------------------------
def _slots(*names: str) -> np.ndarray:
    return np.array([SLOT[name] for name in names], dtype=np.intp)


def layout(model: mujoco.MjModel, ratio: int) -> dict[str, float]:
    """The model's addresses the callback reads and writes."""
    motor = int(model.actuator(NAMES.motor).id)
    return {"ratio": float(ratio),
            "force_adr": float(model.sensor_adr[model.sensor(NAMES.load_cell).id]),
            "angle_adr": float(model.sensor_adr[model.sensor(NAMES.encoder).id]),
            "motor": float(motor), "current_adr": float(current_address(model, motor)),
            "travel_adr": float(model.jnt_qposadr[model.joint(NAMES.carriage).id])}


def configuration(controller: ScalarHybridForceController | HybridForceController,
                  runner: ScalarGripCycleRunner | GripCycleRunner,
                  law: Impedance) -> dict[str, float]:
    """The constants of a controller and its cycle, as the Python reference computed them
    (its smoothing coefficients from math.exp included)."""
    cfg, cycle = controller.config, runner.cycle
    return {
        "period": cfg.control_period, "supply": cfg.supply_voltage,
        "error_upper": cfg.error_upper, "error_lower": cfg.error_lower,
        "bang_bang": float(cfg.bang_bang), "kp": cfg.kp, "kd": cfg.kd,
        "force_limit": cfg.force_limit, "force_rate_bound": cfg.force_rate_bound,
        "glitch_hold": float(cfg.glitch_hold), "a_velocity": controller._a_velocity,
        "gear": controller.gear, "form": _FORMS[law.form],
        "a_error": _smoothing(law.error_cutoff, cfg.control_period),
        "force_command": cycle.force_command, "open_position": cycle.open_position,
        "hold_time": cycle.hold_time, "close_timeout": cycle.close_timeout,
        "open_timeout": cycle.open_timeout, "open_tolerance": cycle.open_tolerance,
        "rest_speed": cycle.rest_speed, "max_travel": runner._max_travel,
        "search_travel": runner._search_travel, "contact_threshold": cycle.contact_threshold,
    }


#: State shared by both runner forms: (slot, attribute, type). The controller's envelope:
_CONTROLLER = (("force_mode", "force_mode", bool), ("position_target", "position_target", float),
               ("in_band", "in_band", bool), ("tripped", "tripped", bool),
               ("diverged", "diverged", bool), ("speed", "speed", float),
               ("last_angle", "last_angle", float), ("error", "error", float),
               ("voltage", "voltage", float), ("accepted", "accepted", float),
               ("ceiling", "ceiling", float), ("held", "held", int),
               ("glitch", "glitch", bool), ("glitches", "glitches", int),
               ("arming", "arming", int))
_RUNNER = (("phase", "phase", int), ("phase_time", "phase_time", float),
           ("command", "command", float), ("stop", "stop", int),
           ("retreating", "_retreating", bool), ("ise", "_ise", float),
           ("close_ise", "_close_ise", float), ("peak", "_peak", float),
           ("max_error", "_max_error", float), ("force_ticks", "_force_ticks", int),
           ("bangbang_ticks", "_bangbang_ticks", int), ("reached", "_reached", bool),
           ("cycle_glitches", "_glitches", int))
_INDIRECT = (("active", "active", bool), ("anchor", "anchor", float),
             ("offset", "offset", float), ("offset_rate", "offset_rate", float))
_DIRECT = (("law_error", "error", float), ("law_error_rate", "error_rate", float),
           ("law_error_accel", "error_accel", float))
_PARAMS = (("mass", "mass", float), ("damping", "damping", float),
           ("stiffness", "stiffness", float))


def _scalar_table(runner: ScalarGripCycleRunner):
    controller = runner.controller
    law = controller.law
    law_fields = _DIRECT if hasattr(law, "error_accel") else _INDIRECT
    return ([(controller, f) for f in _CONTROLLER] + [(runner, f) for f in _RUNNER]
            + [(law, f) for f in law_fields + _PARAMS])


def load_scalar(ud: np.ndarray, runner: ScalarGripCycleRunner) -> None:
    """The Python runner's, controller's and law's state into one userdata block."""
    for owner, (slot, attribute, _) in _scalar_table(runner):
        ud[SLOT[slot]] = float(getattr(owner, attribute))


def store_scalar(ud: np.ndarray, runner: ScalarGripCycleRunner) -> None:
    """One userdata block's state into the Python runner, controller and law."""
    for owner, (slot, attribute, kind) in _scalar_table(runner):
        setattr(owner, attribute, kind(ud[SLOT[slot]]))


def load_vector(ud: np.ndarray, runner: GripCycleRunner) -> None:
    """The vectorised runner's state (n simulations) into userdata rows (n, nuserdata)."""
    controller = runner.controller
    law = controller.law
    for slot, attribute, _ in _CONTROLLER:
        ud[:, SLOT[slot]] = getattr(controller, attribute)
    for slot, attribute, _ in _RUNNER:
        ud[:, SLOT[slot]] = getattr(runner, attribute)
    for slot, attribute, _ in _INDIRECT + _DIRECT:
        ud[:, SLOT[slot]] = getattr(law, attribute)
    ud[:, _slots("mass", "damping", "stiffness")] = law.params


def write(ud: np.ndarray, values: Mapping[str, float]) -> None:
    """Named values into a userdata block (or, broadcast, into rows)."""
    for name, value in values.items():
        ud[..., SLOT[name]] = value


# --- online: views of one plant's userdata ----------------------------------------------
class _Field:
    """A state variable: the userdata slot while the C controller runs, else the Python
    object's attribute."""

    def __init__(self, slot: str, kind: type, attribute: str | None = None) -> None:
        self.slot, self.kind, self.attribute = SLOT[slot], kind, attribute or slot

    def __get__(self, view, owner=None):
        if view is None:
            return self
        if view._control.active:
            return self.kind(view._ud[self.slot])
        return getattr(view._python, self.attribute)

    def __set__(self, view, value) -> None:
        if view._control.active:
            view._ud[self.slot] = value
        else:
            setattr(view._python, self.attribute, value)


class NativeController:
    """:class:`~pso_mujoco.control.ScalarHybridForceController`'s members over userdata."""

    def __init__(self, control: NativeInStepControl, python: ScalarHybridForceController):
        self._control, self._python = control, python
        self._ud = control._ud
        self.config, self.gear, self.parameters = python.config, python.gear, python.parameters

    def _live(self) -> bool:
        return self._control.active

    force_mode = _Field("force_mode", bool)
    position_target = _Field("position_target", float)
    in_band = _Field("in_band", bool)
    tripped = _Field("tripped", bool)
    diverged = _Field("diverged", bool)
    speed = _Field("speed", float)
    last_angle = _Field("last_angle", float)
    error = _Field("error", float)
    voltage = _Field("voltage", float)
    accepted = _Field("accepted", float)
    ceiling = _Field("ceiling", float)
    held = _Field("held", int)
    glitch = _Field("glitch", bool)
    glitches = _Field("glitches", int)
    arming = _Field("arming", int)

    def set_params(self, values) -> None:
        if not self._live():
            self._python.set_params(values)
            return
        self._ud[_PARAM_SLOTS] = [float(v) for v in _check_params(values, 3,
                                                                    IMPEDANCE_SPACE.names)]

    def reset(self, angle: float) -> None:
        if not self._live():
            self._python.reset(angle)
            return
        ud = self._ud
        ud[SLOT["last_angle"]] = float(angle)
        ud[_RESET_SLOTS] = 0.0
        ud[SLOT["ceiling"]] = np.nan
        ud[SLOT["arming"]] = float(self.config.glitch_hold)

    def clear_trip(self) -> None:
        if not self._live():
            self._python.clear_trip()
            return
        self._ud[_TRIP_SLOTS] = 0.0

    def rearm(self) -> None:
        if not self._live():
            self._python.rearm()
            return
        self._ud[SLOT["held"]] = 0.0
        self._ud[SLOT["arming"]] = float(self.config.glitch_hold)


_PARAM_SLOTS = _slots("mass", "damping", "stiffness")
#: ScalarHybridForceController.reset: speed, error, voltage 0; the flags, the plausibility
#: check's state (its ceiling nan and arming glitch_hold, written apart) and the law's.
_RESET_SLOTS = _slots("speed", "error", "voltage", "in_band", "tripped", "diverged", "accepted",
                      "held", "glitch", "glitches", "active", "anchor", "offset", "offset_rate",
                      "law_error", "law_error_rate", "law_error_accel")
_TRIP_SLOTS = _slots("tripped", "diverged")
#: ScalarGripCycleRunner._clear: the metrics.
_CLEAR_SLOTS = _slots("ise", "close_ise", "peak", "max_error", "force_ticks", "bangbang_ticks",
                      "reached", "cycle_glitches")


class NativeRunner:
    """:class:`~pso_mujoco.control.cycle.ScalarGripCycleRunner`'s members over userdata."""

    def __init__(self, control: NativeInStepControl, python: ScalarGripCycleRunner,
                 controller: NativeController) -> None:
        self._control, self._python = control, python
        self._ud = control._ud
        self.cycle, self.controller = python.cycle, controller

    def _live(self) -> bool:
        return self._control.active

    phase = _Field("phase", int)
    phase_time = _Field("phase_time", float)
    command = _Field("command", float)
    stop = _Field("stop", int)

    @property
    def done(self) -> bool:
        return self.phase == _DONE

    def start(self) -> None:
        if not self._live():
            self._python.start()
            return
        ud = self._ud
        ud[_CLEAR_SLOTS] = 0.0
        ud[_START_SLOTS] = 0.0  # phase OPENING, phase_time, stop, retreating, force_mode, command
        ud[SLOT["position_target"]] = self.cycle.open_position

    def retreat(self) -> None:
        if not self._live():
            self._python.retreat()
            return
        ud = self._ud
        ud[_RETREAT_SLOTS] = 0.0  # phase OPENING, phase_time, force_mode, command
        ud[SLOT["retreating"]] = 1.0
        ud[SLOT["position_target"]] = self.cycle.open_position

    def metrics(self) -> CycleMetrics:
        if not self._live():
            return self._python.metrics()
        ud = self._ud
        ticks = max(float(ud[SLOT["force_ticks"]]), 1.0)
        return CycleMetrics(
            ise=np.array([float(ud[SLOT["ise"]])]),
            close_ise=np.array([float(ud[SLOT["close_ise"]])]),
            peak_force=np.array([float(ud[SLOT["peak"]])]),
            max_abs_error=np.array([float(ud[SLOT["max_error"]])]),
            bangbang_fraction=np.array([float(ud[SLOT["bangbang_ticks"]]) / ticks]),
            reached_band=np.array([bool(ud[SLOT["reached"]])]),
            tripped=np.array([bool(ud[SLOT["tripped"]])]),
            stop=np.array([int(ud[SLOT["stop"]])], dtype=np.int8),
            glitches=np.array([int(ud[SLOT["cycle_glitches"]])], dtype=np.int64))


_START_SLOTS = _slots("phase", "phase_time", "stop", "retreating", "force_mode", "command")
_RETREAT_SLOTS = _slots("phase", "phase_time", "force_mode", "command")
assert Phase.OPENING == 0  # what the zeros above write


class NativeTrace(Trace):
    """A :class:`~pso_mujoco.control.types.Trace` the C controller appends to: its rows are
    written by C through their address, its size lives in userdata while attached."""

    def __init__(self, capacity: int, ud: np.ndarray) -> None:
        self._ud, self._attached, self._size = ud, False, 0
        super().__init__(capacity)

    @property
    def size(self) -> int:
        return int(self._ud[SLOT["trace_size"]]) if self._attached else self._size

    @size.setter
    def size(self, value: int) -> None:
        if self._attached:
            self._ud[SLOT["trace_size"]] = value
        else:
            self._size = int(value)

    def attach(self) -> None:
        """Let the C controller append (the userdata block is owned)."""
        address = self._rows.ctypes.data
        size = self._size
        write(self._ud, {"trace_lo": float(address & 0xFFFFFFFF), "trace_hi": float(address >> 32),
                         "trace_capacity": float(len(self._rows)), "trace_size": float(size)})
        self._attached = True

    def detach(self) -> None:
        if self._attached:
            self._size = int(self._ud[SLOT["trace_size"]])
            self._attached = False
        _no_trace(self._ud)


def _no_trace(ud: np.ndarray) -> None:
    write(ud, {"trace_lo": 0.0, "trace_hi": 0.0, "trace_capacity": 0.0, "trace_size": 0.0})


class NativeInStepControl(callbacks.CallbackScope):
    """:class:`~pso_mujoco.evaluate.online.InStepControl` with the controller and cycle in C.

    Made from the Python control it stands in for (``python``: an InStepControl with ideal
    sensors, no faults and an :class:`~pso_mujoco.control.Impedance` runner), whose runner
    and controller hold the state outside the ``with`` block; inside it, the state lives in
    the plant's userdata and :attr:`runner` and :attr:`controller` read and write it there.
    :meth:`step` is the evaluator's way to step the plant (module docstring: a MuJoCo
    reset inside a step).
    """

    def __init__(self, python, *, law: Impedance) -> None:
        plant = python.plant
        if plant.model.nuserdata < SIZE:
            raise ValueError(f"the plant's model reserves {plant.model.nuserdata} doubles of "
                             f"userdata; the C controller needs {SIZE}")
        self.python = python
        self.plant = plant
        self.ratio = python.ratio
        self.faults = None
        self._ud = plant.data.userdata  # a live view: the same memory for the data's life
        runner = python.runner
        self.controller = NativeController(self, runner.controller)
        self.runner = NativeRunner(self, runner, self.controller)
        self.trace: NativeTrace | None = None
        self._constants = {**layout(plant.model, self.ratio),
                           **configuration(runner.controller, runner, law), "mode": _ONLINE,
                           "last_tick": -1.0}
        self._snapshot = np.empty(mujoco.mj_stateSize(plant.model, STATE))

    def __enter__(self) -> NativeInStepControl:
        if not self.plant.active:
            raise RuntimeError("enter the Plant ('with plant:') before its InStepControl")
        if self.active:
            raise RuntimeError(f"this {type(self).__name__} is already entered")
        ud = self._ud
        if ud[0] == TAG:
            raise RuntimeError(f"a mjcb_control handler is already installed for "
                               f"{self.plant.data._address!r}")
        stack = contextlib.ExitStack()
        stack.enter_context(installed())  # CannotChain: nothing changed
        self._own()
        self.python._countdown = 0
        ud[SLOT["countdown"]] = 0.0
        stack.callback(self._release)
        self._open(stack)
        return self

    def _own(self) -> None:
        """The Python objects' state and the constants into userdata; the tag last."""
        ud = self._ud
        write(ud, self._constants)
        load_scalar(ud, self.python.runner)
        ud[SLOT["countdown"]] = float(self.python._countdown)
        if self.trace is not None:
            self.trace.attach()
        else:
            _no_trace(ud)
        ud[0] = TAG

    def _release(self) -> None:
        """Userdata's state back into the Python objects; the block no longer owned."""
        ud = self._ud
        if self.trace is not None:
            self.trace.detach()
        store_scalar(ud, self.python.runner)
        self.python._countdown = int(ud[SLOT["countdown"]])
        ud[0] = 0.0

    def record(self, capacity: int | None) -> Trace | None:
        """Record every control tick into a new bounded trace (None: stop recording)."""
        if self.trace is not None:
            self.trace.detach()
        self.trace = None if capacity is None else NativeTrace(capacity, self._ud)
        if self.trace is not None and self.active:
            self.trace.attach()
        return self.trace

    def step(self, n: int) -> None:
        """``plant.step(n)``, the controller in C; on the Python path again from the chunk's
        start where MuJoCo reset the data (and userdata) inside it."""
        plant = self.plant
        model, data = plant.model, plant.data
        mujoco.mj_getState(model, data, self._snapshot, STATE)
        plant.step(n)
        if self._ud[0] != TAG:
            self._rerun(n)

    def _rerun(self, n: int) -> None:
        plant, python = self.plant, self.python
        mujoco.mj_setState(plant.model, plant.data, self._snapshot, STATE)  # userdata back
        if self.trace is not None:
            self.trace.detach()
        store_scalar(self._ud, python.runner)
        python._countdown = int(self._ud[SLOT["countdown"]])
        python.trace = self.trace
        try:
            with callbacks.control_owner(plant.data, python._handler):
                plant.step(n)
        finally:
            python.trace = None
            self._own()


# --- swarm mode: the whole swarm inside mujoco.batch's steps ----------------------------
#: Control ticks per batch call in swarm mode: Python looks at the swarm between calls
#: only (which simulations are done); a simulation done within a call idles to its end.
SWARM_CHUNK_TICKS = 20

_METRIC_SLOTS = _slots("ise", "close_ise", "peak", "max_error", "force_ticks",
                       "bangbang_ticks", "reached", "tripped", "stop", "end_tick", "end_finite",
                       "end_warned", "unfinished", "cycle_glitches")


def run_swarm(evaluator, lanes, params) -> list:
    """:class:`~pso_mujoco.evaluate.batch.BatchEvaluator`'s cycles with the controller in C.

    Every simulation starts as the numpy loop starts it (``evaluator._begin``: the start
    state, the forward pass, the vectorised reference's reset, parameters and cycle start,
    whose state is then copied into each simulation's userdata, with the constants). The
    batch then steps :data:`SWARM_CHUNK_TICKS` control periods per call, the controller,
    the cycle and batch mode's supervisor in C (native_control.c, mode 2), until every
    cycle is frozen. A simulation MuJoCo reset (userdata wiped) or that raised runs again
    on the numpy loop. Each result is the numpy loop's, bit for bit (tests/test_batch.py,
    tests/test_native_control.py), so :func:`~pso_mujoco.evaluate.batch.run_sequential`'s.
    """
    from mujoco import batch as mjbatch

    from pso_mujoco.control.types import CycleResult, cycle_failure

    evaluator._begin(lanes, params)  # ideal sensors: no noise (native covers no other)
    batch, ud = lanes.batch, lanes.userdata
    layout_, config = evaluator._layout, evaluator.controller_config
    start = evaluator.start.time
    ud[:, :SIZE] = 0.0
    load_vector(ud, lanes.runner)
    write(ud, {**layout(evaluator.model, layout_.ratio),
               **configuration(lanes.controller, lanes.runner, evaluator.law),
               "mode": _SWARM, "max_ticks": float(evaluator._max_ticks), "last_tick": -1.0,
               "check": float(layout_.check), "trace_start": start})
    warnings_after_forward = batch.warning[..., 1].sum(axis=1)
    ud[:, SLOT["warnings_before"]] = warnings_after_forward
    ud[:, SLOT["warnings_prev"]] = warnings_after_forward
    ud[:, SLOT["angle_prev"]] = lanes.angle  # the encoder as the forward pass left it
    trace = evaluator._trace
    traced_from = 0 if trace is None else trace.size
    if trace is not None:
        address = trace._rows.ctypes.data
        write(ud[0], {"trace_lo": float(address & 0xFFFFFFFF), "trace_hi": float(address >> 32),
                      "trace_capacity": float(len(trace._rows)), "trace_size": float(trace.size)})
    ud[:, 0] = TAG
    fallback = np.zeros(lanes.n, dtype=bool)
    steps = SWARM_CHUNK_TICKS * layout_.ratio
    # Every cycle freezes by max_ticks (one step more than its ticks' steps): the bound is
    # a guard only; a simulation still running past it runs again on the numpy loop.
    calls = -(-(evaluator._max_ticks * layout_.ratio + 1) // steps) + 1
    ids = None
    try:
        with installed():
            for _ in range(calls):
                try:
                    batch.step(ids, steps)
                except mjbatch.SimulationError as err:
                    fallback[err.ids] = True
                fallback |= ud[:, 0] != TAG  # MuJoCo reset it: userdata wiped
                running = (ud[:, SLOT["frozen"]] == 0.0) & ~fallback
                if not running.any():
                    break
                ids = np.flatnonzero(running).astype(np.int32)
            else:
                fallback |= running
    finally:
        ud[:, 0] = 0.0
    values = ud[:, _METRIC_SLOTS].T.copy()
    (ise, close_ise, peak, max_error, force_ticks, bangbang_ticks, reached, tripped, stop,
     end_tick, finite, warned, unfinished, glitches) = values
    metrics = CycleMetrics(ise=ise, close_ise=close_ise, peak_force=peak,
                           max_abs_error=max_error,
                           bangbang_fraction=bangbang_ticks / np.maximum(force_ticks, 1.0),
                           reached_band=reached != 0.0, tripped=tripped != 0.0,
                           stop=stop.astype(np.int8), glitches=glitches.astype(np.int64))
    period = config.control_period
    results = []
    for i, item in enumerate(params):
        failed = cycle_failure(supervisor="cycle did not finish" if unfinished[i] else "",
                               finite=bool(finite[i]), warned=bool(warned[i]),
                               tripped=bool(tripped[i]))
        results.append(CycleResult.from_metrics(metrics, params=item, failed=failed,
                                                start_time=start,
                                                duration=float(end_tick[i] * period), index=i))
    if trace is not None:
        trace.size = traced_from if fallback[0] else int(ud[0, SLOT["trace_size"]])
        _no_trace(ud[0])
    if fallback.any():  # those cycles again, on the numpy loop
        again = np.flatnonzero(fallback)
        numpy_lanes = evaluator._lanes_for(len(again), native=False)
        if lanes.spring is not None:
            numpy_lanes.set_objects([lanes.objects[i] for i in again])
        redone = evaluator._run_numpy(numpy_lanes, [params[i] for i in again],
                                      trace=trace if fallback[0] else None)
        for i, result in zip(again, redone, strict=True):
            results[i] = result
    return results
