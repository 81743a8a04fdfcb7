"""Edges of the real controllers: the bang-bang thresholds and the force-limit cut.

The thresholds are tested on ScalarHybridForceController and the vectorised
HybridForceController, both forms, at e = ±E_U exactly (inside the band: the law's
output) and one floating-point step outside (±V). The force-limit cut is tested in
position mode (the jaw opening), on the controllers and through the in-step evaluator
on the MuJoCo plant (a load-cell spike while the jaw opens and while it recovers).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from pso_mujoco.control import (
    ControllerConfig,
    HybridForceController,
    Impedance,
    ScalarHybridForceController,
)
from pso_mujoco.control.types import ImpedanceParams
from pso_mujoco.evaluate.faults import Fault, FaultInjector
from pso_mujoco.evaluate.online import InStepEvaluator
from pso_mujoco.model.params import DEFAULT_DRIVE, LOAD_CELL_RATING_N, OPEN_POSITION
from pso_mujoco.model.plant import Plant

GEAR = DEFAULT_DRIVE.gear  # rad/m, the plant's screw
#: (m, b, k) per form, chosen so that the first in-band tick after a reset gives an output
#: well inside ±V (the direct form's filtered ė and ë start from the jump to e, so it needs
#: small m and b): an in-band output that saturated would look like bang-bang.
IMPEDANCE = {"indirect": (0.5, 20.0, 4.0), "direct": (1e-6, 1e-3, 1.0)}


def make_controller(config: ControllerConfig, n: int | None = None, *, form: str = "indirect",
                    angle: float = 0.0):
    """The one place the tests build a controller: ScalarHybridForceController if ``n`` is
    None, else HybridForceController for ``n`` simulations; ``form``'s law with
    IMPEDANCE[form], the plant's gear GEAR, reset at encoder ``angle`` (rad)."""
    law = Impedance(form=form)
    if n is None:
        controller = ScalarHybridForceController(gear=GEAR, config=config, law=law)
    else:
        controller = HybridForceController(gear=GEAR, config=config, law=law, n=n)
    controller.set_params(IMPEDANCE[form])
    controller.reset(angle)
    return controller


def _values(x) -> list:
    """A scalar controller's float or flag, or a vectorised one's array, as a list."""
    return np.atleast_1d(np.asarray(x)).tolist()


def _set(controller, name: str, value) -> None:
    """Set a command (force_mode, position_target) on either controller."""
    if isinstance(getattr(controller, name), np.ndarray):
        getattr(controller, name)[:] = value
    else:
        setattr(controller, name, value)


V = ControllerConfig().supply_voltage  # 24 V
COMMAND = 10.0  # N
FORMS = ["indirect", "direct"]
SIZES = [None, 3]  # the scalar controller, and the vectorised one for 3 simulations
E_U, E_L = ControllerConfig().error_upper, ControllerConfig().error_lower


# --- bang-bang thresholds on the real controllers --------------------------------------------
@pytest.mark.parametrize("n", SIZES, ids=["scalar", "vector"])
@pytest.mark.parametrize("form", FORMS)
@pytest.mark.parametrize("force", [8.0, 12.0], ids=["e=+2", "e=-2"])
def test_error_on_the_band_edge_is_inside_the_band(force, form, n):
    """e = E_U and e = E_L exactly: the law acts (the paper's "IF e > E_U", strict)."""
    error = COMMAND - force
    assert error in (E_U, E_L), "exact in floating point"
    config = ControllerConfig()
    controller = make_controller(config, n, form=form)
    # The law's own output for the same tick: the pure-impedance twin has no thresholds.
    twin = make_controller(dataclasses.replace(config, bang_bang=False), n, form=form)
    out = _values(controller.update(COMMAND, force, 0.0))
    expected = _values(twin.update(COMMAND, force, 0.0))
    assert out == expected
    assert all(0.0 < math.copysign(1.0, error) * u < 0.5 * V for u in out), out
    assert all(_values(controller.in_band))
    assert _values(controller.force_mode) == [True] * len(out)


@pytest.mark.parametrize("n", SIZES, ids=["scalar", "vector"])
@pytest.mark.parametrize("form", FORMS)
@pytest.mark.parametrize(("force", "sign"), [
    (np.nextafter(8.0, -np.inf), +1.0),  # e = 2 + 8.9e-16: just above E_U
    (np.nextafter(12.0, np.inf), -1.0),  # e = -2 - 1.8e-15: just below E_L
    (7.999, +1.0),
    (12.001, -1.0),
], ids=["e=+2+ulp", "e=-2-ulp", "e=+2.001", "e=-2.001"])
def test_error_just_outside_the_band_is_bang_bang(force, sign, form, n):
    error = COMMAND - float(force)
    assert error > E_U if sign > 0 else error < E_L
    controller = make_controller(ControllerConfig(), n, form=form)
    out = _values(controller.update(COMMAND, float(force), 0.0))
    assert out == [sign * V] * len(out)
    assert not any(_values(controller.in_band))


