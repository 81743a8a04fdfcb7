"""The inner position servo's design on the full-order sampled model (issue 21).

The indirect impedance law's inner loop is a PD servo on the encoder (module
:mod:`pso_mujoco.control.impedance`; :func:`servo_voltage` here)::

    u_k = Kp (N p_ref − θ_k) + Kd (N ṗ_ref − ω̂_k),   ω̂_k = ω̂_{k−1} + a ((θ_k − θ_{k−1})/T − ω̂_{k−1})

run every control period T with the voltage held in between. The design model is the
plant as the servo sees it in free motion, in jaw travel q (m), current i (A)::

    L di/dt = V − R i − Kb N v,     M dv/dt = N Km i − (B N² + b_s) v,     dq/dt = v

with M = J N² + m_c: the rotor's inertia and the moving mass reflected to the jaw (so the
electrical pole, the mechanical pole and the reflected load are all in it, real, close or
complex). It is discretised exactly under the sample-and-hold (zero-order hold over T),
and closed with the controller's own difference and low-pass (two more states): the
closed loop is a linear map x_{k+1} = A_cl x_k whose eigenvalues z are the servo's poles
(s = ln z / T, their continuous equivalents). The angle is sampled at the tick without
delay (MuJoCo fills ``actuatorpos`` in the position stage, before ``mjcb_control``).

**Placement.** u_k = Kᵀx_k is linear in (Kp, Kd), so det(zI − A_cl) = 0 at the wanted
z* = exp(s* T), s* = ωn (−ζ ± j√(1 − ζ²)), is 1 = Kᵀ(z* I − A_0)⁻¹ B: one complex linear
equation in the two real gains, solved exactly. The other poles fall where the plant puts
them; the design is accepted where

* the rate supports it: ωn at most (2π/T)/:data:`RATE_MARGIN` (a decade below the control
  rate; 628 rad/s at 1 kHz);
* the placed pair dominates: every other pole decays at least :data:`DOMINANCE` times
  faster than ζωn;
* it keeps a delay margin: still stable with :data:`DELAY_MARGIN_TICKS` extra control
  period of delay (a sensor that lags one sample more than the model says).

Kd may come out negative: a motor whose back-EMF damps more than ζ asks (the small, fast
motors of issue 21) gets some of that damping taken back.

**Automatic bandwidth.** ωn is the motor's own speed, the modulus of the slower pole of
(L s + R)(M s + B N²) + Km Kb N² (the free motor: a real pole, or a complex pair's
modulus), capped at the rate's limit, and lowered in 5 % steps until the pair dominates
and the delay margin holds. Slower would waste the drive; faster asks more voltage per
millimetre of set-point error than the motor's own response gives (the saturation margin:
:attr:`ServoDesign.linear_range`, the set-point error that saturates the drive, is
reported). ζ is 0.8.

**The paper's plant** (Table I on the 50 mm lead at 24 V, the 0.1 kg moving mass, 1 kHz,
the 100 Hz speed filter, no ``[servo]``) keeps the servo it has always had:
:func:`inner_loop_gains`, 60 rad/s and ζ 0.8 on the reduced
model (Kp 217 V/rad, Kd 1.70 V·s/rad), bit for bit; its poles on the full model are
computed here like any other (``method="paper"``).

Pure numpy/scipy: no mujoco.
"""

from __future__ import annotations

import cmath
import functools
import math
from dataclasses import dataclass

import numpy as np
from scipy import linalg

from pso_mujoco.model.params import (
    DEFAULT_DRIVE,
    MOVING_MASS,
    TABLE_I,
    DriveParams,
    MotorParams,
    ServoParams,
    _require_positive,
)

__all__ = [
    "DELAY_MARGIN_TICKS",
    "DOMINANCE",
    "RATE_MARGIN",
    "SERVO_BANDWIDTH",
    "SERVO_DAMPING_RATIO",
    "ServoDesign",
    "closed_loop",
    "fit_dominant",
    "predicted_step",
    "design_servo",
    "motor_speed",
    "plant_matrices",
    "inner_loop_gains",
    "servo_gains",
    "servo_model",
    "servo_voltage",
]

