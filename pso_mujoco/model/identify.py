"""Identification from a log: the motor, and the object the jaw squeezes, as a plant file.

**The log** (CSV, one header row, one row per sample at a uniform period), :data:`LOG_COLUMNS`:

=============  ====  =======================================================================
column         unit  meaning and sign
=============  ====  =======================================================================
``time_s``     s     sample time, strictly increasing, uniform period
``voltage_V``  V     motor terminal voltage, held from this sample to the next; > 0 closes
``current_A``  A     armature current; > 0 drives the jaw closed
``angle_rad``  rad   rotor angle as the screw sees it (after a gearhead); > 0 closing, 0 at
                     the travel's zero (fully open), so angle / N is the closing travel
``force_N``    N     load cell; > 0 squeezing the object, about 0 without contact
=============  ====  =======================================================================

**The model** is the testbed's (docs/physics.md, "Physics"), at the rotor, N = 2π/lead::

    L di/dt = V − R i − Kb ω
    Jt dω/dt = Km i − B ω − F/N,        Jt = J + (m_c + m_p·[contact]) / N²
    F = K x + c ẋ + m_p ẍ,  x = θ/N − q_c  while x > 0 (contact), else F = 0

The rig's known parts are given, not fitted (:class:`Rig`): the lead, the moving mass m_c
(carriage, nut and jaw) and the object's pad mass m_p. Fitted: R, L, Km, Kb, B, J and, when
the load cell sees contact, K, c and the contact travel q_c (with the angle's offset at the
first sample, a nuisance parameter). The hardware realism of the plant file (the screw's
Coulomb friction, efficiency and backlash, a driver's current limit, motor heating;
``scripts/record.py`` records a plant with them on) is not in this linear model: B is the
rotor's and the screw's viscous friction together, and a log from such a plant is fitted
as if screw and drive were ideal: the estimates are then the best plant of this model, not
the true parameters (the realism's own numbers come from the datasheet, not the fit).

**The fit.** An equation-error regression on the integrated equations (linear in the
parameters, no derivative of a noisy signal but the speed's) gives the first guess; then
:func:`scipy.optimize.least_squares` minimises the output error: the log's voltage drives
the model (exactly discretised, zero-order hold on the sample period; the contact switches
at samples), and the simulated current, angle and force are compared with the log's, each
channel weighted by its residual's spread (refitted once). 95 % confidence intervals come
from the Jacobian at the optimum (white residuals assumed: read them as a lower bound).

**Identifiability.** A parameter the log cannot determine gets no value: the Jacobian's
near-null directions (singular values below :data:`NULL_RATIO` of the largest) name the
parameters that move along them. Without contact the load cell gives no torque scale: Km, B
and J scale as one (only J/Km and B/Km are determined), and K, c are not seen at all;
``tie_km_to_kb=True`` (Km = Kb, exact in SI units for an ideal PMDC motor) then fixes them.
A parameter whose interval is wider than :data:`POOR_WIDTH` of its value is reported as
poorly identified (its value kept, marked).

Pure numerics (numpy, scipy): no mujoco. The testbed records such a log with
:func:`pso_mujoco.evaluate.recording.record_log` (``scripts/record.py``).
"""

from __future__ import annotations

import csv
import math
import os
from dataclasses import dataclass, field

import numpy as np
from scipy.integrate import cumulative_trapezoid
from scipy.optimize import least_squares
from scipy.signal import lfilter, savgol_filter

from pso_mujoco.atomic import atomic_output
from pso_mujoco.model.params import (
    DEFAULT_DRIVE,
    MOVING_MASS,
    SPRING_PAD_MASS,
    TABLE_I,
    DriveParams,
    MotorParams,
)
from pso_mujoco.model.plantfile import MOTOR_KEYS, format_plant, si_unit

__all__ = [
    "Estimate",
    "FitResult",
    "LOG_COLUMNS",
    "Log",
    "MIN_SAMPLES",
    "Rig",
    "fit",
    "read_log",
    "simulate",
    "write_log",
]

#: The log's columns, in order (units in the names; module docstring: meanings and signs).
LOG_COLUMNS = ("time_s", "voltage_V", "current_A", "angle_rad", "force_N")

#: Fewer samples than this is too short a log to fit nine parameters.
MIN_SAMPLES = 200

