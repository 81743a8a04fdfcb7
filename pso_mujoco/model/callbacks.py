"""Process-global MuJoCo callbacks, shared safely between owners.

MuJoCo has one ``mjcb_act_dyn`` and one ``mjcb_control`` per process (and one
``mjcb_act_bias`` and ``mjcb_sensor``, which the lead screw's friction uses). This
module installs a single dispatcher per callback that routes each call to the
owner registered for it, and hands every call it does not own to whatever
callback was installed before (or answers 0 / does nothing). Owners register in
``with`` blocks, so a failing test never leaves a callback behind.

Two MuJoCo facts shape it:

* The Python callback receives the very ``MjModel``/``MjData`` objects that
  were passed to ``mj_step``, so owners are keyed on their ``_address``.
* Compiling a model that has a ``dyntype="user"`` actuator while a Python
  ``mjcb_act_dyn`` is installed fails ("Python exception raised"): the compiler
  calls it with a model Python has no wrapper for. :func:`suspended` lifts all
  callbacks for the duration of a compile; :mod:`pso_mujoco.model.scene` uses it.
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Iterator

import mujoco

__all__ = ["CallbackScope", "act_bias_owner", "act_dyn_owner", "control_owner", "sensor_owner",
           "suspended"]

ActDynHandler = Callable[[mujoco.MjModel, mujoco.MjData, int], float]
ControlHandler = Callable[[mujoco.MjModel, mujoco.MjData], None]
SensorHandler = Callable[[mujoco.MjModel, mujoco.MjData, int], None]


class _Slot:
    """One MuJoCo callback: its dispatcher, the owners and the callback it displaced."""

    def __init__(self, getter, setter, dispatcher_factory) -> None:
        self._get = getter
        self._set = setter
        self.owners: dict = {}
        self.previous = None
        self.dispatcher = dispatcher_factory(self)

    @contextlib.contextmanager
    def owner(self, key, handler) -> Iterator[None]:
        if key in self.owners:
            raise RuntimeError(f"a {self.name} handler is already installed for {key!r}")
        if not self.owners:
            current = self._get()
            self.previous = None if current is self.dispatcher else current
            self._set(self.dispatcher)
        self.owners[key] = handler
        try:
            yield
        finally:
            del self.owners[key]
            if not self.owners and self._get() is self.dispatcher:
                # Put back what was there before, unless somebody replaced us meanwhile.
                self._set(self.previous)
                self.previous = None

    @property
    def name(self) -> str:
        return self._set.__name__.replace("set_", "")


def _act_dyn_dispatcher(slot: _Slot) -> ActDynHandler:
    owners = slot.owners

    def dispatch(m: mujoco.MjModel, d: mujoco.MjData, actuator: int) -> float:
        handler = owners.get((m._address, actuator))
        if handler is not None:
            return handler(m, d, actuator)
        if slot.previous is not None:
            return slot.previous(m, d, actuator)
        return 0.0

    return dispatch


def _control_dispatcher(slot: _Slot) -> ControlHandler:
    owners = slot.owners

    def dispatch(m: mujoco.MjModel, d: mujoco.MjData) -> None:
        handler = owners.get(d._address)
        if handler is not None:
            handler(m, d)
        elif slot.previous is not None:
            slot.previous(m, d)

    return dispatch


def _sensor_dispatcher(slot: _Slot) -> SensorHandler:
    owners = slot.owners

    def dispatch(m: mujoco.MjModel, d: mujoco.MjData, stage: int) -> None:
        handler = owners.get(m._address)
        if handler is not None:
            handler(m, d, stage)
        elif slot.previous is not None:
            slot.previous(m, d, stage)

    return dispatch


_ACT_DYN = _Slot(mujoco.get_mjcb_act_dyn, mujoco.set_mjcb_act_dyn, _act_dyn_dispatcher)
_CONTROL = _Slot(mujoco.get_mjcb_control, mujoco.set_mjcb_control, _control_dispatcher)
# The lead screw's friction (pso_mujoco.model.screw): an act_bias per actuator, as act_dyn,
# and the load sensor per model.
_ACT_BIAS = _Slot(mujoco.get_mjcb_act_bias, mujoco.set_mjcb_act_bias, _act_dyn_dispatcher)
_SENSOR = _Slot(mujoco.get_mjcb_sensor, mujoco.set_mjcb_sensor, _sensor_dispatcher)


def act_dyn_owner(
    model: mujoco.MjModel, actuator: int, handler: ActDynHandler
) -> contextlib.AbstractContextManager[None]:
    """Route ``mjcb_act_dyn`` calls for ``actuator`` of ``model`` to ``handler``."""
    return _ACT_DYN.owner((model._address, int(actuator)), handler)


def act_bias_owner(
    model: mujoco.MjModel, actuator: int, handler: ActDynHandler
) -> contextlib.AbstractContextManager[None]:
    """Route ``mjcb_act_bias`` calls for ``actuator`` of ``model`` to ``handler``."""
    return _ACT_BIAS.owner((model._address, int(actuator)), handler)


def sensor_owner(
    model: mujoco.MjModel, handler: SensorHandler
) -> contextlib.AbstractContextManager[None]:
    """Route ``mjcb_sensor`` calls for ``model`` (every stage) to ``handler``."""
    return _SENSOR.owner(model._address, handler)


def control_owner(
    data: mujoco.MjData, handler: ControlHandler
) -> contextlib.AbstractContextManager[None]:
    """Route ``mjcb_control`` calls for ``data`` to ``handler``."""
    return _CONTROL.owner(data._address, handler)


@contextlib.contextmanager
def suspended() -> Iterator[None]:
    """Lift the act_dyn, control, act_bias and sensor callbacks for a compile, and restore
    them after."""
    slots = (_ACT_DYN, _CONTROL, _ACT_BIAS, _SENSOR)
    saved = [slot._get() for slot in slots]
    for slot in slots:
        slot._set(None)
    try:
        yield
    finally:
        for slot, callback in zip(slots, saved, strict=True):
            slot._set(callback)


class CallbackScope:
    """Bookkeeping of an object that installs callbacks for exactly a ``with`` block.

    The subclass's ``__enter__`` builds a :class:`contextlib.ExitStack` of what it
    installed and hands it to :meth:`_open`; ``__exit__`` closes it.
    """

    _stack: contextlib.ExitStack | None = None

    def _open(self, stack: contextlib.ExitStack) -> None:
        if self._stack is not None:
            stack.close()
            raise RuntimeError(f"this {type(self).__name__} is already entered")
        self._stack = stack

    def __exit__(self, *exc) -> None:
        stack, self._stack = self._stack, None
        if stack is not None:
            stack.close()

    @property
    def active(self) -> bool:
        """True inside the ``with`` block, while the callbacks are installed."""
        return self._stack is not None