#: ωn at most the control rate 2π/T over this (a decade).
RATE_MARGIN = 10.0
#: Every pole but the placed pair decays at least this many times faster than ζωn.
DOMINANCE = 3.0
#: The loop must stay stable with this many extra control periods of delay.
DELAY_MARGIN_TICKS = 1
#: ζ of the automatic design (the paper's servo's).
SERVO_DAMPING_RATIO = 0.8
#: Factor by which the automatic design lowers ωn until it is accepted.
_STEP_DOWN = 0.95


def plant_matrices(motor: MotorParams, drive: DriveParams, *, moving_mass: float = MOVING_MASS,
                   screw_damping: float = 0.0, stiffness: float = 0.0,
                   object_damping: float = 0.0, pad_mass: float = 0.0
                   ) -> tuple[np.ndarray, np.ndarray]:
    """Continuous (A, B) of the plant at the jaw, states (i A, q m, v m/s), input V (volts).

    In contact (``stiffness`` > 0) the object's pad moves with the jaw: its mass adds to M,
    its spring and damper act on q (q measured from first contact).
    """
    m, n = motor, drive.gear
    mass = m.rotor_inertia * n**2 + moving_mass + pad_mass
    damping = m.viscous_friction * n**2 + screw_damping + object_damping
    a = np.array([
        [-m.resistance / m.inductance, 0.0, -m.back_emf_constant * n / m.inductance],
        [0.0, 0.0, 1.0],
        [n * m.torque_constant / mass, -stiffness / mass, -damping / mass],
    ])
    b = np.array([[1.0 / m.inductance], [0.0], [0.0]])
    return a, b


