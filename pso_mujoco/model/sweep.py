"""The load-cell reading in the controller's band, against the transfer function of docs/physics.md.

A sine sweep of the open-loop plant in contact (issue 23): the jaw closes at full voltage
into the object, then the voltage is ``bias + amplitude·sin(2πf·t)``; the steady sinusoid
of the reading is fitted by least squares (a sine, a cosine and a quadratic trend for the
slow pole, over whole periods) and compared with

    F(s)/V(s) = N Km Zo / ((L s + R)(Zj + Zo) + Km Kb N² s)        (analytic.LumpedPlant)

**What a reading means.** The voltage is held over each physics step (a zero-order hold,
whose continuous equivalent is the sampled sine delayed by h/2), and the reading after a
step is the force of that step, with the step's own voltage in it (``actearly``: the
motor force of a step uses the current at its end). So the reading of the step starting at
t_k is compared with the closed form at t_k + h driven by the held voltage: a phase of
ωh/2 ahead of the sine sampled at t_k (4.5° at 50 Hz with the 0.5 ms step).
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass

import numpy as np

from pso_mujoco.model.analytic import LumpedPlant
from pso_mujoco.model.params import SPRING_PAD_MASS
from pso_mujoco.model.plant import Plant

__all__ = ["Response", "backward_difference_force", "closed_form_force", "steady_force_response",
           "switch_reading"]

#: kg, the carriage's own mass (gripper.xml: carriage block and nut, 0.1 kg).
CARRIAGE_MASS = 0.1


@dataclass(frozen=True)
class Response:
    """A reading's steady sinusoid against the closed form at one frequency."""

    frequency: float  # Hz
    gain: complex  # N/V, measured (the reading's phasor over the voltage's)
    closed_form: complex  # N/V, F/V at 2πf·j with the hold's h/2 delay

    @property
    def amplitude_error(self) -> float:
        """Relative error of |F/V| (0.01: 1 % high)."""
        return abs(self.gain) / abs(self.closed_form) - 1.0

    @property
    def phase_error(self) -> float:
        """Degrees the reading leads the closed form by, in (-180, 180]."""
        return math.degrees(np.angle(self.gain / self.closed_form))


def _lumped(plant: Plant) -> LumpedPlant:
    obj = plant.config.object
    return LumpedPlant(motor=plant.config.motor_params, drive=plant.config.drive,
                       carriage_mass=CARRIAGE_MASS, pad_mass=SPRING_PAD_MASS,
                       stiffness=obj.stiffness, object_damping=obj.damping)


def closed_form_force(plant: Plant, frequency: float) -> complex:
    """N/V: the F/V of docs/physics.md at 2πf·j for ``plant``'s motor, drive and spring object, with
    the zero-order hold's delay h/2 and the reading taken at the end of the step (h):
    e^(jωh/2) ahead of the sine sampled at the step's start."""
    tf = _lumped(plant).force_per_voltage()
    s = 2j * math.pi * frequency
    value = np.polyval(tf.num, s) / np.polyval(tf.den, s)
    return complex(value * np.exp(s * plant.timestep / 2))


def backward_difference_force(plant: Plant, frequency: float) -> complex:
    """N/V: the F/V of docs/physics.md as one-step implicit Euler integrates it, at 2πf·j.

    The same transfer function with every mechanical s (the jaw's and the pad's velocity
    and acceleration) replaced by the backward difference (1 − e^(−sh))/h, the current's s
    kept (the motor's exact current update), and the same hold and end-of-step reading as
    :func:`closed_form_force`. What the ``contact="implicit"`` plant should follow when the
    contact is not compliant: its residual against the closed form is the integrator's
    first-order error, ~ωh/2 on the pad's damping and 2·ωh/2 on its inertia.
    """
    obj, motor, drive = plant.config.object, plant.config.motor_params, plant.config.drive
    h, gear = plant.timestep, drive.gear
    s = 2j * math.pi * frequency
    mech = (1.0 - np.exp(-s * h)) / h
    z_jaw = (motor.rotor_inertia * gear**2 + CARRIAGE_MASS) * mech**2 + (
        motor.viscous_friction * gear**2 * mech)
    z_obj = SPRING_PAD_MASS * mech**2 + obj.damping * mech + obj.stiffness
    value = gear * motor.torque_constant * z_obj / (
        (motor.inductance * s + motor.resistance) * (z_jaw + z_obj)
        + motor.torque_constant * motor.back_emf_constant * gear**2 * mech)
    return complex(value * np.exp(s * h / 2))


