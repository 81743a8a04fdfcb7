"""Open-loop runs: a scene under a voltage profile, recorded as time series."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from pso_mujoco.model.params import DEFAULT_CURRENT_UPDATE, ObjectParams
from pso_mujoco.model.plant import Plant

__all__ = ["Trajectory", "record", "run_open_loop"]

VoltageProfile = float | Callable[[float], float] | np.ndarray


@dataclass(frozen=True)
class Trajectory:
    """Time series of one run, one row per recorded physics step (SI units)."""

    t: np.ndarray  # s, time at the end of the step
    voltage: np.ndarray  # V, held during the step
    current: np.ndarray  # A
    jaw_position: np.ndarray  # m, closing travel
    jaw_velocity: np.ndarray  # m/s
    rotor_angle: np.ndarray  # rad, encoder
    contact_force: np.ndarray  # N, load cell


def run_open_loop(
    *,
    voltage: VoltageProfile,
    duration: float,
    object: str | ObjectParams = "nominal",
    motor: str = "callback",
    current_update: str = DEFAULT_CURRENT_UPDATE,
    **scene_options,
) -> Trajectory:
    """Build a plant, apply ``voltage`` for ``duration`` seconds, and record it.

    ``voltage`` is a constant (V), a function of time ``v(t)`` evaluated at the
    start of each step, or an array with one value per physics step.
    ``scene_options`` go to :class:`pso_mujoco.model.scene.SceneConfig`
    (``motor_params``, ``drive``, ``sim``).
    """
    with Plant.make(object=object, motor=motor, current_update=current_update,
                    **scene_options) as plant:
        return record(plant, voltage=voltage, duration=duration)


def record(plant: Plant, *, voltage: VoltageProfile, duration: float) -> Trajectory:
    """Step an entered ``plant`` from its present state under ``voltage`` and record it."""
    if not (math.isfinite(duration) and duration > 0):
        raise ValueError(f"duration must be finite and > 0 (s), got {duration!r}")
    steps = int(round(duration / plant.timestep))
    volts = _voltage_samples(voltage, steps, plant.time, plant.timestep)
    limit = plant.config.drive.supply_voltage
    if np.any(np.abs(volts) > limit * (1 + 1e-12)):
        raise ValueError(
            f"voltage must stay within ±{limit} V (the supply), got a peak of "
            f"{np.max(np.abs(volts))!r} V"
        )
    rows = np.empty((steps, 6))
    for k in range(steps):
        plant.voltage = volts[k]
        plant.step()
        rows[k] = (plant.time, plant.current, plant.jaw_position, plant.jaw_velocity,
                   plant.rotor_angle, plant.contact_force)
    return Trajectory(t=rows[:, 0], voltage=volts, current=rows[:, 1],
                      jaw_position=rows[:, 2], jaw_velocity=rows[:, 3],
                      rotor_angle=rows[:, 4], contact_force=rows[:, 5])


def _voltage_samples(voltage: VoltageProfile, steps: int, t0: float, h: float) -> np.ndarray:
    if callable(voltage):
        return np.array([float(voltage(t0 + k * h)) for k in range(steps)])
    values = np.asarray(voltage, dtype=float)
    if values.ndim == 0:
        if not math.isfinite(float(values)):
            raise ValueError(f"voltage must be finite, got {float(values)!r}")
        return np.full(steps, float(values))
    if values.shape != (steps,):
        raise ValueError(
            f"voltage array must have one value per physics step, shape ({steps},), "
            f"got shape {values.shape}"
        )
    if not np.all(np.isfinite(values)):
        raise ValueError("voltage array must be finite, got nan or inf")
    return values