#: N: the load cell "sees contact" above this (GripCycle's contact threshold).
CONTACT_FORCE = 0.5

#: Singular values below this fraction of the largest are the Jacobian's null directions.
NULL_RATIO = 1e-6

#: A 95 % interval wider than this fraction of the value (half-width): poorly identified.
POOR_WIDTH = 0.25
#: An interval wider than this factor either way (log-fitted parameters; the relative
#: half-width for the contact travel) is no estimate: such a parameter is reported as not
#: identifiable, as one on a null direction is. A nearly flat direction that escapes
#: NULL_RATIO (J on the paper's plant: its pole is faster than the log resolves, and the
#: fit drifts it towards 0, where its column vanishes) otherwise gives an interval of
#: exp(±1400), which overflows.
UNCONSTRAINED_FACTOR = 1e3

OBJECT_KEYS = ("stiffness", "damping", "contact_travel")
#: The units of the fitted values: the plant file's own SI units where it has the key (one
#: definition, plantfile.si_unit), the contact travel and angle offset in m and rad.
UNITS = {**{name: si_unit("motor", name) for name in MOTOR_KEYS},
         **{name: si_unit("objects.identified", name) for name in ("stiffness", "damping")},
         "contact_travel": "m", "angle_offset": "rad"}


# --- the log ------------------------------------------------------------------------------
@dataclass(frozen=True)
class Log:
    """A log's columns (SI), checked: see :func:`read_log`."""

    t: np.ndarray
    voltage: np.ndarray
    current: np.ndarray
    angle: np.ndarray
    force: np.ndarray
    source: str = ""

    def __post_init__(self) -> None:
        _check_columns(self, f"log {self.source}" if self.source else "log")

    @property
    def period(self) -> float:
        """s, the sample period."""
        return float((self.t[-1] - self.t[0]) / (len(self.t) - 1))

    @property
    def n(self) -> int:
        return len(self.t)


def _check_columns(log: Log, where: str) -> None:
    columns = dict(zip(LOG_COLUMNS, (log.t, log.voltage, log.current, log.angle, log.force),
                       strict=True))
    lengths = {len(np.asarray(v)) for v in columns.values()}
    if len(lengths) != 1:
        raise ValueError(f"{where}: the columns differ in length ({sorted(lengths)})")
    for name, values in columns.items():
        values = np.asarray(values, dtype=float)
        bad = np.flatnonzero(~np.isfinite(values))
        if bad.size:
            raise ValueError(f"{where}: column {name} has a non-finite value (NaN or inf) at "
                             f"data row {bad[0] + 1}")
    n = lengths.pop()
    if n < MIN_SAMPLES:
        raise ValueError(f"{where}: {n} samples; the fit needs at least {MIN_SAMPLES}")
    step = np.diff(np.asarray(log.t, dtype=float))
    if np.any(step <= 0):
        row = int(np.flatnonzero(step <= 0)[0]) + 2
        raise ValueError(f"{where}: time_s is not increasing at data row {row}")
    mean = (log.t[-1] - log.t[0]) / (n - 1)
    if np.max(np.abs(step - mean)) > 0.01 * mean:
        raise ValueError(f"{where}: time_s is not uniformly sampled (steps from "
                         f"{np.min(step):.4g} s to {np.max(step):.4g} s): resample the log to "
                         "one period")


def read_log(path: str | os.PathLike) -> Log:
    """The log at ``path``: a ValueError of one line naming the problem (missing columns,
    a value that is not a number, NaN, time not increasing or not uniform, too few rows)."""
    name = os.fspath(path)
    where = f"log {name}"
    try:
        with open(name, newline="", encoding="utf-8") as handle:
            rows = list(csv.reader(handle))
    except OSError as error:
        raise ValueError(f"{where}: cannot read it: {error.strerror or error}") from None
    except UnicodeDecodeError:
        raise ValueError(f"{where}: not a CSV text file") from None
    rows = [row for row in rows if row and not row[0].lstrip().startswith("#")]
    if not rows:
        raise ValueError(f"{where}: empty: expected a header row {','.join(LOG_COLUMNS)}")
    header = [cell.strip() for cell in rows[0]]
    missing = [c for c in LOG_COLUMNS if c not in header]
    if missing:
        raise ValueError(f"{where}: missing column{'s' if len(missing) > 1 else ''} "
                         f"{', '.join(missing)}: expected a header with "
                         f"{', '.join(LOG_COLUMNS)}")
    index = [header.index(c) for c in LOG_COLUMNS]
    data = np.empty((len(rows) - 1, len(LOG_COLUMNS)))
    for r, row in enumerate(rows[1:]):
        for j, column in enumerate(index):
            try:
                data[r, j] = float(row[column])
            except (IndexError, ValueError):
                cell = row[column] if column < len(row) else ""
                raise ValueError(f"{where}: data row {r + 1}, column {LOG_COLUMNS[j]}: "
                                 f"expected a number, got {cell!r}") from None
    return Log(*data.T, source=name)


