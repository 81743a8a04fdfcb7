"""The motor's ``mjcb_act_dyn`` in C (``motor.c``), built at first use, installed via ctypes.

The same electrical dynamics as :mod:`pso_mujoco.model.motor` (the readable reference),
with the same ``euler`` and ``exact`` current updates, bit for bit (tested). The bindings
install a ctypes function pointer as the raw C callback, so MuJoCo calls it without the
GIL: ``mujoco.rollout`` and ``mujoco.batch`` can step with it on several threads.
:mod:`~pso_mujoco.model.native.build` compiles it against the installed MuJoCo's headers
into a cache keyed by the MuJoCo version and the source's hash; with no compiler, or a
failed build, :func:`unavailable_reason` says why in one line (also warned once) and
``Plant`` runs the Python callback instead.

**Owners, marked in the model.** C cannot see Python's owner registry, so the model says
which actuators are owned. The scene builder writes :data:`MOTOR_TAG` into
``dynprm[SLOT_TAG]`` of the callback backend's motor (MuJoCo reads no ``dynprm`` for user
dynamics, so no physics changes). :func:`motor_callback` then marks the model's tagged
motor actuators for exactly its ``with`` block: ``dynprm[SLOT_MODE]`` = 1 (euler) or
2 (exact), with the timestep and, for exact, ``e^(-h R/L)`` (computed by ``math.exp``, as
the reference does) read once on entry into ``dynprm[SLOT_STEP]`` and
``dynprm[SLOT_DECAY]``; on exit it writes back what was there (0). The C callback handles
an actuator only when it carries the tag and a mode; every other call goes to the C
callback installed before, or gets 0.

**What the Python path does differently.** Its owners are keyed on the model's address
in a Python registry, and it chains unowned calls to whatever was installed before,
Python callbacks included. The C callback can chain only to a C function (a ctypes
pointer, whose raw address it calls); it cannot call a Python callback, so
:func:`motor_callback` refuses to displace one (:class:`CannotChain`) and ``Plant``'s
``motor_code="auto"`` then takes the Python path. The other way round works: the installed
pointer object is also callable from Python with ``MjModel``/``MjData``, so a Python
dispatcher installed on top of it (a second plant on the Python path) chains into it. The
C callback reads R, L, Kb from ``dynprm`` at every call (the reference reads them on
entry) and the speed at ``actuator_outadr`` (the reference at the actuator's id: the same
for one-output transmissions, as the motor's joint transmission is).

**Motor heating and the current limit** (issue 14, item 2; off by default): with heating the
motor has two activations, the temperature rise and the current, and the C callback writes
both ``act_dot`` (MuJoCo ignores the return value then), with the thermal parameters and,
with heating, the current limit read from ``biasprm`` at :data:`BIAS_THERMAL` and
:data:`BIAS_CURRENT_LIMIT`; the equations are the reference's (:mod:`pso_mujoco.model.motor`),
bit for bit, its ``exp`` and ``nextafter`` the C library's, as Python's ``math`` calls.
"""

from __future__ import annotations

import contextlib
import ctypes
import math
import threading
from collections.abc import Iterator
from pathlib import Path

import mujoco

from pso_mujoco.model.native import build as _build
from pso_mujoco.model.native.build import CannotChain, NativeUnavailable
from pso_mujoco.model.params import DEFAULT_CURRENT_UPDATE

__all__ = [
    "BIAS_CURRENT_LIMIT",
    "BIAS_THERMAL",
    "MOTOR_TAG",
    "SLOT_DECAY",
    "SLOT_MODE",
    "SLOT_STEP",
    "SLOT_TAG",
    "ActDynPointer",
    "CannotChain",
    "NativeUnavailable",
    "library",
    "motor_callback",
    "tagged_motors",
    "unavailable_reason",
]

#: dynprm value that marks a pso_mujoco motor actuator ("PSOm" as an integer; exact).
MOTOR_TAG = float(int.from_bytes(b"PSOm", "big"))
#: dynprm slots: (R, L, Kb) are 0..2; the owner marks follow.
SLOT_TAG, SLOT_MODE, SLOT_STEP, SLOT_DECAY = 3, 4, 5, 6
#: biasprm slots of the callback motor (MuJoCo reads no biasprm with biastype "none"), written
#: by scene.py only where the feature is on: motor heating's (R_th, C_th, α, T0, T_amb) from
#: BIAS_THERMAL on (the actuator then has two activations, the temperature rise and the
#: current), and the current limit the callback itself keeps when heating is on.
BIAS_THERMAL, BIAS_CURRENT_LIMIT = 0, 5
_MODES = {"euler": 1.0, "exact": 2.0}
_MARKS = slice(SLOT_MODE, SLOT_DECAY + 1)

