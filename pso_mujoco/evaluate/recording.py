"""A log of the testbed under a rich excitation, for identification (``scripts/record.py``).

:func:`record_log` runs one plant (a :class:`~pso_mujoco.model.plantfile.PlantSpec`: any
motor and drive) and writes what a rig's logger would: the voltage, the current, the
encoder angle and the load cell at a uniform sample period, in the columns of
:data:`pso_mujoco.model.identify.LOG_COLUMNS`. The voltage is held between samples; the
sensors are read at each sample, before its voltage is applied.

**The profile** (:func:`reference`): the plant's own position servo
(:func:`~pso_mujoco.control.servo.servo_gains`, on the true angle and speed) tracks a
travel reference of steps and a chirp, first in free motion (2 to 8 mm of travel, short of
the object at 10 mm), then pressed into the object (squeezes of 8 to 24 mm, a chirp of
±5 mm that never lets go), so that the voltage it logs is rich: saturating steps and a sweep
from 1 to 15 Hz. ``contact=False`` stops before the object: a log in which the load cell
sees nothing (Km, B and J are then not separable, and the object not seen at all).

**Noise** (``noise=True``): encoder quantisation (1024 counts per revolution, as
:meth:`~pso_mujoco.control.sensors.SensorModel.realistic`), 0.03 N rms on the load cell
and 5 mA rms on the current sensor, from ``rng``.

The physics step is the plant's step rule (:func:`~pso_mujoco.model.plantfile.automatic_timestep`),
refined to a whole fraction of the sample period, with the current's exact update
(``current_update="exact"``): the recording is as close to the continuous plant as the
testbed gets.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from pso_mujoco.control.sensors import SensorModel
from pso_mujoco.control.servo import servo_gains
from pso_mujoco.model.identify import Log
from pso_mujoco.model.params import ObjectParams, SimParams
from pso_mujoco.model.plant import Plant
from pso_mujoco.model.plantfile import PlantSpec

__all__ = ["CURRENT_NOISE", "record_log", "reference"]

#: A rms, the current sensor's noise with noise=True (a shunt amplifier's, about 0.05 % of 10 A).
CURRENT_NOISE = 5e-3

#: (time s, travel m) corners of the free-motion reference: steps, then the chirp's centre.
_FREE_STEPS = ((0.05, 0.004), (0.30, 0.007), (0.50, 0.003), (0.70, 0.006))
_FREE_CHIRP = (0.90, 1.50, 0.005, 0.002)  # start s, end s, centre m, amplitude m
#: Squeeze steps (s after the contact phase starts, m of squeeze) and the squeeze chirp.
_SQUEEZE_STEPS = ((0.0, 0.014), (0.35, 0.024), (0.65, 0.010), (0.95, 0.018))
_SQUEEZE_CHIRP = (1.25, 2.05, 0.016, 0.005)


def _chirp(t: float, start: float, end: float, centre: float, amplitude: float) -> float:
    """centre + amplitude·sin(phase), the frequency sweeping 1 -> 15 Hz linearly."""
    f0, f1 = 1.0, 15.0
    s = t - start
    rate = (f1 - f0) / (end - start)
    return centre + amplitude * math.sin(2.0 * math.pi * (f0 * s + 0.5 * rate * s * s))


def reference(t: float, *, contact_travel: float, contact: bool = True) -> float:
    """m, the profile's travel reference at time ``t`` (module docstring)."""
    if t < _FREE_CHIRP[0]:
        travel = 0.0
        for start, value in _FREE_STEPS:
            if t >= start:
                travel = value
        return travel
    if t < _FREE_CHIRP[1] or not contact:
        return _chirp(min(t, _FREE_CHIRP[1]), *_FREE_CHIRP)
    s = t - _FREE_CHIRP[1]
    if s < _SQUEEZE_CHIRP[0]:
        squeeze = 0.0
        for start, value in _SQUEEZE_STEPS:
            if s >= start:
                squeeze = value
        return contact_travel + squeeze
    return contact_travel + _chirp(min(s, _SQUEEZE_CHIRP[1]), *_SQUEEZE_CHIRP)


def duration(contact: bool = True) -> float:
    """s, the profile's length."""
    return _FREE_CHIRP[1] + (_SQUEEZE_CHIRP[1] if contact else 0.0)


def record_log(*, plant: PlantSpec | None = None, object: str | ObjectParams = "nominal",
               sample_period: float = 5e-4, contact: bool = True, noise: bool = False,
               rng: np.random.Generator | None = None) -> Log:
    """The log of ``plant`` (None: the paper's) gripping ``object`` under the profile
    (module docstring)."""
    plant = plant or PlantSpec()
    if noise and not isinstance(rng, np.random.Generator):
        raise TypeError(f"rng must be a numpy.random.Generator with noise=True, got {rng!r}")
    if isinstance(object, str) and plant.object(object):
        object = plant.object(object)
    substeps = max(1, math.ceil(sample_period / plant.sim.timestep - 1e-9))
    sim = SimParams(timestep=sample_period / substeps, integrator=plant.sim.integrator)
    kp, kd = servo_gains(plant.motor, plant.drive, servo=plant.servo)
    counts = SensorModel.realistic().encoder_counts
    quantum = 2.0 * math.pi / counts
    samples = int(round(duration(contact) / sample_period))
    rows = np.empty((samples, 5))
    # The plant as its spec says, its screw and drive realism included (the identification's
    # linear model has none of them: pso_mujoco.model.identify says what that does).
    with Plant.make(object=object, **{**plant.scene_options(), "sim": sim},
                    current_update="exact") as p:
        gear, limit, contact_travel = p.gear, plant.drive.supply_voltage, p.contact_travel
        model, data = p.model, p.data
        previous = reference(0.0, contact_travel=contact_travel, contact=contact)
        for k in range(samples):
            t = k * sample_period
            mujoco.mj_forward(model, data)  # the sensors at this sample's state
            target = reference(t, contact_travel=contact_travel, contact=contact)
            rate = (target - previous) / sample_period
            previous = target
            volts = kp * (gear * target - p.rotor_angle) + kd * (gear * rate - p.rotor_speed)
            volts = min(limit, max(-limit, volts))
            rows[k] = (t, volts, p.current, p.rotor_angle, p.contact_force)
            p.voltage = volts
            p.step(substeps)
    if noise:
        rows[:, 2] += CURRENT_NOISE * rng.standard_normal(samples)
        rows[:, 3] = np.floor(rows[:, 3] / quantum) * quantum
        rows[:, 4] += SensorModel.realistic().force_noise * rng.standard_normal(samples)
    return Log(*rows.T, source="testbed")
