"""Fault injection: sensor glitches, supply sag and object changes, scheduled in time.

A :class:`Fault` says what goes wrong, when and how much; a :class:`FaultInjector`
applies a list of them to one plant from inside the control tick (the in-step
handler of :class:`~pso_mujoco.evaluate.online.InStepControl`), and records every
start and end. With no fault configured the handler without faults runs: no
cost on the hot path.

Every fault acts in its window ``[start, start + duration)``, where ``start`` is
``at`` seconds of simulation time, or ``at`` seconds after the start of grip
cycle ``cycle`` (0-based, counted by the injector over every evaluator it
serves) when ``cycle`` is given. Sensor faults change what the controller reads
(after the :class:`~pso_mujoco.control.sensors.SensorModel`), so the tuner's ISE sees
them as the hardware's would; the true load-cell force and jaw travel are
monitored alongside (``peak_force``, ``max_travel``).

=========  ==========  ==========================================================
kind       target      effect in the window (``size`` and its unit)
=========  ==========  ==========================================================
noise      load_cell   white noise burst of ``size`` N rms, drawn from ``rng``
spike      load_cell   ``size`` N added (default duration: one control sample)
dropout    load_cell   the reading is lost: ``mode`` stale (held at the last
                       reading, default), zero, or nan (a broken ADC); no size
drift      load_cell   bias drift at ``size`` N/s from the start; the bias is gone
                       at the end of the window (the cell is re-zeroed)
missed     encoder     ``size`` counts missed at the start (whole counts of the
                       encoder, 2π/counts rad each; negative: extra counts); the
                       offset lasts the window (until re-homing)
sag        supply      the supply falls by ``size`` V: the applied voltage is
                       clamped to ±(V − size), whatever the controller asks
stiffness  object      the spring object's stiffness becomes ``size`` N/m
                       (``Plant.set_stiffness``); restored at the end
remove     object      the object is removed: the contact bits of its geoms are
                       zeroed (``Plant.set_object_present``), so the jaw closes on
                       nothing; it comes back at the end, once the jaw is clear
=========  ==========  ==========================================================

``duration`` defaults to the rest of the run (``inf``), except for a spike.

**Text form** (``scripts/grip.py --fault``, :meth:`Fault.parse`)::

    KIND:TARGET[:key=value,...]     keys: at, duration, size, mode, cycle
    spike:load_cell:at=2.0,size=30,duration=0.001
    dropout:load_cell:cycle=3,at=0.8,duration=0.05,mode=zero
    remove:object:at=5
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from pso_mujoco.model.params import ENCODER_COUNTS_PER_REV, ObjectParams, _unknown_name_message

__all__ = [
    "DROPOUT_MODES",
    "FAULT_KINDS",
    "FAULT_TARGETS",
    "Fault",
    "FaultEvent",
    "FaultInjector",
    "check_faults",
    "objects_seen",
]

#: kind -> (target, unit of size or None when the kind takes no size).
FAULT_KINDS: dict[str, tuple[str, str | None]] = {
    "noise": ("load_cell", "N rms"),
    "spike": ("load_cell", "N"),
    "dropout": ("load_cell", None),
    "drift": ("load_cell", "N/s"),
    "missed": ("encoder", "counts"),
    "sag": ("supply", "V"),
    "stiffness": ("object", "N/m"),
    "remove": ("object", None),
}
FAULT_TARGETS = ("load_cell", "encoder", "supply", "object")
DROPOUT_MODES = ("stale", "zero", "nan")
_KEYS = ("at", "duration", "size", "mode", "cycle")
_EXAMPLE = "spike:load_cell:at=2.0,size=30,duration=0.001"
_EPS = 1e-9  # s: tick times are sums of physics steps; a window edge this close counts as met


@dataclass(frozen=True, kw_only=True)
class Fault:
    """One scheduled fault (module docstring: kinds, sizes, windows)."""

    kind: str  # one of FAULT_KINDS
    target: str = ""  # the kind's target ("" = that one); a mismatch is an error
    at: float = 0.0  # s: start, in simulation time (or from the start of cycle ``cycle``)
    duration: float | None = None  # s (inf: to the end of the run; None: the kind's
    # default, one control sample for a spike, inf for the others)
    size: float = math.nan  # the kind's unit (FAULT_KINDS); nan for kinds without a size
    mode: str = ""  # dropout only: stale (default), zero or nan
    cycle: int | None = None  # count ``at`` from the start of this grip cycle (0-based)

    def __post_init__(self) -> None:
        if self.kind not in FAULT_KINDS:
            raise ValueError(_unknown_name_message("fault kind", self.kind, FAULT_KINDS))
        target, unit = FAULT_KINDS[self.kind]
        if self.target == "":
            object.__setattr__(self, "target", target)
        elif self.target not in FAULT_TARGETS:
            raise ValueError(_unknown_name_message("fault target", self.target, FAULT_TARGETS))
        elif self.target != target:
            raise ValueError(f"Fault.target: a {self.kind} fault acts on the {target}, "
                             f"not on the {self.target}")
        _check_number("Fault.at", self.at, "s", minimum=0.0, strict=False)
        if self.duration is not None:
            _check_number("Fault.duration", self.duration, "s", minimum=0.0, strict=True,
                          infinite=True)
        self._check_size(unit)
        if self.kind == "dropout":
            if self.mode == "":
                object.__setattr__(self, "mode", "stale")
            elif self.mode not in DROPOUT_MODES:
                raise ValueError(_unknown_name_message("dropout mode", self.mode, DROPOUT_MODES))
        elif self.mode:
            raise ValueError(f"Fault.mode: only a dropout takes a mode, got mode={self.mode!r} "
                             f"for a {self.kind} fault")
        if self.cycle is not None and not (isinstance(self.cycle, int) and self.cycle >= 0
                                           and not isinstance(self.cycle, bool)):
            raise ValueError(f"Fault.cycle must be a cycle index, an int >= 0, got "
                             f"{self.cycle!r}")

    def _check_size(self, unit: str | None) -> None:
        size = self.size
        if unit is None:
            if not (isinstance(size, float) and math.isnan(size)):
                raise ValueError(f"Fault.size: a {self.kind} fault takes no size, got {size!r}")
            return
        if not (isinstance(size, (int, float)) and math.isfinite(size)):
            raise ValueError(f"Fault.size of a {self.kind} fault must be a finite number "
                             f"({unit}), got {size!r}")
        if self.kind in ("noise", "sag", "stiffness") and size <= 0:
            raise ValueError(f"Fault.size of a {self.kind} fault must be > 0 ({unit}), "
                             f"got {size!r}")
        if size == 0:
            raise ValueError(f"Fault.size of a {self.kind} fault must be nonzero ({unit}), "
                             f"got {size!r}")
        if self.kind == "missed" and size != round(size):
            raise ValueError(f"Fault.size of a missed fault must be a whole number of counts, "
                             f"got {size!r}")

    # --- text form ---------------------------------------------------------------------
    @classmethod
    def parse(cls, text: str) -> Fault:
        """A fault from ``KIND:TARGET[:key=value,...]`` (module docstring)."""
        if not isinstance(text, str):
            raise ValueError(f"fault must be a string KIND:TARGET:key=value,..., got {text!r}")
        parts = text.strip().split(":")
        if len(parts) not in (2, 3) or not all(parts[:2]):
            raise ValueError(f"fault {text!r}: expected KIND:TARGET[:key=value,...], "
                             f"e.g. {_EXAMPLE}")
        kind, target = parts[0].strip(), parts[1].strip()
        if kind not in FAULT_KINDS:
            raise ValueError(f"fault {text!r}: "
                             + _unknown_name_message("fault kind", kind, FAULT_KINDS))
        values: dict[str, object] = {}
        for item in (parts[2].split(",") if len(parts) == 3 and parts[2].strip() else []):
            key, sep, value = (piece.strip() for piece in item.partition("="))
            if not sep or not key or not value:
                raise ValueError(f"fault {text!r}: expected key=value, got {item!r}")
            if key not in _KEYS:
                raise ValueError(f"fault {text!r}: "
                                 + _unknown_name_message("fault parameter", key, _KEYS))
            if key in values:
                raise ValueError(f"fault {text!r}: {key} is given twice")
            values[key] = _parse_value(text, key, value)
        try:
            return cls(kind=kind, target=target, **values)
        except ValueError as error:
            raise ValueError(f"fault {text!r}: {error}") from None

    @property
    def spec(self) -> str:
        """The canonical text form, which :meth:`parse` reads back to an equal fault."""
        items = []
        if self.cycle is not None:
            items.append(f"cycle={self.cycle}")
        items.append(f"at={self.at:g}")
        if self.duration is not None:
            items.append(f"duration={self.duration:g}")
        if not math.isnan(self.size):
            items.append(f"size={self.size:g}")
        if self.mode:
            items.append(f"mode={self.mode}")
        return f"{self.kind}:{self.target}:{','.join(items)}"

    def __str__(self) -> str:
        return self.spec


def _check_number(name: str, value: object, unit: str, *, minimum: float, strict: bool,
                  infinite: bool = False) -> None:
    ok = isinstance(value, (int, float)) and not isinstance(value, bool) and not math.isnan(
        value) and (infinite or math.isfinite(value))
    if ok:
        ok = value > minimum if strict else value >= minimum
    if not ok:
        relation = ">" if strict else ">="
        kind = "a number" if infinite else "a finite number"
        raise ValueError(f"{name} must be {kind} {relation} {minimum:g} ({unit}), got {value!r}")


def _parse_value(text: str, key: str, value: str) -> object:
    if key == "mode":
        return value
    if key == "cycle":
        try:
            return int(value)
        except ValueError:
            raise ValueError(f"fault {text!r}: cycle must be an integer, got {value!r}") from None
    try:
        return float(value)
    except ValueError:
        raise ValueError(f"fault {text!r}: {key} must be a number, got {value!r}") from None


def check_faults(faults: Sequence[Fault], *, object: ObjectParams,
                 supply_voltage: float) -> None:
    """Whether ``faults`` can act on this object and supply; ValueError naming the fault."""
    for fault in faults:
        if not isinstance(fault, Fault):
            raise TypeError(f"faults must be Fault objects, got {fault!r}")
        if fault.kind == "stiffness" and object.kind != "spring":
            raise ValueError(f"fault {fault.spec!r}: a stiffness change needs a spring object "
                             f"(soft, nominal, hard); {object.name!r} is a {object.kind} "
                             "object")
        if fault.kind == "sag" and fault.size >= supply_voltage:
            raise ValueError(f"fault {fault.spec!r}: a sag of {fault.size:g} V must be below "
                             f"the {supply_voltage:g} V supply")


def objects_seen(object: ObjectParams, faults: Sequence[Fault] = ()) -> tuple[ObjectParams, ...]:
    """``object`` and the object as each stiffness fault leaves it: what the load cell can
    meet in a run (for :func:`~pso_mujoco.control.controller.plant_force_rise_bound`)."""
    return (object,) + tuple(dataclasses.replace(object, stiffness=fault.size)
                             for fault in faults if fault.kind == "stiffness")


@dataclass
class FaultEvent:
    """What became of one fault: when it started and ended (s), and in which cycle."""

    fault: Fault
    start: float | None = None  # s, when it took effect (None: not reached)
    end: float | None = None  # s, when it stopped (None: still acting at the end)
    cycle: int | None = None  # the grip cycle it started in (0-based)
    detail: str = ""
    duration: float | None = None  # s, the window it was given (a spike's default resolved)

    def as_dict(self) -> dict:
        fault = self.fault
        duration = fault.duration if self.duration is None else self.duration
        return {
            "fault": fault.spec, "kind": fault.kind, "target": fault.target, "at_s": fault.at,
            "cycle": fault.cycle, "size": None if math.isnan(fault.size) else fault.size,
            "mode": fault.mode or None,
            "duration_s": None if duration is None or math.isinf(duration) else duration,
            "started_s": self.start, "ended_s": self.end, "started_in_cycle": self.cycle,
            "detail": self.detail,
        }


# Window states.
_WAITING, _SCHEDULED, _ACTIVE, _RESTORING, _ENDED = range(5)


@dataclass
class _Window:
    fault: Fault
    event: FaultEvent
    state: int = _WAITING
    start: float = math.inf  # s
    end: float = math.inf  # s
    held: float = 0.0  # stale dropout: the reading held; stiffness: the one to restore
    offset: float = 0.0  # missed counts: rad taken off the encoder


@dataclass
class _Binding:
    plant: object
    period: float  # s, control period
    supply: float  # V
    count: float  # rad per encoder count
    qpos: int  # jaw travel's qpos address


class FaultInjector:
    """Applies a schedule of :class:`Fault` to one plant, tick by tick.

    ``rng`` (a :class:`numpy.random.Generator`) is required when a fault is
    stochastic (noise). :class:`~pso_mujoco.evaluate.online.InStepControl` binds the
    injector to its plant and calls :meth:`apply` once per control tick.
    """

    def __init__(self, *, faults: Sequence[Fault] = (),
                 rng: np.random.Generator | None = None) -> None:
        faults = tuple(faults)
        for fault in faults:
            if not isinstance(fault, Fault):
                raise TypeError(f"faults must be Fault objects, got {fault!r}")
        if any(f.kind == "noise" for f in faults) and not isinstance(rng, np.random.Generator):
            raise TypeError(f"rng must be a numpy.random.Generator for a noise fault, got {rng!r}")
        self.faults = faults
        self.rng = rng
        self.events = [FaultEvent(fault=f) for f in faults]
        self._windows = [_Window(fault=f, event=e) for f, e in zip(faults, self.events,
                                                                      strict=True)]
        self._sensing: list[_Window] = []  # active load-cell and encoder windows
        self._binding: _Binding | None = None
        self._next = math.inf  # s: the next time a window opens or closes
        self._log: list[str] = []
        self._last_force = 0.0  # N, the reading the controller got at the last tick
        self.supply_limit = math.inf  # V, the applied voltage's bound (inf: no sag)
        self.cycles = 0  # grip cycles started
        self.peak_force = 0.0  # N, highest true load-cell reading while applied
        self.max_travel = -math.inf  # m, furthest true jaw travel while applied
        for window in self._windows:
            if window.fault.cycle is None:
                self._schedule(window, window.fault.at)

    def __bool__(self) -> bool:
        return bool(self.faults)

    # --- setup -----------------------------------------------------------------------
    def bind(self, plant, *, control_period: float, supply_voltage: float,
             encoder_counts: int = 0) -> None:
        """Tie the injector to ``plant`` (again for the same plant: no-op)."""
        if self._binding is not None:
            if self._binding.plant is not plant:
                raise ValueError("this FaultInjector is bound to another plant")
            return
        from pso_mujoco.model.plant import NAMES  # here: importing this module needs no mujoco

        check_faults(self.faults, object=plant.config.object, supply_voltage=supply_voltage)
        counts = encoder_counts or ENCODER_COUNTS_PER_REV
        qpos = int(plant.model.joint(NAMES.carriage).qposadr[0])
        self._binding = _Binding(plant=plant, period=control_period, supply=supply_voltage,
                                 count=2.0 * math.pi / counts, qpos=qpos)

    def cycle_started(self, time: float) -> None:
        """A grip cycle starts at ``time`` (s): schedule the faults counted from it."""
        for window in self._windows:
            if window.state == _WAITING and window.fault.cycle == self.cycles:
                self._schedule(window, time + window.fault.at)
        self.cycles += 1

    def _schedule(self, window: _Window, start: float) -> None:
        window.state, window.start = _SCHEDULED, start
        self._next = min(self._next, start - _EPS)

    # --- the tick ----------------------------------------------------------------------
    def apply(self, time: float, force: float, angle: float, true_force: float,
              data) -> tuple[float, float]:
        """One control tick: (force N, angle rad) as the controller reads them."""
        if true_force > self.peak_force:
            self.peak_force = true_force
        travel = float(data.qpos[self._binding.qpos])
        if travel > self.max_travel:
            self.max_travel = travel
        if time >= self._next:
            self._update(time, travel)
        for window in self._sensing:
            force, angle = self._sense(window, time, force, angle)
        self._last_force = force
        return force, angle

    def _sense(self, window: _Window, time: float, force: float,
               angle: float) -> tuple[float, float]:
        fault = window.fault
        kind = fault.kind
        if kind == "noise":
            return force + fault.size * float(self.rng.standard_normal()), angle
        if kind == "spike":
            return force + fault.size, angle
        if kind == "drift":
            return force + fault.size * (time - window.start), angle
        if kind == "missed":
            return force, angle - window.offset
        mode = fault.mode  # dropout
        return (window.held if mode == "stale" else 0.0 if mode == "zero" else math.nan), angle

    def _update(self, time: float, travel: float) -> None:
        """Open and close the windows whose time has come."""
        upcoming = math.inf
        for window in self._windows:
            if window.state == _SCHEDULED and time >= window.start - _EPS:
                self._begin(window, time)
            if window.state == _ACTIVE and time >= window.end - _EPS:
                self._finish(window, time, travel)
            if window.state == _RESTORING:
                self._finish(window, time, travel)
            if window.state == _SCHEDULED:
                upcoming = min(upcoming, window.start - _EPS)
            elif window.state == _ACTIVE:
                upcoming = min(upcoming, window.end - _EPS)
            elif window.state == _RESTORING:
                upcoming = time  # look again at the next tick
        self._next = upcoming

    def _begin(self, window: _Window, time: float) -> None:
        fault, binding = window.fault, self._binding
        plant = binding.plant
        duration = fault.duration
        if duration is None:
            duration = binding.period if fault.kind == "spike" else math.inf
        window.state, window.end = _ACTIVE, time + duration
        event = window.event
        event.start, event.cycle, event.duration = time, max(self.cycles - 1, 0), duration
        if fault.kind == "dropout":
            window.held = self._last_force
        elif fault.kind == "missed":
            window.offset = fault.size * binding.count
        elif fault.kind == "stiffness":
            window.held = plant.stiffness
            plant.set_stiffness(fault.size)
            event.detail = f"stiffness {window.held:g} -> {fault.size:g} N/m"
        elif fault.kind == "remove":
            plant.set_object_present(False)
        elif fault.kind == "sag":
            self._set_supply()
        if fault.target in ("load_cell", "encoder"):
            self._sensing.append(window)
        self._log.append(f"fault {fault.spec} started at t={time:.3f} s (cycle {event.cycle})"
                         + (f": {event.detail}" if event.detail else ""))

    def _finish(self, window: _Window, time: float, travel: float) -> None:
        fault, plant = window.fault, self._binding.plant
        if fault.kind == "remove" and travel >= plant.contact_travel:
            if window.state != _RESTORING:
                window.state = _RESTORING
                window.event.detail = "restore waits for the jaw to clear the object"
            return
        window.state = _ENDED
        window.event.end = time
        if window in self._sensing:
            self._sensing.remove(window)
        if fault.kind == "stiffness":
            plant.set_stiffness(window.held)
            window.event.detail += f"; restored to {window.held:g} N/m"
        elif fault.kind == "remove":
            plant.set_object_present(True)
            window.event.detail = "object back, jaw clear of it"
        elif fault.kind == "sag":
            self._set_supply()
        self._log.append(f"fault {fault.spec} ended at t={time:.3f} s")

    def _set_supply(self) -> None:
        sags = [w.fault.size for w in self._windows if w.fault.kind == "sag" and w.state == _ACTIVE]
        self.supply_limit = (max(0.0, self._binding.supply - max(sags)) if sags else math.inf)

    # --- the record --------------------------------------------------------------------
    def drain_log(self) -> tuple[str, ...]:
        """The event lines (starts, ends) since the last call."""
        lines, self._log = tuple(self._log), []
        return lines

    def report(self) -> list[dict]:
        """One dict per fault: the summary's ``faults`` field."""
        return [event.as_dict() for event in self.events]

    @property
    def all_started(self) -> bool:
        return all(event.start is not None for event in self.events)