def write_log(path: str | os.PathLike, log: Log, *, comments: tuple[str, ...] = ()) -> None:
    """Write ``log`` as CSV, atomically (``# `` comment lines first, then the header)."""
    with atomic_output(os.fspath(path)) as tmp, open(tmp, "w", newline="",
                                                      encoding="utf-8") as handle:
        for line in comments:
            handle.write(f"# {line}\n")
        writer = csv.writer(handle)
        writer.writerow(LOG_COLUMNS)
        for row in zip(log.t, log.voltage, log.current, log.angle, log.force, strict=True):
            writer.writerow([repr(float(v)) for v in row])


# --- the model ----------------------------------------------------------------------------
@dataclass(frozen=True)
class Rig:
    """The gripper's known parts: not fitted."""

    lead: float = DEFAULT_DRIVE.lead  # m per screw revolution
    moving_mass: float = MOVING_MASS  # kg: carriage, nut and moving jaw (0.1: the testbed's)
    pad_mass: float = SPRING_PAD_MASS  # kg: the object's pad, moving with the jaw in contact

    @property
    def gear(self) -> float:
        return 2.0 * math.pi / self.lead


def _expm(matrix: np.ndarray) -> np.ndarray:
    """The matrix exponential of a small matrix: scaling and squaring of an 18-term Taylor
    series (machine precision at norm <= 1/2). scipy.linalg.expm would do; on a small
    matrix it can cost milliseconds in a threaded BLAS."""
    norm = float(np.max(np.sum(np.abs(matrix), axis=1)))
    squarings = max(0, math.ceil(math.log2(norm / 0.5))) if norm > 0.5 else 0
    scaled = matrix / 2.0**squarings
    result = np.eye(len(matrix))
    term = np.eye(len(matrix))
    for k in range(1, 19):
        term = term @ scaled / k
        result = result + term
    for _ in range(squarings):
        result = result @ result
    return result


def _discrete(p: dict, rig: Rig, period: float, contact: bool):
    """(A, Bu, Φ, Γ) of one regime: state (i, θ, ω), input (V, 1)."""
    n = rig.gear
    jt = p["rotor_inertia"] + (rig.moving_mass + (rig.pad_mass if contact else 0.0)) / n**2
    k = p.get("stiffness", 0.0) if contact else 0.0
    c = p.get("damping", 0.0) if contact else 0.0
    qc = p.get("contact_travel", 0.0)
    big = np.zeros((5, 5))
    big[0, 0] = -p["resistance"] / p["inductance"]
    big[0, 2] = -p["back_emf_constant"] / p["inductance"]
    big[0, 3] = 1.0 / p["inductance"]
    big[1, 2] = 1.0
    big[2, 0] = p["torque_constant"] / jt
    big[2, 1] = -k / (n * n * jt)
    big[2, 2] = -(p["viscous_friction"] + c / (n * n)) / jt
    big[2, 4] = k * qc / (n * jt)
    exact = _expm(big * period)
    return big[:3, :3], big[:3, 3:], exact[:3, :3], exact[:3, 3:]


def _modes(phi: np.ndarray, gam: np.ndarray):
    """Φ's eigenvalues, eigenvectors and their inverse, and Γ in modal coordinates."""
    lam, vec = np.linalg.eig(phi)
    inv = np.linalg.inv(vec)
    return lam, vec, inv, inv @ gam