# --- the force-limit cut in position mode (the jaw opening) ---------------------------------
@pytest.mark.parametrize("n", SIZES, ids=["scalar", "vector"])
@pytest.mark.parametrize("form", FORMS)
def test_force_limit_cuts_the_drive_while_opening(form, n):
    """Above the limit the drive is cut and stays cut in position mode too."""
    limit = 50.0
    travel = 0.020  # m: the jaw at 20 mm, opening to OPEN_POSITION
    # Raw steps to the limit and past it: the plausibility check off (it would hold a
    # one-tick step over; tests/test_load_cell_plausibility.py).
    controller = make_controller(ControllerConfig(force_limit=limit, force_rate_bound=math.inf),
                                 n, form=form, angle=GEAR * travel)
    _set(controller, "force_mode", False)
    _set(controller, "position_target", OPEN_POSITION)
    angle = GEAR * travel

    def tick(force: float) -> list:
        return _values(controller.update(COMMAND, force, angle))

    opening = tick(5.0)
    assert opening == [-V] * len(opening), "the servo opens at full voltage"
    assert tick(limit) == opening, "at the limit is not above it"
    assert not any(_values(controller.tripped))
    assert tick(float(np.nextafter(limit, np.inf))) == [0.0] * len(opening)
    assert all(_values(controller.tripped))
    assert not any(_values(controller.force_mode)), "still in position mode"
    for force in (5.0, 0.0):
        assert tick(force) == [0.0] * len(opening), "the cut latches"
        assert all(_values(controller.tripped))
    controller.clear_trip()
    assert tick(5.0) == opening


# --- through the evaluator: a load-cell spike while the jaw opens, and while it recovers -----
GOOD = ImpedanceParams(m=0.01, b=14.0, k=2.5)  # near the nominal optimum (README)
#: Cycle 1 opens from cycle 0's 10 N hold at 20 mm of travel: on nominal the opening takes
#: about 0.36 s (measured), so a spike 0.05 s into the cycle lands in it. The spike trips
#: the cycle, whose recovery (the servo opening the jaw, about 0.3 s) is under way 0.2 s
#: into the cycle: the second spike lands in it. 200 N on top of at most 10 N of true force
#: reads above the 147 N limit; the true force never comes near it. The load-cell
#: plausibility check is off here (force_rate_bound=inf): on, it holds a one-sample spike
#: over and nothing trips (tests/test_load_cell_plausibility.py).
SPIKES = ("spike:load_cell:cycle=1,at=0.05,size=200", "spike:load_cell:cycle=1,at=0.2,size=200")
CHECK = 0.01  # s, the evaluator's check_every: a cycle ends at the first check after a trip


def test_load_cell_above_the_limit_while_opening_and_recovering_is_cut_and_reported():
    injector = FaultInjector(faults=[Fault.parse(s) for s in SPIKES])
    unchecked = ControllerConfig(force_rate_bound=math.inf)
    with Plant.make(object="nominal") as plant, InStepEvaluator(
            plant=plant, faults=injector, controller=unchecked) as evaluator:
        first = evaluator.run_cycle(GOOD)
        trace = evaluator.record(20_000)
        spiked = evaluator.run_cycle(GOOD)
        again = evaluator.run_cycle(GOOD)
    assert not first.failed and math.isfinite(first.cost)
    # Reported: the cycle failed on the force limit, scored 0, and was recovered.
    assert spiked.tripped and spiked.failed == "force limit" and spiked.cost == math.inf
    assert spiked.duration <= 0.05 + CHECK + 1e-9, "the cycle ended at the first spike"
    assert [(r.cycle, r.reason, r.action) for r in evaluator.recoveries] == [
        (1, "force limit", "opened")]
    assert evaluator.recoveries[0].jaw_position == pytest.approx(OPEN_POSITION, abs=5e-4)
    assert not again.failed and math.isfinite(again.cost), "learning goes on"
    assert injector.peak_force < 0.2 * LOAD_CELL_RATING_N, "only the reading was high"
    # Cut: the voltage applied at each spike's tick is 0, where the servo was opening the
    # jaw at the tick before (position mode: not in the band, the travel shrinking).
    t, force, voltage = trace.column("t"), trace.column("force"), trace.column("voltage")
    angle, in_band = trace.column("angle"), trace.column("in_band")
    ticks = np.flatnonzero(force > LOAD_CELL_RATING_N)
    starts = [spiked.start_time + Fault.parse(s).at for s in SPIKES]
    assert len(ticks) == len(SPIKES)
    for tick, start in zip(ticks, starts, strict=True):
        assert t[tick] == pytest.approx(start, abs=1e-9)
        assert voltage[tick] == 0.0, "the drive is cut at once"
        assert voltage[tick - 1] < 0.0, "the servo was driving the jaw open"
        assert in_band[tick - 1] == 0.0 and in_band[tick] == 0.0
        assert angle[tick] < angle[tick - 10], "the jaw was opening"