SOURCE = Path(__file__).with_name("motor.c")
DEFINES = {"PSO_MOTOR_TAG": MOTOR_TAG, "PSO_SLOT_TAG": SLOT_TAG, "PSO_SLOT_MODE": SLOT_MODE,
           "PSO_SLOT_STEP": SLOT_STEP, "PSO_SLOT_DECAY": SLOT_DECAY,
           "PSO_BIAS_THERMAL": BIAS_THERMAL, "PSO_BIAS_CURRENT_LIMIT": BIAS_CURRENT_LIMIT}

#: mjfAct: mjtNum (*)(const mjModel*, const mjData*, int).
ActDynPointer = ctypes.CFUNCTYPE(ctypes.c_double, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_int)


class _CallableActDyn(ActDynPointer):
    """The C callback's pointer, also callable from Python with MjModel and MjData (by
    their addresses), so a Python dispatcher that displaced it can chain into it."""

    _flags_ = ActDynPointer._flags_
    _restype_ = ActDynPointer._restype_
    _argtypes_ = ActDynPointer._argtypes_

    def __call__(self, m, d, actuator):
        if isinstance(m, mujoco.MjModel):
            m, d = ctypes.c_void_p(m._address), ctypes.c_void_p(d._address)
        return ActDynPointer.__call__(self, m, d, int(actuator))


class _Library(_build.ChainedLibrary):
    """The loaded library: the installable pointer, chained to the one it displaced."""

    def __init__(self, path: Path) -> None:
        super().__init__(path, set_previous="pso_motor_set_previous")
        self.act_dyn = _CallableActDyn(("pso_motor_act_dyn", self.cdll))


_LOCK = threading.Lock()
_LOADER = _build.Loader(SOURCE, DEFINES, make=_Library, error=NativeUnavailable,
                        what="the C motor callback", fallback="the Python callback")


def library() -> _Library:
    """The C motor library, built (first use) and loaded; :class:`NativeUnavailable` if not."""
    return _LOADER.get()


def unavailable_reason() -> str | None:
    """None if the C callback is there (building it on first use), else the one-line why."""
    return _LOADER.unavailable_reason()


def tagged_motors(model: mujoco.MjModel) -> list[int]:
    """The model's user-dynamics actuators that carry :data:`MOTOR_TAG`."""
    return [i for i in range(model.nu)
            if model.actuator_dyntype[i] == mujoco.mjtDyn.mjDYN_USER
            and model.actuator_dynprm[i, SLOT_TAG] == MOTOR_TAG]


@contextlib.contextmanager
def motor_callback(model: mujoco.MjModel, *,
                   current_update: str = DEFAULT_CURRENT_UPDATE) -> Iterator[list[int]]:
    """Install the C motor dynamics for ``model``'s tagged motor actuators; yields their ids.

    Raises :class:`NativeUnavailable` if the library is not there and :class:`CannotChain`
    if a Python ``mjcb_act_dyn`` is installed (not displaced, nothing changed). The
    callback that was installed before is put back when the last C owner leaves, unless
    somebody replaced the C callback meanwhile.
    """
    if current_update not in _MODES:
        from pso_mujoco.model.params import _unknown_name_message

        raise ValueError(_unknown_name_message("current_update", current_update, _MODES))
    lib = library()
    ids = tagged_motors(model)
    for i in ids:
        if model.actuator_dynprm[i, SLOT_MODE] != 0:
            raise RuntimeError(f"a C act_dyn handler is already installed for actuator {i} "
                               f"of model {model._address:#x}")
    saved = model.actuator_dynprm[ids, _MARKS].copy()
    h = float(model.opt.timestep)
    with _LOCK:
        if lib.installs == 0:
            current = mujoco.get_mjcb_act_dyn()
            if current is not lib.act_dyn:  # else: left in place by a dispatcher: keep its chain
                if current is not None and not isinstance(current, ctypes._CFuncPtr):
                    raise CannotChain(
                        f"a Python mjcb_act_dyn ({current!r}) is installed; the C motor "
                        "callback cannot chain to it")
                lib.chain_to(current)
                mujoco.set_mjcb_act_dyn(lib.act_dyn)
        lib.installs += 1
    try:
        for i in ids:
            resistance, inductance = (float(x) for x in model.actuator_dynprm[i, :2])
            decay = math.exp(-h * resistance / inductance) if current_update == "exact" else 0.0
            model.actuator_dynprm[i, _MARKS] = (_MODES[current_update], h, decay)
        yield ids
    finally:
        model.actuator_dynprm[ids, _MARKS] = saved
        with _LOCK:
            lib.installs -= 1
            if lib.installs == 0 and mujoco.get_mjcb_act_dyn() is lib.act_dyn:
                mujoco.set_mjcb_act_dyn(lib.previous[0])
                lib.chain_to(None)