def _segment(modes, state: np.ndarray, volts: np.ndarray) -> np.ndarray:
    """States at the samples of one regime, (len(volts) + 1, 3), from ``state``: the
    recursion x' = Φ x + Γ (V, 1), mode by mode (first-order IIR filters: fast)."""
    lam, vec, inv, drive = modes
    start = inv @ state
    steps = np.arange(len(volts) + 1)
    z = np.empty((len(volts) + 1, 3), dtype=complex)
    for m in range(3):
        z[:, m] = lam[m] ** steps * start[m]
        z[1:, m] += lfilter([1.0], [1.0, -lam[m]], drive[m, 0] * volts + drive[m, 1])
    return (z @ vec.T).real


#: Samples simulated per call of :func:`_segment` while looking for a contact change.
_CHUNK = 1024


def simulate(params: dict, log: Log, rig: Rig, *, angle_offset: float | None = None,
             speed: float = 0.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(current A, angle rad, force N) of the model at the log's samples, driven by its
    voltage; the state starts at the log's first current and angle (``angle_offset``, if
    given, is the angle at the first sample) and ``speed`` (rad/s). The contact regime
    switches at the first sample whose angle is past the contact's (N q_c)."""
    n_gear = rig.gear
    regimes = (_discrete(params, rig, log.period, False),
               _discrete(params, rig, log.period, True))
    modes = [_modes(r[2], r[3]) for r in regimes]
    theta_c = (n_gear * params["contact_travel"] if "stiffness" in params else math.inf)
    volts = np.asarray(log.voltage, dtype=float)
    size = log.n
    states = np.empty((size, 3))
    state = np.array([float(log.current[0]),
                      float(log.angle[0]) if angle_offset is None else float(angle_offset),
                      float(speed)])
    k = 0
    touching = bool(state[1] > theta_c)
    while k < size:
        chunk = volts[k:k + _CHUNK]
        x = _segment(modes[touching], state, chunk)
        changed = np.flatnonzero((x[:-1, 1] > theta_c) != touching)
        stop = int(changed[0]) if changed.size else len(chunk)
        if stop == 0:  # the first sample is already past the change: switch now
            touching = not touching
            continue
        states[k:k + stop] = x[:stop]
        state = x[stop]
        k += stop
        if changed.size:
            touching = not touching
    current, angle, speed_ = states.T
    force = np.zeros(size)
    if math.isfinite(theta_c):
        inside = angle > theta_c
        a, bu = regimes[1][0], regimes[1][1]
        accel = a[2] @ states[inside].T + bu[2, 0] * volts[inside] + bu[2, 1]
        force[inside] = (params["stiffness"] * (angle[inside] / n_gear
                                                - params["contact_travel"])
                         + params["damping"] * speed_[inside] / n_gear
                         + rig.pad_mass * accel / n_gear)
    return current, angle, force


# --- the fit ------------------------------------------------------------------------------
@dataclass(frozen=True)
class Estimate:
    """One parameter: its value and 95 % interval (None where not identifiable)."""

    name: str
    value: float | None
    low: float | None
    high: float | None
    unit: str
    status: str  # "identified", "poorly identified", "not identifiable", "tied to ..."
    note: str = ""

    @property
    def identified(self) -> bool:
        return self.value is not None and self.status != "not identifiable"


