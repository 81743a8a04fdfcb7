"""The paper's own plant, eq. (4)–(6): the model (pure numpy and scipy, no mujoco).

Its evaluator, behind the same controller and tuner as the MuJoCo plant, is
:class:`pso_mujoco.evaluate.paper.PaperEvaluator`.

**Model.** Eq. (1) of the paper with Table I, read as the paper writes it::

    θ(s)/V(s) = Km / (s (J L s² + (J R + B L) s + "B R + Kb")),        eq. (4)
    F = K1 θ,   F(s)/V(s) = 0.1 K1 / (6e-7 s³ + 0.00604 s² + 0.5 s),  eq. (5), (6)

* The paper's constant term "B R + Kb" is 0.2·2 + 0.1 = 0.5. The dimensionally
  right term is B R + Km Kb = 0.41 (what the MuJoCo plant and
  :class:`~pso_mujoco.model.params.MotorParams` have); ``paper_denominator=False``
  uses it. The paper's 0.5 is the exact model of a motor with Kb' = Kb/Km =
  1 V·s/rad instead of 0.1 (:func:`paper_equivalent_motor`).
* θ is the rotor angle (rad) measured from the contact point, so K1 is in N/rad.
  The paper writes K1 in N/m ("1000 N/m"); on this plant it multiplies an angle.
  Nominal K1 = 1000, changed environment K1 = 200 (Sec. V): numerically the
  "nominal" and "soft" objects of :data:`~pso_mujoco.model.params.OBJECTS`.
* **The spring cannot pull (our addition).** The paper's F = K1 θ is linear and
  would pull the rotor back for θ < 0. Here F = K1 · max(θ, 0): an object only
  pushes. The grip cycle needs it: opening drives θ to a negative value (a gap
  before the object) where F = 0.
* **No reaction.** F does not act back on the motor: the angle integrates the
  voltage whatever K1 is (the pure integrator of eq. 4). A change of K1 mid-run
  therefore only rescales F; the state (θ, θ̇, θ̈) carries on untouched.

**Exact simulation.** The state x = (θ, θ̇, θ̈) of the controllable realisation of
eq. (4) is stepped by its zero-order-hold discretisation at ``timestep``
(``scipy.signal.cont2discrete``, a matrix exponential): with the voltage held over
each step, as the controller's sample-and-hold does, the samples are exact.

**Sensors and delay.** The encoder reads ``rotor_angle`` = θ + ``contact_angle``:
its zero is the open position, ``contact_angle`` rad before the contact point.
:class:`PaperEvaluator` hands the controller the force and angle of one plant
step before the tick: one plant step older than the MuJoCo plant's in-step controller
reads since issue 23, kept on purpose (the supply voltage's rule rests on it; the
evaluator's module docstring says why).

**Controller form.** Both forms of :mod:`pso_mujoco.control` run here; the
default (:data:`DEFAULT_FORM`) is the indirect one, as on the MuJoCo plant. The
plant keeps the pure integrator V → θ, so the direct form of eq. (2) on the force
error, ``u = m ë + b ė + k e`` (V), already gives zero steady-state error; the
indirect form (admittance + position servo, the paper's Sec. I: force loop outside,
position loop inside) leaves e = k x_r, which the swarm drives to k → 0.01
(a residual k/(k + K1) of 1e-5). Measured (docs/reports/reproduction.md): the indirect
form learns one optimum on every seed and re-tunes it after the change (b ∝ K1);
the direct form's landscape splits between a relay at the k = 1000 V/N bound
(bang-bang inside the band: lower ISE, nothing to adapt) and a plateau of
saturated linear settings. The controller's ``gear`` is 1 (the angle *is* the
position: x_r in rad, k in N/rad), and its servo gains are placed for this
plant (:func:`paper_controller_config`).

**Supply voltage.** The paper gives no V. At the MuJoCo plant's 24 V this plant's
force rises 4.8 N per millisecond at K1 = 1000 (K1·Km·V/(B R + Kb)): it jumps the
4 N error band within a control tick and the bang-bang overshoots far past it
whatever (m, b, k) are, so there is little for the swarm to learn
(docs/reports/reproduction.md). We use :data:`PAPER_SUPPLY_VOLTAGE` = 3 V, the largest
whole volt at which a full reverse applied at band entry brakes the rotor inside
the band (:func:`reversal_peak_force`).
The gap before the object (:data:`OPEN_GAP`) is crossed at that voltage in the
MuJoCo plant's gap time.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np
from scipy import signal

from pso_mujoco.model.params import (
    DEFAULT_DRIVE,
    DEFAULT_SIM,
    OPEN_POSITION,
    TABLE_I,
    MotorParams,
    _require_positive,
    object_params,
)

__all__ = [
    "K1_CHANGED",
    "K1_NOMINAL",
    "OPEN_GAP",
    "PAPER_SUPPLY_VOLTAGE",
    "PaperPlant",
    "PaperPlantConfig",
    "denominator",
    "force_transfer_function",
    "paper_equivalent_motor",
    "position_transfer_function",
]

#: K1 of eq. (6), N/rad (the paper writes N/m): the paper's nominal 1000.
K1_NOMINAL = object_params("nominal").stiffness
#: K1 after the environment change of Sec. V, N/rad: the paper's 200.
K1_CHANGED = object_params("soft").stiffness
#: Supply (V) on this plant, the bang-bang's ±V: the paper gives none. The largest whole volt
#: at which a full reverse, applied when the sampled force enters the ±2 N band from below,
#: stops the rotor before the force leaves the band at its far edge (K1 = 1000, 1 kHz
#: control, the sampling delay below): :func:`reversal_peak_force`, tests and docs. At the
#: MuJoCo plant's 24 V the force rises 4.8 N per control tick and jumps the 4 N band.
PAPER_SUPPLY_VOLTAGE = 3.0
#: s, full-voltage time across the gap, as on the MuJoCo plant: its jaw opens 5 mm before
#: the spring objects' faces (open at 5 mm of travel, faces at 10 mm) and closes at 46.6 mm/s.
_GAP_TIME = OPEN_POSITION / DEFAULT_DRIVE.jaw_speed(TABLE_I)

def paper_equivalent_motor(motor: MotorParams = TABLE_I) -> MotorParams:
    """The motor whose exact eq. (1) is the paper's eq. (4): Kb' = Kb/Km (so Km·Kb' = Kb)."""
    return dataclasses.replace(motor, back_emf_constant=motor.back_emf_constant
                               / motor.torque_constant)


def denominator(*, motor: MotorParams = TABLE_I, paper_denominator: bool = True
                ) -> np.ndarray:
    """Coefficients (s³, s², s, 1) of θ/V's denominator: J L, J R + B L, "B R + Kb", 0.

    ``paper_denominator=True`` gives the paper's B R + Kb (0.5 with Table I);
    False the dimensionally right B R + Km Kb (0.41), as on the MuJoCo plant.
    """
    if paper_denominator:
        speed_term = motor.viscous_friction * motor.resistance + motor.back_emf_constant
    else:
        speed_term = motor.speed_damping
    return np.array([
        motor.rotor_inertia * motor.inductance,
        motor.rotor_inertia * motor.resistance + motor.viscous_friction * motor.inductance,
        speed_term,
        0.0,
    ])


#: Rotor angle (rad) from the open position to the contact point: crossed at full voltage
#: (free speed Km·V/(B R + Kb), 0.6 rad/s) in the MuJoCo plant's gap time, 107 ms.
OPEN_GAP = (TABLE_I.torque_constant * PAPER_SUPPLY_VOLTAGE / denominator()[2]) * _GAP_TIME


def position_transfer_function(*, motor: MotorParams = TABLE_I, paper_denominator: bool = True
                               ) -> signal.TransferFunction:
    """Eq. (4): θ(s)/V(s) in rad/V."""
    den = denominator(motor=motor, paper_denominator=paper_denominator)
    return signal.TransferFunction([motor.torque_constant], den)


def force_transfer_function(*, stiffness: float = K1_NOMINAL, motor: MotorParams = TABLE_I,
                            paper_denominator: bool = True) -> signal.TransferFunction:
    """Eq. (5) (eq. 6 at K1 = 1000): F(s)/V(s) in N/V, in contact (θ ≥ 0)."""
    _require_positive("stiffness", stiffness, "N/rad")
    den = denominator(motor=motor, paper_denominator=paper_denominator)
    return signal.TransferFunction([motor.torque_constant * stiffness], den)


@dataclass(frozen=True)
class PaperPlantConfig:
    """The paper's plant: Table I, the spring K1, the exact step and the gap."""

    motor: MotorParams = TABLE_I
    stiffness: float = K1_NOMINAL  # K1, N/rad (the paper's "N/m")
    paper_denominator: bool = True  # "B R + Kb" = 0.5 (paper); False: B R + Km Kb = 0.41
    timestep: float = DEFAULT_SIM.timestep  # s, ZOH step (the MuJoCo plant's physics step)
    contact_angle: float = OPEN_GAP  # rad, encoder angle of the contact point (0: open)

    def __post_init__(self) -> None:
        if not isinstance(self.motor, MotorParams):
            raise TypeError(f"PaperPlantConfig.motor must be a MotorParams, got {self.motor!r}")
        _require_positive("PaperPlantConfig.stiffness", self.stiffness, "N/rad")
        _require_positive("PaperPlantConfig.timestep", self.timestep, "s")
        if not isinstance(self.paper_denominator, bool):
            raise ValueError("PaperPlantConfig.paper_denominator must be a bool, got "
                             f"{self.paper_denominator!r}")
        if not (math.isfinite(self.contact_angle) and self.contact_angle >= 0):
            raise ValueError("PaperPlantConfig.contact_angle must be finite and >= 0 (rad), got "
                             f"{self.contact_angle!r}")


class PaperPlant:
    """Eq. (4)–(6) simulated exactly: ZOH state space, K1 settable mid-run.

    State x = (θ, θ̇, θ̈): rotor angle from the contact point (rad) and its
    derivatives. Readers named as on :class:`~pso_mujoco.model.plant.Plant`:
    ``time``, ``voltage`` (settable), ``rotor_angle`` (encoder), ``rotor_speed``,
    ``contact_force``, ``stiffness``; ``set_stiffness(k)``, ``step(n)``, ``reset()``.
    Starts at rest at the open position (θ = −contact_angle, encoder 0).
    """

    def __init__(self, config: PaperPlantConfig = PaperPlantConfig()) -> None:
        self.config = config
        self._stiffness = float(config.stiffness)
        a, b, c, d = self.continuous_matrices()
        ad, bd, *_ = signal.cont2discrete((a, b, c, d), config.timestep, method="zoh")
        self._ad, self._bd = np.array(ad), np.array(bd).ravel()
        # The hot path steps on floats: a 3×3 numpy product costs more than the arithmetic.
        self._a = tuple(float(v) for v in self._ad.ravel())
        self._b = tuple(float(v) for v in self._bd)
        self.voltage = 0.0  # V, held over each step
        self.reset()

    @classmethod
    def make(cls, **config) -> PaperPlant:
        """A plant from keyword options of :class:`PaperPlantConfig`."""
        return cls(PaperPlantConfig(**config))

    # --- the linear model ----------------------------------------------------------------
    def continuous_matrices(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(A, B, C, D) of eq. (4) in x = (θ, θ̇, θ̈); output θ (rad)."""
        a3, a2, a1, _ = denominator(motor=self.config.motor,
                                    paper_denominator=self.config.paper_denominator)
        a = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [0.0, -a1 / a3, -a2 / a3]])
        b = np.array([[0.0], [0.0], [self.config.motor.torque_constant / a3]])
        return a, b, np.array([[1.0, 0.0, 0.0]]), np.zeros((1, 1))

    def force_state_space(self, *, discrete: bool = False) -> signal.StateSpace:
        """F/V in contact at the present K1 (N/V): continuous, or the exact ZOH at ``timestep``."""
        a, b, c, d = self.continuous_matrices()
        c = c * self._stiffness
        if discrete:
            return signal.StateSpace(self._ad.copy(), self._bd[:, None].copy(), c, d,
                                     dt=self.config.timestep)
        return signal.StateSpace(a, b, c, d)

    # --- lifetime and stepping -----------------------------------------------------------
    def reset(self, *, theta: float | None = None) -> None:
        """Rest at ``theta`` rad from the contact point (default: the open position), t = 0."""
        start = -self.config.contact_angle if theta is None else float(theta)
        if not math.isfinite(start):
            raise ValueError(f"theta must be finite (rad), got {theta!r}")
        self._x = [start, 0.0, 0.0]
        self._time = 0.0
        self._steps = 0

    def step(self, n: int = 1) -> None:
        """Advance ``n`` exact steps with the voltage held."""
        a00, a01, a02, a10, a11, a12, a20, a21, a22 = self._a
        b0, b1, b2 = self._b
        x0, x1, x2 = self._x
        u = float(self.voltage)
        for _ in range(n):
            x0, x1, x2 = (a00 * x0 + a01 * x1 + a02 * x2 + b0 * u,
                          a10 * x0 + a11 * x1 + a12 * x2 + b1 * u,
                          a20 * x0 + a21 * x1 + a22 * x2 + b2 * u)
        self._x = [x0, x1, x2]
        self._steps += n
        # Time from the step count: no drift from summing 0.5 ms a million times.
        self._time = self._steps * self.config.timestep

    @property
    def timestep(self) -> float:
        return self.config.timestep

    @property
    def time(self) -> float:
        return self._time

    # --- named state ---------------------------------------------------------------------
    @property
    def state(self) -> np.ndarray:
        """(θ rad, θ̇ rad/s, θ̈ rad/s²), a copy."""
        return np.array(self._x)

    @property
    def theta(self) -> float:
        """The paper's θ: rotor angle from the contact point (rad); < 0 is a gap."""
        return self._x[0]

    @property
    def rotor_angle(self) -> float:
        """Encoder reading (rad): θ + contact_angle, zero at the open position."""
        return self._x[0] + self.config.contact_angle

    @property
    def rotor_speed(self) -> float:
        """θ̇ (rad/s)."""
        return self._x[1]

    @property
    def contact_force(self) -> float:
        """Load cell (N): K1·θ in contact, 0 in the gap (the object only pushes)."""
        theta = self._x[0]
        return self._stiffness * theta if theta > 0.0 else 0.0

    @property
    def stiffness(self) -> float:
        """K1 (N/rad)."""
        return self._stiffness

    def set_stiffness(self, stiffness: float) -> None:
        """Change K1 (N/rad) now, mid-run: F rescales at once, the rotor's state carries on."""
        _require_positive("stiffness", stiffness, "N/rad")
        self._stiffness = float(stiffness)
