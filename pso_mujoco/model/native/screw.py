"""The lead screw's friction callbacks in C (``screw.c``), built at first use, via ctypes.

The C twin of :mod:`pso_mujoco.model.screw` (the reference, where the model is explained),
bit for bit (tested), built and cached like the motor callback
(:mod:`pso_mujoco.model.native.build`). :func:`screw_callback` installs the two raw C
callbacks, ``mjcb_act_bias`` (the friction) and ``mjcb_sensor`` (the thread's load), so
that MuJoCo calls them without the GIL: ``mujoco.batch`` and ``mujoco.rollout`` step
with them on several threads.

**Owners.** The C callbacks handle every actuator the scene builder tagged
(:data:`~pso_mujoco.model.screw.SCREW_TAG` in ``biasprm``) and every user sensor on one;
they need no mark at install (the friction is part of the model's physics, whichever
plant steps it). Anything else goes to the C callbacks installed before. They cannot
call a Python callback: :func:`screw_callback` refuses to displace one
(:class:`CannotChain`), and ``Plant`` then runs the Python reference. A Python
dispatcher installed on top chains into them (the pointers are callable from Python with
``MjModel``/``MjData``).
"""

from __future__ import annotations

import contextlib
import ctypes
import threading
from collections.abc import Iterator
from pathlib import Path

import mujoco

from pso_mujoco.model import screw as _screw
from pso_mujoco.model.native import build as _build
from pso_mujoco.model.native.build import CannotChain, NativeUnavailable

__all__ = ["CannotChain", "NativeUnavailable", "library", "screw_callback",
           "unavailable_reason"]

SOURCE = Path(__file__).with_name("screw.c")
DEFINES = {"PSO_SCREW_TAG": _screw.SCREW_TAG, "PSO_SLOT_TAG": _screw.SLOT_TAG,
           "PSO_SLOT_COULOMB": _screw.SLOT_COULOMB, "PSO_SLOT_FORWARD": _screw.SLOT_FORWARD,
           "PSO_SLOT_BACK": _screw.SLOT_BACK}

#: mjfAct: mjtNum (*)(const mjModel*, const mjData*, int).
BiasPointer = ctypes.CFUNCTYPE(ctypes.c_double, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_int)
#: mjfSensor: void (*)(const mjModel*, mjData*, int).
SensorPointer = ctypes.CFUNCTYPE(None, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_int)


def _addresses(m, d):
    if isinstance(m, mujoco.MjModel):
        return ctypes.c_void_p(m._address), ctypes.c_void_p(d._address)
    return m, d


class _CallableBias(BiasPointer):
    """The C act_bias pointer, also callable from Python with MjModel and MjData."""

    _flags_ = BiasPointer._flags_
    _restype_ = BiasPointer._restype_
    _argtypes_ = BiasPointer._argtypes_

    def __call__(self, m, d, actuator):
        return BiasPointer.__call__(self, *_addresses(m, d), int(actuator))


class _CallableSensor(SensorPointer):
    """The C sensor pointer, also callable from Python with MjModel and MjData."""

    _flags_ = SensorPointer._flags_
    _restype_ = SensorPointer._restype_
    _argtypes_ = SensorPointer._argtypes_

    def __call__(self, m, d, stage):
        return SensorPointer.__call__(self, *_addresses(m, d), int(stage))


class _Library(_build.ChainedLibrary):
    """The loaded library: the two installable pointers, chained to the ones displaced."""

    def __init__(self, path: Path) -> None:
        super().__init__(path, set_previous="pso_screw_set_previous", slots=2)
        self.bias = _CallableBias(("pso_screw_act_bias", self.cdll))
        self.sensor = _CallableSensor(("pso_screw_sensor", self.cdll))


_LOCK = threading.Lock()
_LOADER = _build.Loader(SOURCE, DEFINES, make=_Library, error=NativeUnavailable,
                        what="the C screw callbacks", fallback="the Python ones")
_SLOTS = ((mujoco.get_mjcb_act_bias, mujoco.set_mjcb_act_bias, "bias"),
          (mujoco.get_mjcb_sensor, mujoco.set_mjcb_sensor, "sensor"))


def library() -> _Library:
    """The C screw library, built (first use) and loaded; :class:`NativeUnavailable` if not."""
    return _LOADER.get()


def unavailable_reason() -> str | None:
    """None if the C callbacks are there (building them on first use), else the why."""
    return _LOADER.unavailable_reason()


@contextlib.contextmanager
def screw_callback(model: mujoco.MjModel | None = None) -> Iterator[list[int]]:
    """Install the C screw friction (``mjcb_act_bias`` and ``mjcb_sensor``) for the block;
    yields ``model``'s screw actuators (none without a model).

    Counted: nested blocks share one install. :class:`NativeUnavailable` if the library is
    not there, :class:`CannotChain` if a Python act_bias or sensor callback is installed
    (nothing changed). What was installed before is put back when the last block leaves,
    unless somebody replaced a C callback meanwhile.
    """
    lib = library()
    with _LOCK:
        if lib.installs == 0:
            current = [get() for get, _, _ in _SLOTS]
            ours = [getattr(lib, name) for _, _, name in _SLOTS]
            for callback, mine in zip(current, ours, strict=True):
                if (callback is not None and callback is not mine
                        and not isinstance(callback, ctypes._CFuncPtr)):
                    raise CannotChain(f"a Python MuJoCo callback ({callback!r}) is installed "
                                      "where the C screw friction goes; it cannot chain to it")
            if current != ours:  # else: left in place by a dispatcher: keep its chain
                lib.chain_to(*(None if c is m else c
                               for c, m in zip(current, ours, strict=True)))
                for (_, set_, _), mine in zip(_SLOTS, ours, strict=True):
                    set_(mine)
        lib.installs += 1
    try:
        yield [] if model is None else _screw.screw_actuators(model)
    finally:
        with _LOCK:
            lib.installs -= 1
            if lib.installs == 0:
                still = [get() is getattr(lib, name) for get, _, name in _SLOTS]
                for (_, set_, _), previous, ours in zip(_SLOTS, lib.previous, still,
                                                        strict=True):
                    if ours:
                        set_(previous)
                if all(still):
                    lib.chain_to(None, None)