def _zoh(a: np.ndarray, b: np.ndarray, period: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact discretisation under a zero-order hold over ``period``."""
    n, k = a.shape[0], b.shape[1]
    block = np.zeros((n + k, n + k))
    block[:n, :n], block[:n, n:] = a, b
    phi = linalg.expm(block * period)
    return phi[:n, :n], phi[:n, n:]


def _open_parts(motor, drive, *, control_period, velocity_cutoff, delay_ticks, **plant):
    """(A_0, B, Kp-row, Kd-row, reference column) of the sampled loop before closing.

    States: (i, q, v, θ_{k−1}, ω̂_{k−1}, then ``delay_ticks`` held voltages). The tick's
    voltage is u_k = Kp·(N r − N q) − Kd·ω̂_k with ω̂_k = (1 − a) ω̂_{k−1} + a (N q − θ_{k−1})/T;
    with a delay it is applied ``delay_ticks`` periods later.
    """
    a_c, b_c = plant_matrices(motor, drive, **plant)
    ad, bd = _zoh(a_c, b_c, control_period)
    n = drive.gear
    alpha = 1.0 - math.exp(-2.0 * math.pi * velocity_cutoff * control_period)
    size = 5 + delay_ticks
    a0 = np.zeros((size, size))
    a0[:3, :3] = ad
    a0[3, 1] = n  # θ_{k} becomes the next tick's θ_{k−1}
    # ω̂_k, the next tick's ω̂_{k−1}
    speed = np.zeros(size)
    speed[1], speed[3], speed[4] = alpha * n / control_period, -alpha / control_period, 1 - alpha
    a0[4] = speed
    kp_row = np.zeros(size)
    kp_row[1] = -n
    kd_row = -speed
    b = np.zeros(size)
    if delay_ticks:
        # the applied voltage is the oldest held one; the newest is u_k
        a0[:3, :3] = ad
        a0[:3, size - 1:size] += bd
        for j in range(5 + 1, size):
            a0[j, j - 1] = 1.0
        b[5] = 1.0
    else:
        b[:3] = bd[:, 0]
    reference = np.zeros(size)
    reference_gain = n  # u gains Kp·N·r
    return a0, b, kp_row, kd_row, reference, reference_gain


@dataclass(frozen=True)
class SampledLoop:
    """The closed servo loop as a discrete linear system x' = A x + B r, θ = C x."""

    a: np.ndarray
    b: np.ndarray  # per m of set-point r
    c: np.ndarray  # θ (rad) from the state
    period: float  # s

    @property
    def poles(self) -> np.ndarray:
        """The continuous equivalents ln(z)/T of the eigenvalues, fastest last."""
        z = np.linalg.eigvals(self.a)
        s = np.array([cmath.log(complex(v)) / self.period if v != 0 else complex(-np.inf)
                      for v in z])
        return s[np.argsort(-s.real)]

    @property
    def stable(self) -> bool:
        return bool(np.max(np.abs(np.linalg.eigvals(self.a))) < 1.0)


def closed_loop(motor: MotorParams, drive: DriveParams, kp: float, kd: float, *,
                control_period: float = 1e-3, velocity_cutoff: float = 100.0,
                delay_ticks: int = 0, **plant) -> SampledLoop:
    """The servo loop closed with (Kp, Kd) on the sampled full-order model; ``plant``:
    :func:`plant_matrices`' keywords."""
    a0, b, kp_row, kd_row, _, gain = _open_parts(
        motor, drive, control_period=control_period, velocity_cutoff=velocity_cutoff,
        delay_ticks=delay_ticks, **plant)
    gains = kp * kp_row + kd * kd_row
    a = a0 + np.outer(b, gains)
    c = np.zeros(a.shape[0])
    c[1] = drive.gear
    return SampledLoop(a=a, b=b * kp * gain, c=c, period=control_period)


def motor_speed(motor: MotorParams, drive: DriveParams, *, moving_mass: float = MOVING_MASS,
                screw_damping: float = 0.0) -> float:
    """1/s, the motor's own speed: the slower root of (L s + R)(M s + B N²) + Km Kb N²'s
    modulus (a complex pair's natural frequency)."""
    m, n = motor, drive.gear
    mass = m.rotor_inertia * n**2 + moving_mass
    damping = m.viscous_friction * n**2 + screw_damping
    roots = np.roots([m.inductance * mass, m.inductance * damping + m.resistance * mass,
                      m.resistance * damping + m.torque_constant * m.back_emf_constant * n**2])
    return float(np.min(np.abs(roots)))


@dataclass(frozen=True)
class ServoDesign:
    """A servo for a plant: its gains, how they were chosen, and its poles and margins."""

    kp: float  # V/rad
    kd: float  # V·s/rad
    method: str  # "placed" (a target on the full model), "given" (gains), "paper" (Table I's)
    bandwidth: float  # rad/s, |s| of the dominant pole
    damping_ratio: float  # ζ of the dominant pole (1 for a real one)
    poles: tuple[complex, ...]  # 1/s, every closed-loop pole's ln(z)/T, slowest first
    control_period: float  # s
    linear_range: float  # m of set-point error at which the servo asks the full supply
    delay_margin_ticks: int  # extra control periods of delay the loop stays stable with (<=5)
    motor_speed: float  # 1/s, the free motor's own speed (motor_speed)

    @property
    def dominant(self) -> complex:
        """The dominant pole (upper half plane of a pair): the placed one, else the slowest."""
        pole = self.poles[self._dominant_index()]
        return complex(pole.real, abs(pole.imag))

    def _dominant_index(self) -> int:
        """Index in ``poles`` of the dominant pole: the one at |s| = bandwidth and
        ζ = damping_ratio (the placed pole), else the slowest."""
        target = self.bandwidth * complex(-self.damping_ratio,
                                          math.sqrt(max(0.0, 1 - self.damping_ratio**2)))
        distance = [abs(complex(p.real, abs(p.imag)) - target) for p in self.poles]
        return int(np.argmin(distance))

    @property
    def rate_margin(self) -> float:
        """(2π/T)/ωn: how far below the control rate the servo sits."""
        return 2.0 * math.pi / self.control_period / self.bandwidth

    @property
    def dominance(self) -> float:
        """How many times faster than the dominant pair the next pole decays."""
        index = self._dominant_index()
        pole = self.poles[index]
        slow = -pole.real
        others = [p for i, p in enumerate(self.poles)
                  if i != index and not _conjugates(p, pole)]
        return min(-p.real for p in others) / slow if others else math.inf


def _conjugates(p: complex, q: complex) -> bool:
    return abs(p - q.conjugate()) <= 1e-9 * max(1.0, abs(q)) and abs(q.imag) > 0


def _place(motor, drive, bandwidth, damping_ratio, *, control_period, velocity_cutoff,
           **plant) -> tuple[float, float]:
    """(Kp, Kd) putting a closed-loop pole at ωn(−ζ + j√(1 − ζ²)) (ζ < 1) exactly."""
    a0, b, kp_row, kd_row, _, _ = _open_parts(
        motor, drive, control_period=control_period, velocity_cutoff=velocity_cutoff,
        delay_ticks=0, **plant)
    zeta = min(damping_ratio, 1.0 - 1e-9)
    s = bandwidth * complex(-zeta, math.sqrt(1.0 - zeta * zeta))
    z = cmath.exp(s * control_period)
    g = np.linalg.solve(z * np.eye(a0.shape[0]) - a0, b.astype(complex))
    row = np.array([kp_row @ g, kd_row @ g])  # Kp·row[0] + Kd·row[1] = 1
    matrix = np.array([[row[0].real, row[1].real], [row[0].imag, row[1].imag]])
    kp, kd = np.linalg.solve(matrix, np.array([1.0, 0.0]))
    return float(kp), float(kd)


def _describe(motor, drive, kp, kd, method, *, control_period, velocity_cutoff,
              supply_voltage, placed: complex | None = None, margins: bool = True,
              **plant) -> ServoDesign:
    """The design's poles and margins (``margins=False``: the delay margin left at 5, for
    a quick first check of the rate and dominance)."""
    loop = closed_loop(motor, drive, kp, kd, control_period=control_period,
                       velocity_cutoff=velocity_cutoff, **plant)
    poles = tuple(complex(p) for p in loop.poles)
    slow = poles[0] if placed is None else placed
    margin = 0
    if loop.stable and not margins:
        margin = 5
    elif loop.stable:
        for ticks in range(1, 6):
            if not closed_loop(motor, drive, kp, kd, control_period=control_period,
                               velocity_cutoff=velocity_cutoff, delay_ticks=ticks,
                               **plant).stable:
                break
            margin = ticks
    else:
        margin = -1
    return ServoDesign(
        kp=kp, kd=kd, method=method, bandwidth=abs(slow),
        damping_ratio=-slow.real / abs(slow) if abs(slow) > 0 else 1.0, poles=poles,
        control_period=control_period,
        linear_range=supply_voltage / (kp * drive.gear) if kp > 0 else math.inf,
        delay_margin_ticks=margin,
        motor_speed=motor_speed(motor, drive, **{k: v for k, v in plant.items()
                                                if k in ("moving_mass", "screw_damping")}))


def _problem(design: ServoDesign, rate_limit: float) -> str | None:
    """Why a placed design is refused (None: accepted)."""
    if design.delay_margin_ticks < 0:
        return "the loop is unstable on the sampled full-order model"
    if design.bandwidth > rate_limit * (1 + 1e-9):
        return (f"ωn {design.bandwidth:.4g} rad/s is above the rate's limit, (2π/T)/"
                f"{RATE_MARGIN:g} = {rate_limit:.4g} rad/s")
    if design.dominance < DOMINANCE:
        return (f"the next pole decays only {design.dominance:.3g} times faster than the "
                f"placed pair (at least {DOMINANCE:g})")
    if design.delay_margin_ticks < DELAY_MARGIN_TICKS:
        return (f"it goes unstable with {DELAY_MARGIN_TICKS} extra control period of delay "
                f"({design.control_period * 1e3:g} ms)")
    return None


def design_servo(motor: MotorParams = TABLE_I, drive: DriveParams = DEFAULT_DRIVE, *,
                 request: ServoParams | None = None, control_period: float = 1e-3,
                 velocity_cutoff: float = 100.0, moving_mass: float = MOVING_MASS,
                 screw_damping: float = 0.0, supply_voltage: float | None = None
                 ) -> ServoDesign:
    """The servo for a plant (module docstring): ``request`` None is automatic (the paper's
    gains on the paper's plant), else a plant file's ``[servo]``. A ValueError of one line,
    with the numbers, where the request (or the motor) cannot be served. Memoised: every
    argument is a frozen value, and a job asks for one plant's servo several times."""
    return _design_servo(motor, drive, request, control_period, velocity_cutoff,
                         moving_mass, screw_damping, supply_voltage)


@functools.lru_cache(maxsize=128)
def _design_servo(motor, drive, request, control_period, velocity_cutoff, moving_mass,
                  screw_damping, supply_voltage) -> ServoDesign:

    volts = drive.supply_voltage if supply_voltage is None else supply_voltage
    plant = dict(moving_mass=moving_mass, screw_damping=screw_damping)
    common = dict(control_period=control_period, velocity_cutoff=velocity_cutoff,
                  supply_voltage=volts, **plant)
    rate_limit = 2.0 * math.pi / control_period / RATE_MARGIN
    if request is not None and request.gains_given:
        design = _describe(motor, drive, request.kp, request.kd, "given", **common)
        if design.delay_margin_ticks < 0:
            raise ValueError(
                f"servo: the given gains Kp {request.kp:.4g} V/rad, Kd {request.kd:.4g} V·s/rad "
                f"make the loop unstable (slowest pole {_pole_text(design.poles[0])}); "
                "leave [servo] out for the automatic design")
        return design
    if request is None and (motor, drive, moving_mass, control_period, velocity_cutoff) == (
            TABLE_I, DEFAULT_DRIVE, MOVING_MASS, 1e-3, 100.0):
        kp, kd = inner_loop_gains()
        return _describe(motor, drive, kp, kd, "paper", **common)
    zeta = SERVO_DAMPING_RATIO if request is None or request.damping_ratio is None \
        else request.damping_ratio
    if not zeta < 1.0:
        raise ValueError(f"servo: damping_ratio must be below 1 (a complex pair is placed), "
                         f"got {zeta:g}")
    given = None if request is None else request.bandwidth
    if given is not None:
        if given > rate_limit * (1 + 1e-9):
            raise ValueError(
                f"servo: a bandwidth of {given:.4g} rad/s is more than the "
                f"{1.0 / control_period:g} Hz control rate supports (sample-and-hold, a "
                f"delay margin of one period): at most (2π/T)/{RATE_MARGIN:g} = "
                f"{rate_limit:.4g} rad/s; the automatic design gives "
                f"{_automatic(motor, drive, zeta, rate_limit, common)[0]}")
        design = _placed(motor, drive, given, zeta, common)
        problem = _problem(design, rate_limit)
        if problem:
            best, _ = _automatic(motor, drive, zeta, rate_limit, common)
            raise ValueError(f"servo: ωn {given:.4g} rad/s at ζ {zeta:g} cannot be placed on "
                             f"this plant: {problem}; the automatic design gives {best}")
        return design
    text, design = _automatic(motor, drive, zeta, rate_limit, common)
    if design is None:
        raise ValueError(f"servo: no bandwidth can be placed on this plant at ζ {zeta:g}: "
                         f"{text}")
    return design


def _placed(motor, drive, bandwidth, zeta, common, margins: bool = True) -> ServoDesign:
    kp, kd = _place(motor, drive, bandwidth, zeta, **{k: v for k, v in common.items()
                                                       if k != "supply_voltage"})
    pole = bandwidth * complex(-zeta, math.sqrt(1.0 - zeta * zeta))
    return _describe(motor, drive, kp, kd, "placed", placed=pole, margins=margins, **common)


def _automatic(motor, drive, zeta, rate_limit, common) -> tuple[str, ServoDesign | None]:
    """(a description, the design) of the automatic bandwidth at ζ ``zeta``."""
    speed = motor_speed(motor, drive, moving_mass=common["moving_mass"],
                        screw_damping=common["screw_damping"])
    bandwidth = min(speed, rate_limit)
    last = None
    while bandwidth > 1e-3 * min(speed, rate_limit):
        design = _placed(motor, drive, bandwidth, zeta, common, margins=False)
        last = _problem(design, rate_limit)
        if last is None:  # rate and dominance hold: now the delay margin
            design = _placed(motor, drive, bandwidth, zeta, common)
            last = _problem(design, rate_limit)
        if last is None:
            return (f"ωn {design.bandwidth:.4g} rad/s (Kp {design.kp:.4g} V/rad, "
                    f"Kd {design.kd:.4g} V·s/rad)"), design
        bandwidth *= _STEP_DOWN
    return (f"from the motor's own speed {speed:.4g} 1/s down to a thousandth of it, "
            f"every placement fails ({last})"), None


def _pole_text(pole: complex) -> str:
    if abs(pole.imag) < 1e-9 * max(1.0, abs(pole)):
        return f"{pole.real:.4g} 1/s"
    return f"{pole.real:.4g} ± {abs(pole.imag):.4g}j 1/s"


def predicted_step(design: ServoDesign, motor: MotorParams, drive: DriveParams, *,
                   step: float, ticks: int, velocity_cutoff: float = 100.0,
                   moving_mass: float = MOVING_MASS, screw_damping: float = 0.0
                   ) -> np.ndarray:
    """rad, θ_k − θ_0 at the ticks k = 0..ticks−1 of the designed loop for a set-point step
    of ``step`` m from rest (the model the design placed; compare MuJoCo's)."""
    loop = closed_loop(motor, drive, design.kp, design.kd,
                       control_period=design.control_period, velocity_cutoff=velocity_cutoff,
                       moving_mass=moving_mass, screw_damping=screw_damping)
    x = np.zeros(loop.a.shape[0])
    out = np.empty(ticks)
    for k in range(ticks):
        out[k] = loop.c @ x
        x = loop.a @ x + loop.b * step
    return out


def fit_dominant(times: np.ndarray, response: np.ndarray, design: ServoDesign, *,
                 skip: int = 3) -> complex:
    """1/s, the dominant pole measured from a step ``response`` sampled at ``times`` (s, from
    the step): θ(t) = θ∞ + Σ c_i e^{p_i t}, the pair (σ ± jω) free, the other poles fixed at
    the design's (their amplitudes free), fitted by variable projection; the first
    ``skip`` samples (the fast modes' start) are left out. The pair's initial guess is
    the designed one."""
    from scipy import optimize

    t = np.asarray(times, dtype=float)[skip:]
    y = np.asarray(response, dtype=float)[skip:]
    scale = max(np.max(np.abs(y)), 1e-300)
    y = y / scale
    placed = design.dominant
    others = []
    index = design._dominant_index()
    for i, p in enumerate(design.poles):
        if i == index or _conjugates(p, design.poles[index]) or p.imag < 0:
            continue
        if -p.real * design.control_period < 3.0:  # modes that last beyond a few samples
            others.append(p)

    def basis(sigma: float, omega: float) -> np.ndarray:
        columns = [np.ones_like(t)]
        for p in [complex(sigma, omega), *others]:
            decay = np.exp(p.real * t)
            columns.append(decay * np.cos(p.imag * t))
            if abs(p.imag) > 0:
                columns.append(decay * np.sin(p.imag * t))
        return np.column_stack(columns)

    def residual(params: np.ndarray) -> np.ndarray:
        matrix = basis(params[0] * abs(placed), params[1] * abs(placed))
        coef, *_ = np.linalg.lstsq(matrix, y, rcond=None)
        return matrix @ coef - y

    start = np.array([placed.real, max(placed.imag, 1e-3 * abs(placed))]) / abs(placed)
    fit = optimize.least_squares(residual, start, xtol=1e-14, ftol=1e-14, gtol=1e-14)
    return complex(fit.x[0], abs(fit.x[1])) * abs(placed)


# --- the paper's servo (reduced model), the gains a controller gets, and the PD law ----
#: The paper's servo's poles on the reduced model (README, "Inner-loop gains"): ωn rad/s, ζ.
#: Other plants get pso_mujoco.control.servo's design on the full-order model.
SERVO_BANDWIDTH = 60.0  # (its ζ: SERVO_DAMPING_RATIO above, one constant for both designs)


def servo_model(motor: MotorParams) -> tuple[float, float]:
    """(K0 rad/(V·s), τ s) of the reduced servo model θ/V = K0 / (s (τ s + 1)).

    The armature circuit and the rotor, (L s + R)(J s + B) + Km Kb, with the L·J term
    dropped: K0 = Km/(B R + Km Kb), τ = (J R + B L)/(B R + Km Kb).
    """
    k0 = motor.torque_constant / motor.speed_damping
    tau = (motor.rotor_inertia * motor.resistance + motor.viscous_friction * motor.inductance) / (
        motor.speed_damping
    )
    return k0, tau


def inner_loop_gains(
    *, motor: MotorParams = TABLE_I, bandwidth: float = SERVO_BANDWIDTH,
    damping_ratio: float = SERVO_DAMPING_RATIO
) -> tuple[float, float]:
    """PD gains (Kp V/rad, Kd V·s/rad) placing the free-motion servo's poles.

    With the 0.1 ms mechanical pole neglected, θ/V = K0 / (s (τ s + 1)) where
    K0 = Km/(B R + Km Kb) (rad/s per V) and τ = J R + B L over B R + Km Kb, the
    slow electrical pole. PD control gives τ s² + (1 + K0 Kd) s + K0 Kp, so
    ωn² = K0 Kp / τ and 2 ζ ωn = (1 + K0 Kd) / τ.

    The motor damps the servo by 1/τ on its own: a placement with 2 ζ ωn τ < 1 needs
    Kd < 0 and is a ValueError that names the least bandwidth that can be placed,
    1/(2 ζ τ). The paper's plant's servo; every other plant's is placed on the full-order
    sampled model (:func:`servo_gains`, :mod:`pso_mujoco.control.servo`).
    """
    _require_positive("bandwidth", bandwidth, "rad/s")
    _require_positive("damping_ratio", damping_ratio)
    k0, tau = servo_model(motor)
    kp = tau * bandwidth**2 / k0
    excess = 2.0 * damping_ratio * bandwidth * tau - 1.0
    if excess < 0.0:
        if excess < -1e-12:  # not rounding at the least bandwidth: a Kd < 0 placement
            raise ValueError(
                f"inner_loop_gains: ζ {damping_ratio:g} at ωn {bandwidth:.4g} rad/s needs "
                f"Kd < 0 on this motor: its own pole 1/τ = {1.0 / tau:.4g} 1/s already damps "
                f"more than 2ζωn = {2.0 * damping_ratio * bandwidth:.4g} 1/s; the least "
                f"bandwidth placeable at ζ {damping_ratio:g} is 1/(2ζτ) = "
                f"{1.0 / (2.0 * damping_ratio * tau):.4g} rad/s (Kd = 0)")
        excess = 0.0
    kd = excess / k0
    return kp, kd


def servo_gains(motor: MotorParams, drive: DriveParams = DEFAULT_DRIVE, *,
                control_period: float = 1e-3, servo: ServoParams | None = None,
                moving_mass: float = MOVING_MASS, velocity_cutoff: float = 100.0
                ) -> tuple[float, float]:
    """(Kp, Kd) of the servo for a plant: the one derivation every evaluator uses,
    :func:`pso_mujoco.control.servo.design_servo` (placed on the full-order sampled model;
    the paper's plant keeps :func:`inner_loop_gains`' 60 rad/s, ζ 0.8: Kp 217 V/rad, Kd 1.70
    V·s/rad, as ``ControllerConfig()``). ``servo``: a plant file's [servo]."""
    design = design_servo(motor, drive, request=servo, control_period=control_period,
                          moving_mass=moving_mass, velocity_cutoff=velocity_cutoff)
    return design.kp, design.kd





def servo_voltage(kp, kd, gear, position, rate, angle, speed):
    """Inner PD loop on the encoder: Kp (N p − θ) + Kd (N ṗ − ω̂), in V."""
    return kp * (gear * position - angle) + kd * (gear * rate - speed)


def _smoothing(cutoff_hz: float, period: float) -> float:
    """Coefficient a of y += a (x − y): the exact discrete first-order low-pass."""
    return 1.0 - math.exp(-2.0 * math.pi * cutoff_hz * period)