@dataclass
class FitResult:
    """What :func:`fit` found, with the signals to draw measured against fitted."""

    log: Log
    rig: Rig
    estimates: dict[str, Estimate]
    contact: bool  # the load cell saw contact
    fitted: tuple[np.ndarray, np.ndarray, np.ndarray]  # current, angle, force
    rms: dict[str, float]  # residual rms per channel (A, rad, N)
    notes: list[str] = field(default_factory=list)

    def value(self, name: str) -> float | None:
        estimate = self.estimates.get(name)
        return estimate.value if estimate is not None and estimate.identified else None

    @property
    def unidentified(self) -> list[str]:
        return [name for name, e in self.estimates.items() if not e.identified]

    def motor(self) -> MotorParams | None:
        """The fitted motor, or None where a motor parameter is not identifiable."""
        values = [self.value(name) for name in MOTOR_KEYS]
        return None if any(v is None for v in values) else MotorParams(*values)

    def plant_toml(self, *, drive: DriveParams, object_name: str = "identified",
                   max_compression: float = 0.060) -> str:
        """A plant file with the fitted motor and object; ValueError if the motor is not
        fully identified."""
        motor = self.motor()
        if motor is None:
            missing = [n for n in MOTOR_KEYS if self.value(n) is None]
            raise ValueError(f"no plant file: {', '.join(missing)} not identifiable from "
                             "this log")
        given = "given, not identified"
        tables = [("motor", [self._line(name) for name in MOTOR_KEYS]),
                  ("drive", [("lead", drive.lead, given),
                             ("supply_voltage", drive.supply_voltage, "given")]),
                  ("rig", [("moving_mass", self.rig.moving_mass, given)])]
        if self.value("stiffness") is not None and self.value("damping") is not None:
            tables.append((f"objects.{object_name}",
                           [self._line("stiffness"), self._line("damping"),
                            ("max_compression", max_compression, given)]))
        return format_plant(tables, description="identified from "
                            + os.path.basename(self.log.source), comments=(
                                f"Identified by scripts/identify.py from "
                                f"{self.log.source or 'a log'}",
                                f"({self.log.n} samples at {self.log.period * 1e3:.4g} ms). "
                                "Values with their 95 % intervals; the drive is the one the "
                                "log was taken with."))

    def _line(self, name: str) -> tuple[str, float, str]:
        """(key, fitted value, its 95 % interval or status) for format_plant."""
        e = self.estimates[name]
        interval = (f"95 %: {e.low:.6g} .. {e.high:.6g}" if e.low is not None else e.status)
        return name, e.value, interval


