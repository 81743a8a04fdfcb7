"""Closed-form models of the gripper: the formulas the simulation is checked against.

Linear lumped model of the physics section (docs/physics.md). Jaw travel q (m), current
i (A), voltage V, screw gear N = 2π/lead (rad/m):

    L di/dt = V − R i − Kb N q̇                       (armature circuit)
    (J N² + m_c) q̈ + B N² q̇ = N Km i − F              (screw, reflected to the jaw)
    F = m_p ẍ + c ẋ + K x,  x = q − q_contact          (object; F = 0 out of contact)

so that in contact, with Zj(s) = (J N² + m_c) s² + B N² s and Zo(s) = m_p s² + c s + K,

    F(s)/V(s) = Zo N Km / ((L s + R)(Zj + Zo) + Km Kb N² s).

At s → 0 this is N·Km/R (the stall force per volt): the spring's reaction on
the screw removes the pure integrator that the paper's eq. (5) has.

Pure numpy/scipy: no mujoco import.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import signal

from pso_mujoco.model.params import DriveParams, MotorParams

__all__ = ["LumpedPlant", "hybrid_peak_force_bound"]


@dataclass(frozen=True)
class LumpedPlant:
    """The gripper as a linear system, from the same parameters as the MuJoCo scene."""

    motor: MotorParams
    drive: DriveParams
    carriage_mass: float  # kg, m_c: carriage, nut and moving jaw
    pad_mass: float = 0.0  # kg, m_p: the object's moving pad (0 for free motion)
    stiffness: float = 0.0  # N/m, K (0 for free motion)
    object_damping: float = 0.0  # N·s/m, c

    @property
    def gear(self) -> float:
        return self.drive.gear

    @property
    def jaw_mass(self) -> float:
        """Reflected rotor inertia plus carriage, kg: J·N² + m_c."""
        return self.motor.rotor_inertia * self.gear**2 + self.carriage_mass

    @property
    def jaw_damping(self) -> float:
        """Reflected viscous friction, N·s/m: B·N²."""
        return self.motor.viscous_friction * self.gear**2

    def _polys(self):
        m, n = self.motor, self.gear
        z_jaw = np.array([self.jaw_mass, self.jaw_damping, 0.0])
        z_obj = np.array([self.pad_mass, self.object_damping, self.stiffness])
        electrical = np.array([m.inductance, m.resistance])
        emf = np.array([m.torque_constant * m.back_emf_constant * n**2, 0.0])
        denominator = np.polyadd(np.polymul(electrical, z_jaw + z_obj), emf)
        return z_jaw + z_obj, z_obj, denominator

    def force_per_voltage(self) -> signal.TransferFunction:
        """F(s)/V(s) in contact (N/V)."""
        _, z_obj, den = self._polys()
        num = z_obj * self.gear * self.motor.torque_constant
        return signal.TransferFunction(np.trim_zeros(num, "f"), np.trim_zeros(den, "f"))

    def current_per_voltage(self) -> signal.TransferFunction:
        """I(s)/V(s) (A/V), with back-EMF, in free motion or in contact."""
        z_total, _, den = self._polys()
        return _cancel_common_s(np.trim_zeros(z_total, "f"), np.trim_zeros(den, "f"))

    def speed_per_voltage(self) -> signal.TransferFunction:
        """Jaw speed Q̇(s)/V(s) (m/s per V)."""
        _, _, den = self._polys()
        num = np.array([self.gear * self.motor.torque_constant, 0.0])
        return _cancel_common_s(num, np.trim_zeros(den, "f"))

    def steady_free_motion(self, voltage: float) -> tuple[float, float]:
        """(current A, rotor speed rad/s) in free motion at constant voltage."""
        speed = self.motor.no_load_speed(voltage)
        return self.motor.no_load_current(voltage), speed

    def stall_force_per_volt(self) -> float:
        """DC gain of F/V in contact: N·Km/R (N/V)."""
        return self.gear * self.motor.torque_constant / self.motor.resistance


def _cancel_common_s(num: np.ndarray, den: np.ndarray) -> signal.TransferFunction:
    """Divide out a shared root at s = 0 (free motion has one in both)."""
    while len(num) > 1 and len(den) > 1 and num[-1] == 0 and den[-1] == 0:
        num, den = num[:-1], den[:-1]
    return signal.TransferFunction(num, den)


def hybrid_peak_force_bound(
    *,
    motor: MotorParams,
    drive: DriveParams,
    stiffness: float,
    object_damping: float,
    pad_mass: float,
    jaw_mass: float,
    force_command: float,
    error_lower: float,
    control_period: float,
    sensor_delay: float,
) -> float:
    """Highest load-cell force (N) the hybrid controller can reach on a linear object.

    Whatever the impedance parameters do inside the band, a sampled force above
    F_cmd − E_L makes the next tick apply −V. Until then the force can grow by:

    * the spring, while the jaw keeps moving: the reversed current crosses zero
      within τ_e·ln 2 (τ_e = L/R, from at most +V/R towards −V/R), and the jaw
      moves no faster than v_max = Km·(V/R)/(B·N) (all torque into B); the
      sample and the tick add at most ``sensor_delay + control_period``:
      K·v_max·(t_d + τ_e ln 2);
    * the object's damping at that speed: c·v_max;
    * the pad's inertia under the jolt of one tick's voltage swing: the current
      changes by at most 2V·h/L, the motor force by N·Km times that, shared by
      the jaw and pad masses: m_p·N·Km·(2V·h/L)/(M_jaw + m_p).
    """
    v = drive.supply_voltage
    v_max = motor.torque_constant * (v / motor.resistance) / (
        motor.viscous_friction * drive.gear)
    delay = sensor_delay + control_period + motor.electrical_time_constant * math.log(2.0)
    spring = stiffness * v_max * delay
    damper = object_damping * v_max
    jolt_current = 2.0 * v * control_period / motor.inductance
    jolt = pad_mass * drive.gear * motor.torque_constant * jolt_current / (jaw_mass + pad_mass)
    return force_command - error_lower + spring + damper + jolt