def steady_force_response(plant: Plant, frequency: float, *, amplitude: float = 6.0,
                          bias: float = 4.0, close_time: float = 0.3, settle: float = 0.2,
                          periods: int = 4) -> Response:
    """Close ``plant`` (entered, at reset) on its spring object at full voltage for
    ``close_time`` s, then drive ``bias + amplitude·sin(2πf·t)`` (V); fit the load cell's
    steady sinusoid over ``periods`` periods after ``settle`` s (at least two periods)."""
    if plant.config.object.kind != "spring":
        raise ValueError(f"steady_force_response: {plant.config.object.name!r} is not a spring "
                         "object (the closed form is the spring pad's)")
    h = plant.timestep
    plant.voltage = plant.config.drive.supply_voltage
    plant.step(int(round(close_time / h)))
    start = plant.time
    omega = 2.0 * math.pi * frequency
    skip = int(round(max(settle, 2.0 / frequency) / h))
    count = int(round(periods / frequency / h))
    times, readings = np.empty(count), np.empty(count)
    for k in range(skip + count):
        t = plant.time - start
        plant.voltage = bias + amplitude * math.sin(omega * t)
        plant.step()
        if k >= skip:
            times[k - skip], readings[k - skip] = t, plant.contact_force
    centred = times - times.mean()
    basis = np.column_stack([np.sin(omega * times), np.cos(omega * times),
                             np.ones_like(times), centred, centred**2])
    (a, b, *_), *_ = np.linalg.lstsq(basis, readings, rcond=None)
    # a·sin ωt + b·cos ωt = Im{(a + jb)·e^(jωt)}: the phasor on the sine is a + jb
    return Response(frequency=frequency, gain=complex(a, b) / amplitude,
                    closed_form=closed_form_force(plant, frequency))


def switch_reading(plant: Plant, *, force: float = 10.0, before: float = 0.010,
                   after: float = 0.030, settle: float = 0.050
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A full-voltage reversal at ``force`` (N) from a static stall there.

    The plant (entered) is put at the linear model's static stall at ``force`` on its spring
    object (jaw at contact + F/K, pad squeezed F/K, current F/(N·Km)), the voltage that holds
    it held for ``settle`` s (the contact takes up its own static squeeze), then +V for
    ``before`` s and −V for ``after`` s. Returns (times s, the readings N, the closed form's
    force N at the same instants): the settled reading plus the linear model's deviation
    from that equilibrium under the same held voltages (scipy's exact zero-order-hold
    discretisation), each reading compared with the end of its step.
    """
    import mujoco
    from scipy import signal

    from pso_mujoco.model.scene import set_jaw_travel

    obj = plant.config.object
    if obj.kind != "spring":
        raise ValueError(f"switch_reading: {obj.name!r} is not a spring object")
    lumped = _lumped(plant)
    gain = lumped.stall_force_per_volt()
    hold = force / gain  # V
    squeeze = force / obj.stiffness
    set_jaw_travel(plant.model, plant.data, plant.contact_travel + squeeze)
    spring = plant.model.joint("object/spring")
    plant.data.qpos[int(spring.qposadr[0])] = -squeeze
    plant.data.act[plant._act] = hold / plant.config.motor_params.resistance
    mujoco.mj_forward(plant.model, plant.data)
    h = plant.timestep
    plant.voltage = hold
    plant.step(int(round(settle / h)))
    settled = plant.contact_force
    supply = plant.config.drive.supply_voltage
    volts = np.concatenate([np.full(int(round(before / h)), supply),
                            np.full(int(round(after / h)), -supply)])
    readings = np.empty(len(volts))
    for k, v in enumerate(volts):
        plant.voltage = v
        plant.step()
        readings[k] = plant.contact_force
    tf = lumped.force_per_voltage()
    # y[k] is the output at k·h after the inputs before it: the reading of step k is y[k+1]
    inputs = np.append(volts - hold, 0.0)
    with warnings.catch_warnings():  # ZOH's numerator has a zero leading term: harmless
        warnings.simplefilter("ignore", signal.BadCoefficients)
        discrete = signal.cont2discrete((tf.num, tf.den), h, method="zoh")
        deviation = signal.dlsim((discrete[0], discrete[1], h), inputs)[1][1:, 0]
    times = h * np.arange(1, len(volts) + 1)
    return times, readings, settled + deviation
