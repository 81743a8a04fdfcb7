"""Pinned summaries: a refactor changes no behaviour.

``tests/data/pinned_summaries.json`` was written by :func:`pinned` and
:func:`reproduction_pins` on the commit before the package was split into layers
(issue 11), and is compared here bit for bit: every number of the job's summary
(online, native motor with realistic sensors, batch, a mid-run change, the sponge, the
fixed and pure-impedance baselines with a fault), every iteration's costs, and the
reproduction's learning and adaptation records on both plants. Wall-clock fields are
left out, and so is the settle time, whose two definitions were made one on purpose
(README, "Settle time"). Regenerate only for a change that is meant to change
behaviour (``python tests/test_pinned.py`` rewrites the file), diff it, and say so in its
commit.
"""

from __future__ import annotations

import json
import os

import numpy as np
import pytest

from pso_mujoco.control.sensors import SensorModel
from pso_mujoco.evaluate.faults import Fault
from pso_mujoco.job import JobConfig, run_job, summary
from pso_mujoco.studies import reproduction as rp

DATA = os.path.join(os.path.dirname(__file__), "data", "pinned_summaries.json")

CONFIGS = {
    "online_soft": dict(object="soft", iterations=3, particles=4, seed=3),
    "online_nominal_native_realistic": dict(object="nominal", iterations=2, particles=3, seed=5,
                                            motor="native", sensors="realistic"),
    "batch_nominal": dict(object="nominal", iterations=3, particles=4, seed=1, mode="batch",
                          threads=2),
    "change_nominal_to_soft": dict(object="nominal", iterations=4, particles=3, seed=2,
                                   change_to="soft", change_at=3),
    "sponge": dict(object="sponge", iterations=2, particles=2, seed=0),
    "fixed_hard": dict(object="hard", iterations=1, particles=2, seed=0, controller="fixed"),
    "impedance_nominal_fault": dict(object="nominal", iterations=2, particles=3, seed=4,
                                    controller="impedance",
                                    faults=("spike:load_cell:at=2.0,size=30,duration=0.001",)),
}


def pinned(options: dict) -> dict:
    """The job's summary for ``options`` (plain data), less wall time and settle time."""
    options = dict(options)
    if options.get("sensors") == "realistic":
        options["sensors"] = SensorModel.realistic()
    if "faults" in options:
        options["faults"] = tuple(Fault.parse(spec) for spec in options["faults"])
    result = run_job(JobConfig(final_hold=0.5, **options))
    data = summary(result, video=None, figure="")
    for key in ("wall_time_s", "realtime_factor", "video", "figure"):
        data.pop(key)
    data["final"].pop("settle_time_s")
    data["reports"] = [[r.best_cost, r.bangbang_fraction, r.peak_force, r.trips, r.failures,
                        r.forgot, r.reevaluated_cost, [float(c) for c in r.costs]]
                       for r in result.reports]
    data["final_trace_force_sum"] = float(np.sum(result.final.force))
    return json.loads(json.dumps(data))


def _strip(value):
    if isinstance(value, dict):
        return {k: _strip(v) for k, v in value.items() if k not in ("wall", "settle")}
    if isinstance(value, list):
        return [_strip(v) for v in value]
    return value


def reproduction_pins() -> dict:
    settings = rp.Settings(seeds=1, iterations=2, particles=3, adapt_iterations=1, processes=1)
    out = {}
    for plant, variant in (("paper", "main"), ("mujoco", "main"), ("paper", "no_bang_bang")):
        result = rp.run_task(rp.Task(plant=plant, variant=variant, seed=0), settings)
        out[f"{plant}_{variant}"] = _strip(json.loads(json.dumps(result, default=float)))
    return out


@pytest.fixture(scope="module")
def expected() -> dict:
    with open(DATA) as handle:
        return json.load(handle)


@pytest.mark.parametrize("name", list(CONFIGS))
def test_job_summary_is_pinned(name, expected):
    assert pinned(CONFIGS[name]) == expected[name]


def test_reproduction_records_are_pinned(expected):
    assert reproduction_pins() == expected["reproduction"]


if __name__ == "__main__":  # regenerate the pins (a change meant to change behaviour only)
    pins = {name: pinned(options) for name, options in CONFIGS.items()}
    pins["reproduction"] = reproduction_pins()
    with open(DATA, "w") as handle:
        json.dump(pins, handle, indent=1)
