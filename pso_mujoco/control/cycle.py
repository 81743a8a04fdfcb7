"""One grip cycle, the tuner's evaluation window: open, close, hold (pure numpy).

A cycle runs on a plant that is already running, as on hardware:

1. **open**: the servo takes the jaw to ``open_position`` (m of travel) and
   waits until it is there and at rest;
2. **close**: force mode with the command ``force_command`` (N); the hybrid
   controller closes at full voltage until the error enters [E_L, E_U];
3. **hold**: ``hold_time`` seconds from that first entry into the band.

The cost of the cycle is the paper's ISE, ∫e² dt, over the hold phase. The
close phase is reported too, but not scored: it is bang-bang at full voltage
whatever (m, b, k) are, so its ISE (about 10 N² s on the soft object) is the
same for every particle and would only bury the differences the swarm must
see. Vectorised over ``n`` simulations like the controller. A load-cell reading the
controller held over as a glitch (:mod:`pso_mujoco.control.controller`, "Load-cell
plausibility") counts in ``glitches``; the metrics and the phases see the reading the
controller used in its place.

**Travel guards** (off unless the cycle sets them; :class:`~pso_mujoco.evaluate.online.
InStepEvaluator` sets both from its plant). With no object between the jaws the
bang-bang branch drives full voltage toward the end stop. The runner watches the
encoder travel: past ``search_travel`` (the expected contact travel plus the
object's max compression) in force mode with the load cell below
``contact_threshold``, it stops with "no contact"; past ``max_travel`` (the end
stop less :data:`~pso_mujoco.model.params.JAW_END_MARGIN`) in any mode, with "travel
end". A stop switches the controller to the position servo at
``open_position`` (the jaw backs off at once) and ends the cycle; a force-limit
trip or a non-finite reading (the controller's ``diverged``) ends it too. The
reason is ``stop`` in the metrics (:data:`STOP_REASONS`).

:meth:`GripCycleRunner.retreat` opens the jaw with the servo and holds it there:
the evaluators' safe recovery after a failed cycle.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import IntEnum

import numpy as np

from pso_mujoco.control import HybridForceController, ScalarHybridForceController
from pso_mujoco.model.params import OPEN_POSITION, _require_positive

__all__ = ["CycleMetrics", "GripCycle", "GripCycleRunner", "Phase",
           "ScalarGripCycleRunner"]


class Phase(IntEnum):
    OPENING = 0
    CLOSING = 1
    HOLDING = 2
    DONE = 3  # hold finished; force control goes on until the next cycle starts


# Plain ints for the hot paths (an IntEnum attribute lookup costs a microsecond).
_OPENING, _CLOSING, _HOLDING, _DONE = (int(p) for p in Phase)

_STOP_NONE, _STOP_NO_CONTACT, _STOP_TRAVEL_END, _STOP_NON_FINITE = range(4)


@dataclass(frozen=True)
class GripCycle:
    force_command: float = 10.0  # N, the paper's test command
    open_position: float = OPEN_POSITION  # m of travel: a 5 mm gap before a spring pad
    hold_time: float = 1.0  # s, from the first entry into the error band
    close_timeout: float = 5.0  # s: without reaching the band the hold starts anyway
    open_timeout: float = 4.0  # s: the longest opening (soft object: about 1.3 s)
    open_tolerance: float = 2e-4  # m, "at the open position"
    rest_speed: float = 2e-3  # m/s, "at rest"
    max_travel: float | None = None  # m of travel the drive stops short of (None: no guard)
    search_travel: float | None = None  # m: contact must show by this travel (None: no guard)
    contact_threshold: float = 0.5  # N: "the load cell sees contact" (17x the realistic
    # sensor's 0.03 N rms noise)

    def __post_init__(self) -> None:
        for name, unit in (("force_command", "N"), ("hold_time", "s"), ("close_timeout", "s"),
                           ("open_timeout", "s"), ("open_tolerance", "m"), ("rest_speed", "m/s"),
                           ("contact_threshold", "N")):
            _require_positive(f"GripCycle.{name}", getattr(self, name), unit)
        if not (math.isfinite(self.open_position) and self.open_position >= 0):
            raise ValueError(
                f"GripCycle.open_position must be finite and >= 0 (m), got {self.open_position!r}"
            )
        for name in ("max_travel", "search_travel"):
            value = getattr(self, name)
            if value is not None:
                _require_positive(f"GripCycle.{name}", value, "m")
                if value <= self.open_position:
                    raise ValueError(f"GripCycle.{name} must lie beyond open_position "
                                     f"({self.open_position!r} m), got {value!r}")
        if self.contact_threshold >= self.force_command:
            raise ValueError(f"GripCycle.contact_threshold must be below force_command "
                             f"({self.force_command!r} N), got {self.contact_threshold!r}")

    @property
    def max_duration(self) -> float:
        """s after which a cycle counts as not finished: every phase out of time, plus 1 s."""
        return self.open_timeout + self.close_timeout + self.hold_time + 1.0


@dataclass(frozen=True)
class CycleMetrics:
    """What one cycle measured, per simulation (arrays of shape (n,))."""

    ise: np.ndarray  # N²·s, ∫e² over the hold phase: the cost
    close_ise: np.ndarray  # N²·s, ∫e² over the close phase (not scored)
    peak_force: np.ndarray  # N, highest load-cell reading in the cycle (as the controller
    # used it: a glitch held over counts as the reading held)
    max_abs_error: np.ndarray  # N, over close and hold
    bangbang_fraction: np.ndarray  # share of force-mode ticks spent in bang-bang
    reached_band: np.ndarray  # bool: the error entered the band before close_timeout
    tripped: np.ndarray  # bool: the force limit cut the drive
    stop: np.ndarray  # int: the runner's early stop, index of STOP_REASONS
    glitches: np.ndarray  # int: load-cell readings held over as implausible in the cycle


class GripCycleRunner:
    """Sequences grip cycles for ``n`` simulations around one controller.

    The reference implementation (and batch mode's); :class:`ScalarGripCycleRunner`
    is the one-plant fast path, held to the same results by the tests.
    """

    def __init__(self, *, cycle: GripCycle, controller: HybridForceController) -> None:
        self.cycle = cycle
        self.controller = controller
        n = controller.n
        self.n = n
        self.phase = np.full(n, _DONE, dtype=np.int8)
        self.phase_time = np.zeros(n)  # s in the present phase
        self.command = np.zeros(n)  # N, force command given to the controller
        self._ise, self._close_ise = np.zeros(n), np.zeros(n)
        self._peak, self._max_error = np.zeros(n), np.zeros(n)
        self._force_ticks, self._bangbang_ticks = np.zeros(n), np.zeros(n)
        self._glitches = np.zeros(n, dtype=np.int64)
        self._reached = np.zeros(n, dtype=bool)
        self._error = np.zeros(n)
        self._tmp = np.zeros(n)
        self.stop = np.zeros(n, dtype=np.int8)  # STOP_REASONS index of the present cycle
        self._retreating = np.zeros(n, dtype=bool)
        self._guarded = cycle.max_travel is not None or cycle.search_travel is not None
        self._max_travel = math.inf if cycle.max_travel is None else cycle.max_travel
        self._search_travel = math.inf if cycle.search_travel is None else cycle.search_travel

    def start(self, which=None) -> None:
        """Begin a new cycle (for all simulations, or where ``which`` is True)."""
        which = np.ones(self.n, dtype=bool) if which is None else np.asarray(which, dtype=bool)
        self.phase[which] = _OPENING
        self.phase_time[which] = 0.0
        for array in (self._ise, self._close_ise, self._peak, self._max_error,
                      self._force_ticks, self._bangbang_ticks, self._glitches):
            array[which] = 0
        self._reached[which] = False
        self.stop[which] = _STOP_NONE
        self._retreating[which] = False
        self.controller.position_target[which] = self.cycle.open_position
        self.controller.force_mode[which] = False
        self.command[which] = 0.0

    def retreat(self, which=None) -> None:
        """Open the jaw with the servo and hold it open: an opening phase that ends in DONE.

        The safe recovery after a failed cycle; the metrics of that cycle are kept.
        """
        which = np.ones(self.n, dtype=bool) if which is None else np.asarray(which, dtype=bool)
        self.phase[which] = _OPENING
        self.phase_time[which] = 0.0
        self._retreating[which] = True
        self.controller.position_target[which] = self.cycle.open_position
        self.controller.force_mode[which] = False
        self.command[which] = 0.0

    @property
    def done(self) -> np.ndarray:
        return self.phase == _DONE

    def tick(self, force, angle) -> np.ndarray:
        """One control tick: sampled force and angle in, voltage out (in place)."""
        controller = self.controller
        h = controller.config.control_period
        voltage = controller.update(self.command, force, angle)
        glitch = controller.glitch
        if glitch.any():  # a reading held over: the cycle sees what the controller used
            self._glitches += glitch
            force = np.where(glitch, controller.accepted, force)
        self.phase_time += h
        phase = self.phase
        scoring = phase == _CLOSING
        holding = phase == _HOLDING
        # Metrics over close and hold.
        active = scoring | holding
        np.subtract(self.command, force, out=self._error)
        np.multiply(self._error, self._error, out=self._tmp)
        self._tmp *= h
        self._close_ise += np.where(scoring, self._tmp, 0.0)
        self._ise += np.where(holding, self._tmp, 0.0)
        np.maximum(self._peak, force, out=self._peak)
        np.maximum(self._max_error, np.where(active, np.abs(self._error), 0.0),
                   out=self._max_error)
        self._force_ticks += active
        self._bangbang_ticks += active & ~controller.in_band
        self._advance(force, angle)
        return voltage

    def _advance(self, force, angle) -> None:
        controller, cycle = self.controller, self.cycle
        phase = self.phase
        if self._guarded:
            self._guard(force, angle)
        # open -> close: at the open position and at rest, or out of time.
        opening = phase == _OPENING
        if opening.any():
            travel = np.asarray(angle) / controller.gear
            speed = controller.speed / controller.gear
            there = (np.abs(travel - cycle.open_position) < cycle.open_tolerance) & (
                np.abs(speed) < cycle.rest_speed)
            go = opening & (there | (self.phase_time >= cycle.open_timeout))
            if go.any():
                held = go & self._retreating  # a retreat ends open, in position mode
                phase[held] = _DONE
                self._retreating[held] = False
                go &= ~held
                phase[go] = _CLOSING
                self.phase_time[go] = 0.0
                controller.force_mode[go] = True
                self.command[go] = cycle.force_command
        # close -> hold: first entry into the error band, or out of time.
        closing = phase == _CLOSING
        if closing.any():
            cfg = controller.config
            error = self.command - np.asarray(force)
            in_band = (error <= cfg.error_upper) & (error >= cfg.error_lower)
            entered = closing & in_band
            self._reached |= entered
            go = entered | (closing & (self.phase_time >= cycle.close_timeout))
            if go.any():
                phase[go] = _HOLDING
                self.phase_time[go] = 0.0
        holding = phase == _HOLDING
        finished = holding & (self.phase_time >= cycle.hold_time - 1e-12)
        # A force-limit trip or a non-finite reading ends the cycle at once: the drive stays
        # cut until cleared.
        finished |= (controller.tripped | controller.diverged) & (phase != _DONE)
        self.stop[controller.diverged & (phase != _DONE) & (self.stop == _STOP_NONE)] = (
            _STOP_NON_FINITE)
        if finished.any():
            phase[finished] = _DONE

    def _guard(self, force, angle) -> None:
        """The travel guards (module docstring): stop the drive short of the end stop."""
        controller, cycle = self.controller, self.cycle
        travel = np.asarray(angle) / controller.gear
        live = (self.stop == _STOP_NONE) & ~self._retreating  # not stopped, not backing off
        end = live & (travel > self._max_travel)
        lost = (live & ~end & controller.force_mode & (travel > self._search_travel)
                & (np.asarray(force) < cycle.contact_threshold))
        stopped = end | lost
        if stopped.any():
            self.stop[end] = _STOP_TRAVEL_END
            self.stop[lost] = _STOP_NO_CONTACT
            self.phase[stopped] = _DONE
            controller.force_mode[stopped] = False
            controller.position_target[stopped] = cycle.open_position
            self.command[stopped] = 0.0

    def metrics(self) -> CycleMetrics:
        """The present (or last) cycle's measurements, as copies."""
        ticks = np.maximum(self._force_ticks, 1.0)
        return CycleMetrics(
            ise=self._ise.copy(),
            close_ise=self._close_ise.copy(),
            peak_force=self._peak.copy(),
            max_abs_error=self._max_error.copy(),
            bangbang_fraction=self._bangbang_ticks / ticks,
            reached_band=self._reached.copy(),
            tripped=self.controller.tripped.copy(),
            stop=self.stop.copy(),
            glitches=self._glitches.copy(),
        )


class ScalarGripCycleRunner:
    """:class:`GripCycleRunner` for one plant, on Python floats (the in-step fast path)."""

    def __init__(self, *, cycle: GripCycle, controller: ScalarHybridForceController) -> None:
        self.cycle = cycle
        self.controller = controller
        self.phase = _DONE
        self.phase_time = 0.0
        self.command = 0.0
        self.stop = _STOP_NONE
        self._retreating = False
        self._max_travel = math.inf if cycle.max_travel is None else cycle.max_travel
        self._search_travel = math.inf if cycle.search_travel is None else cycle.search_travel
        self._clear()

    def _clear(self) -> None:
        self._ise = self._close_ise = self._peak = self._max_error = 0.0
        self._force_ticks = self._bangbang_ticks = self._glitches = 0
        self._reached = False

    def start(self) -> None:
        self.phase = _OPENING
        self.phase_time = 0.0
        self._clear()
        self.stop = _STOP_NONE
        self._retreating = False
        self.controller.position_target = self.cycle.open_position
        self.controller.force_mode = False
        self.command = 0.0

    def retreat(self) -> None:
        """Open the jaw with the servo and hold it open (see :meth:`GripCycleRunner.retreat`)."""
        self.phase = _OPENING
        self.phase_time = 0.0
        self._retreating = True
        self.controller.position_target = self.cycle.open_position
        self.controller.force_mode = False
        self.command = 0.0

    @property
    def done(self) -> bool:
        return self.phase == _DONE

    def tick(self, force: float, angle: float) -> float:
        controller = self.controller
        h = controller.config.control_period
        voltage = controller.update(self.command, force, angle)
        if controller.glitch:  # a reading held over: the cycle sees what the controller used
            self._glitches += 1
            force = controller.accepted
        self.phase_time += h
        phase = self.phase
        error = self.command - force
        if force > self._peak:
            self._peak = force
        if phase == _CLOSING or phase == _HOLDING:
            square = error * error * h
            if phase == _CLOSING:
                self._close_ise += square
            else:
                self._ise += square
            if abs(error) > self._max_error:
                self._max_error = abs(error)
            self._force_ticks += 1
            if not controller.in_band:
                self._bangbang_ticks += 1
        self._advance(force, angle)
        return voltage

    def _advance(self, force: float, angle: float) -> None:
        controller, cycle = self.controller, self.cycle
        travel = angle / controller.gear
        if travel > self._search_travel or travel > self._max_travel:  # inf when unguarded
            self._guard(force, travel)
        if self.phase == _OPENING:
            gear = controller.gear
            there = (abs(travel - cycle.open_position) < cycle.open_tolerance
                     and abs(controller.speed / gear) < cycle.rest_speed)
            if there or self.phase_time >= cycle.open_timeout:
                if self._retreating:  # a retreat ends open, in position mode
                    self.phase = _DONE
                    self._retreating = False
                else:
                    self.phase = _CLOSING
                    self.phase_time = 0.0
                    controller.force_mode = True
                    self.command = cycle.force_command
        if self.phase == _CLOSING:
            cfg = controller.config
            error = self.command - force
            entered = cfg.error_lower <= error <= cfg.error_upper
            self._reached = self._reached or entered
            if entered or self.phase_time >= cycle.close_timeout:
                self.phase = _HOLDING
                self.phase_time = 0.0
        if self.phase == _HOLDING and self.phase_time >= cycle.hold_time - 1e-12:
            self.phase = _DONE
        if (controller.tripped or controller.diverged) and self.phase != _DONE:
            if controller.diverged and self.stop == _STOP_NONE:
                self.stop = _STOP_NON_FINITE
            self.phase = _DONE

    def _guard(self, force: float, travel: float) -> None:
        """The travel guards (module docstring): stop the drive short of the end stop."""
        if self.stop != _STOP_NONE or self._retreating:  # stopped already, or backing off
            return
        controller = self.controller
        if travel > self._max_travel:
            self.stop = _STOP_TRAVEL_END
        elif controller.force_mode and force < self.cycle.contact_threshold:
            self.stop = _STOP_NO_CONTACT
        else:
            return
        self.phase = _DONE
        controller.force_mode = False
        controller.position_target = self.cycle.open_position
        self.command = 0.0

    def metrics(self) -> CycleMetrics:
        """The present (or last) cycle's measurements, as arrays of shape (1,)."""
        ticks = max(self._force_ticks, 1)
        return CycleMetrics(
            ise=np.array([self._ise]), close_ise=np.array([self._close_ise]),
            peak_force=np.array([self._peak]), max_abs_error=np.array([self._max_error]),
            bangbang_fraction=np.array([self._bangbang_ticks / ticks]),
            reached_band=np.array([self._reached]), tripped=np.array([self.controller.tripped]),
            stop=np.array([self.stop], dtype=np.int8),
            glitches=np.array([self._glitches], dtype=np.int64),
        )