def _speed(log: Log) -> np.ndarray:
    window = max(5, min(31, (log.n // 20) * 2 + 1))
    return savgol_filter(log.angle, window, 3, deriv=1, delta=log.period)


def _lstsq(columns: list[np.ndarray], target: np.ndarray) -> np.ndarray:
    matrix = np.column_stack(columns)
    scale = np.linalg.norm(matrix, axis=0)
    scale[scale == 0] = 1.0
    solution, *_ = np.linalg.lstsq(matrix / scale, target, rcond=None)
    return solution / scale


def _first_guess(log: Log, rig: Rig, contact: np.ndarray, initial: MotorParams,
                 tie: bool) -> dict:
    """The equation-error estimates (module docstring), or ``initial``'s where they fail."""
    t, n = log.t, rig.gear
    omega = _speed(log)
    integral = lambda x: cumulative_trapezoid(x, t, initial=0.0)  # noqa: E731
    theta = log.angle - log.angle[0]
    r, ell, kb = _lstsq([integral(log.current), log.current - log.current[0], theta],
                        integral(log.voltage))
    guess = {name: getattr(initial, name) for name in MOTOR_KEYS}
    for name, value in (("resistance", r), ("inductance", ell), ("back_emf_constant", kb)):
        if value > 0:
            guess[name] = float(value)
    moving = rig.moving_mass / n**2
    if contact.any() and not tie:
        km, b, jt = _lstsq([integral(log.current), -theta, -(omega - omega[0])],
                           integral(log.force) / n)
    else:
        km = guess["back_emf_constant"]
        b, jt = _lstsq([theta, omega - omega[0]], km * integral(log.current)
                       - integral(log.force) / n)
    for name, value in (("torque_constant", km), ("viscous_friction", b),
                        ("rotor_inertia", jt - moving)):
        if value > 0:
            guess[name] = float(value)
    if contact.any():
        k, kq, c = _lstsq([log.angle[contact] / n, -np.ones(contact.sum()),
                           omega[contact] / n], log.force[contact])
        travel = log.angle / n
        first = int(np.argmax(contact))
        guess["stiffness"] = float(k) if k > 0 else 1000.0
        guess["damping"] = float(c) if c > 0 else 0.1 * guess["stiffness"] * log.period
        qc = kq / k if k > 0 else travel[first]
        guess["contact_travel"] = float(qc) if np.isfinite(qc) else float(travel[first])
    return guess


_LINEAR = ("contact_travel", "angle_offset")


def fit(log: Log, rig: Rig = Rig(), *, initial: MotorParams = TABLE_I,
        tie_km_to_kb: bool = False, fixed: dict[str, float] | None = None) -> FitResult:
    """Fit the model to ``log`` (module docstring). ``initial``: the motor to fall back on
    where the first guess fails. ``tie_km_to_kb``: Km = Kb, not fitted separately.
    ``fixed``: motor parameters known otherwise (a datasheet's J, say), not fitted."""
    fixed = dict(fixed or {})
    for name, value in fixed.items():
        if name not in MOTOR_KEYS or not (math.isfinite(value) and value > 0):
            raise ValueError(f"fixed: {name}={value!r}: expected a motor parameter "
                             f"({', '.join(MOTOR_KEYS)}) > 0")
    if tie_km_to_kb and "torque_constant" in fixed:
        raise ValueError("fixed: torque_constant with tie_km_to_kb: give one or the other")
    contact = log.force > CONTACT_FORCE
    seen = bool(contact.sum() >= 10)
    guess = _first_guess(log, rig, contact, initial, tie_km_to_kb)
    guess.update(fixed)
    names = [n for n in MOTOR_KEYS if not (tie_km_to_kb and n == "torque_constant")
             and n not in fixed]
    if seen:
        names += list(OBJECT_KEYS)
    names.append("angle_offset")
    guess["angle_offset"] = float(log.angle[0])
    speed0 = float(_speed(log)[0])
    measured = (log.current, log.angle, log.force)
    span = [max(float(np.ptp(x)), 1e-12) for x in measured]

    def unpack(z: np.ndarray) -> dict:
        p = {}
        for name, value in zip(names, z, strict=True):
            if name == "contact_travel":
                p[name] = value * 1e-3
            elif name == "angle_offset":
                p[name] = value
            else:
                p[name] = math.exp(value)
        if tie_km_to_kb:
            p["torque_constant"] = p["back_emf_constant"]
        p.update(fixed)
        return p

    def run(z: np.ndarray):
        p = unpack(z)
        return simulate(p, log, rig, angle_offset=p["angle_offset"], speed=speed0)

    def residuals(z: np.ndarray, weights) -> np.ndarray:
        sims = run(z)
        channels = sims if seen else sims[:2]
        parts = [(s - m) * w for s, m, w in zip(channels, measured, weights, strict=False)]
        return np.concatenate(parts) / math.sqrt(log.n)

    z0 = np.array([guess[n] * 1e3 if n == "contact_travel" else
                   guess[n] if n == "angle_offset" else math.log(guess[n]) for n in names])
    weights = [1.0 / (1e-3 * s) for s in span]  # first pass: 0.1 % of each channel's span
    solution = least_squares(residuals, z0, args=(weights,), method="trf", x_scale="jac",
                             max_nfev=200)
    sims = run(solution.x)
    spread = [float(np.std(s - m)) for s, m in zip(sims, measured, strict=True)]
    weights = [1.0 / max(s, 1e-9 * sp) for s, sp in zip(spread, span, strict=True)]
    solution = least_squares(residuals, solution.x, args=(weights,), method="trf",
                             x_scale="jac", max_nfev=200)
    z = solution.x
    sims = run(z)
    estimates, notes = _intervals(names, z, lambda x: residuals(x, weights), unpack,
                                  3 if seen else 2)
    if tie_km_to_kb:
        kb = estimates["back_emf_constant"]
        estimates["torque_constant"] = Estimate("torque_constant", kb.value, kb.low, kb.high,
                                                UNITS["torque_constant"], "tied to Kb",
                                                "Km = Kb (SI units), as asked")
    for name, value in fixed.items():
        estimates[name] = Estimate(name, value, None, None, UNITS[name], "given",
                                   "fixed, not fitted")
    if not seen:
        for name in ("stiffness", "damping"):
            estimates[name] = Estimate(name, None, None, None, UNITS[name], "not identifiable",
                                       "the load cell never sees contact in this log")
        notes.append("no contact in the log: the object is not seen")
    estimates.pop("angle_offset", None)
    ordered = {name: estimates[name] for name in (*MOTOR_KEYS, *OBJECT_KEYS)
               if name in estimates}
    rms = {name: float(np.sqrt(np.mean((s - m) ** 2)))
           for name, s, m in zip(("current_A", "angle_rad", "force_N"), sims, measured,
                                 strict=True)}
    return FitResult(log=log, rig=rig, estimates=ordered, contact=seen, fitted=sims, rms=rms,
                     notes=notes)


def _correlation_time(residuals: np.ndarray, channels: int) -> float:
    """Samples per independent one, the largest over the channels: 1 + 2 Σ ρ_k of each
    channel's residual autocorrelation, summed while it stays above 0.05."""
    longest = 1.0
    for part in np.split(residuals, channels):
        part = part - part.mean()
        spectrum = np.fft.rfft(part, 2 * len(part))
        acf = np.fft.irfft(spectrum * np.conj(spectrum))[:len(part)]
        if acf[0] <= 0:
            continue
        rho = acf / acf[0]
        below = np.flatnonzero(rho[1:] < 0.05)
        end = int(below[0]) + 1 if below.size else len(rho)
        longest = max(longest, 1.0 + 2.0 * float(np.sum(rho[1:end])))
    return longest


def _intervals(names, z, residuals, unpack, channels):
    """Estimates with 95 % intervals from a central-difference Jacobian; null directions."""
    r0 = residuals(z)
    jac = np.empty((r0.size, z.size))
    for j in range(z.size):
        step = 1e-4 * max(1.0, abs(z[j])) if names[j] not in _LINEAR else 1e-4
        up, down = z.copy(), z.copy()
        up[j] += step
        down[j] -= step
        jac[:, j] = (residuals(up) - residuals(down)) / (2 * step)
    column = np.linalg.norm(jac, axis=0)
    column[column == 0] = 1.0
    scaled = jac / column
    _, sv, vt = np.linalg.svd(scaled, full_matrices=False)
    null = sv < NULL_RATIO * sv[0]
    in_null = (vt[null] ** 2).sum(axis=0) if null.any() else np.zeros(z.size)
    dof = max(1, r0.size - int((~null).sum()))
    inverse = (vt[~null].T / sv[~null] ** 2) @ vt[~null]
    # Gauss-Newton covariance, widened by the residuals' correlation time (in samples):
    # they are not white (model error, quantisation), so fewer samples count as independent.
    cov = float(r0 @ r0) / dof * _correlation_time(r0, channels) * inverse / np.outer(
        column, column)
    values = unpack(z)
    estimates, notes, flat = {}, [], []
    together = [names[j] for j in range(z.size) if in_null[j] > 0.01]
    for j, name in enumerate(names):
        unit = UNITS[name]
        if in_null[j] > 0.01:
            others = [n for n in together if n != name]
            estimates[name] = Estimate(name, None, None, None, unit, "not identifiable",
                                       "moves with " + ", ".join(others) if others else
                                       "the log does not constrain it")
            continue
        half = 1.96 * math.sqrt(max(cov[j, j], 0.0))
        value = values[name]
        if _unconstrained(name, half, value):
            estimates[name] = Estimate(name, None, None, None, unit, "not identifiable",
                                       "the log does not constrain it: its 95 % interval "
                                       f"spans more than a factor of {UNCONSTRAINED_FACTOR:g}")
            flat.append(name)
            continue
        if name == "contact_travel":
            low, high = value - half * 1e-3, value + half * 1e-3
            width = half * 1e-3 / abs(value) if value else math.inf
        elif name == "angle_offset":
            low, high, width = value - half, value + half, 0.0
        else:
            low, high = value * math.exp(-half), value * math.exp(half)
            width = math.expm1(half)
        status = "identified" if width <= POOR_WIDTH else "poorly identified"
        estimates[name] = Estimate(name, value, low, high, unit, status)
    if len(together) > 1:
        notes.append(f"not identifiable from this log: {', '.join(together)} move together "
                     "(the Jacobian has a null direction)")
    elif together:
        notes.append(f"not identifiable from this log: {together[0]} (the log does not "
                     "constrain it: a null direction of the Jacobian)")
    for name in flat:
        notes.append(f"not identifiable from this log: {name} ({estimates[name].note})")
    return estimates, notes


def _unconstrained(name: str, half: float, value: float) -> bool:
    """Whether a 95 % half-width ``half`` (log units, or mm for the contact travel) leaves
    the parameter unconstrained (UNCONSTRAINED_FACTOR)."""
    if not math.isfinite(half):
        return True
    if name == "angle_offset":
        return False
    if name == "contact_travel":
        return not value or half * 1e-3 / abs(value) > UNCONSTRAINED_FACTOR
    return half > math.log(UNCONSTRAINED_FACTOR)
