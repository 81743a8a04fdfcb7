"""What a plant file implies, before a run: derived numbers, and the linearised model in
contact for a MATLAB user (issue 21, item 4; ``scripts/plant.py``).

:func:`derived` gives the stall force, free speed, time constants, the chosen step, the
servo's gains, poles and margins, the force limit and the speed-limited floor of every
object the plant can grip. :func:`linearised` gives the model in contact with one spring
object, as docs/physics.md "Physics" writes it (states: the current i A, the squeeze q m measured
from first contact, the jaw speed v m/s; the pad moves with the jaw)::

    L di/dt = V − R i − Kb N v
    (J N² + m_c + m_p) dv/dt = N Km i − (B N² + b_s + c) v − K q,       dq/dt = v
    F = m_p dv/dt + c v + K q        (the load cell),      θ = N q

and the closed inner loop (the servo in position mode, p_ref m in, every control period,
:func:`~pso_mujoco.control.servo.closed_loop` in contact) as a discrete state space.
:func:`export` writes both as ``.mat`` (scipy.io) and JSON, with step and Bode plots (PNG).
"""

from __future__ import annotations

import json
import math
import os

import numpy as np
from scipy import io as sio
from scipy import signal

from pso_mujoco.atomic import atomic_output
from pso_mujoco.control.servo import closed_loop, design_servo, motor_speed, plant_matrices
from pso_mujoco.evaluate.metrics import speed_limited_floor
from pso_mujoco.model.params import OBJECTS, SPRING_PAD_MASS, ObjectParams
from pso_mujoco.model.plantfile import PlantSpec

__all__ = ["derived", "export", "linearised", "report_lines", "spring_objects"]


def spring_objects(spec: PlantSpec) -> dict[str, ObjectParams]:
    """The linear objects the plant can grip: the built-in spring pads and the file's own."""
    out = {name: obj for name, obj in OBJECTS.items() if obj.kind == "spring"}
    out.update({obj.name: obj for obj in spec.objects})
    return out


def _design(spec: PlantSpec):
    return design_servo(spec.motor, spec.drive, request=spec.servo,
                        control_period=spec.rig.control_period,
                        moving_mass=spec.rig.moving_mass)


def derived(spec: PlantSpec) -> dict:
    """The numbers a plant file implies, in SI, as plain data."""
    m, d, rig = spec.motor, spec.drive, spec.rig
    n = d.gear
    reflected = m.rotor_inertia * n**2 + rig.moving_mass
    design = _design(spec)
    stall = (spec.current_limit.stall_force(m, d) if spec.current_limit is not None
             else d.stall_force(m))
    jaw_speed = d.jaw_speed(m)
    roots = np.roots([m.inductance * reflected,
                      m.inductance * m.viscous_friction * n**2 + m.resistance * reflected,
                      m.speed_damping * n**2])
    return {
        "stall_force_N": stall,
        "stall_current_A": d.supply_voltage / m.resistance,
        "free_rotor_speed_rad_per_s": m.no_load_speed(d.supply_voltage),
        "free_jaw_speed_m_per_s": jaw_speed,
        "electrical_time_constant_s": m.electrical_time_constant,
        "mechanical_time_constant_s": reflected / n**2 * m.resistance / m.speed_damping,
        "reflected_mass_kg": reflected,
        "free_motor_poles_per_s": [_pole(p) for p in sorted(roots, key=abs) if p.imag >= 0],
        "motor_speed_per_s": motor_speed(m, d, moving_mass=rig.moving_mass),
        "timestep_s": spec.sim.timestep,
        "steps_per_control_period": round(rig.control_period / spec.sim.timestep),
        "control_period_s": rig.control_period,
        "force_limit_N": rig.force_limit,
        "servo": {
            "method": design.method, "kp_V_per_rad": design.kp, "kd_V_s_per_rad": design.kd,
            "bandwidth_rad_per_s": design.bandwidth, "damping_ratio": design.damping_ratio,
            "poles_per_s": [_pole(p) for p in design.poles if p.imag >= 0],
            "rate_margin": design.rate_margin, "dominance": design.dominance,
            "delay_margin_periods": design.delay_margin_ticks,
            "linear_range_m": design.linear_range,
        },
        "floor_N2s": {name: speed_limited_floor(stiffness=obj.rise_stiffness,
                                                band=rig.force_band, jaw_speed=jaw_speed)
                      for name, obj in spring_objects(spec).items()},
        "warnings": list(spec.warnings()),
    }


def _pole(p: complex) -> float | list[float]:
    """A real pole as a number, a complex one as [re, im] (1/s)."""
    p = complex(p)
    return p.real if abs(p.imag) <= 1e-9 * max(1.0, abs(p)) else [p.real, p.imag]


def _pole_text(p) -> str:
    if isinstance(p, list):
        return f"{p[0]:.4g} ± {abs(p[1]):.4g}j"
    return f"{p:.4g}"


def report_lines(spec: PlantSpec) -> list[str]:
    """:func:`derived` as the lines ``plant.py check`` prints."""
    x = derived(spec)
    s = x["servo"]
    lines = [
        f"stall force        {x['stall_force_N']:.4g} N (stall current "
        f"{x['stall_current_A']:.4g} A at {spec.drive.supply_voltage:g} V)",
        f"free speed         {x['free_jaw_speed_m_per_s'] * 1e3:.4g} mm/s at the jaw, "
        f"{x['free_rotor_speed_rad_per_s']:.4g} rad/s at the rotor",
        f"time constants     L/R {x['electrical_time_constant_s'] * 1e3:.4g} ms, mechanical "
        f"M R/((B R + Km Kb) N²) {x['mechanical_time_constant_s'] * 1e3:.4g} ms "
        f"(M = J N² + m_c = {x['reflected_mass_kg']:.4g} kg)",
        "free motor poles   " + ", ".join(_pole_text(p) for p in x["free_motor_poles_per_s"])
        + " 1/s",
        f"step               {x['timestep_s'] * 1e6:.4g} us "
        f"({x['steps_per_control_period']} per {x['control_period_s'] * 1e3:g} ms control "
        "period)",
        f"servo ({s['method']})     Kp {s['kp_V_per_rad']:.4g} V/rad, Kd "
        f"{s['kd_V_s_per_rad']:.4g} V*s/rad: ωn {s['bandwidth_rad_per_s']:.4g} rad/s, ζ "
        f"{s['damping_ratio']:.3g}",
        "servo poles        " + ", ".join(_pole_text(p) for p in s["poles_per_s"]) + " 1/s",
        f"servo margins      rate (2π/T)/ωn {s['rate_margin']:.3g}, next pole "
        f"{s['dominance']:.3g}x faster, stable with {s['delay_margin_periods']} extra "
        f"period(s) of delay, linear range {s['linear_range_m'] * 1e3:.3g} mm",
        f"force limit        {x['force_limit_N']:.4g} N (load cell "
        f"{spec.rig.load_cell_rating:.4g} N / safety factor {spec.rig.safety_factor:g})",
        "speed-limited floor " + ", ".join(f"{name} {value:.3g}" for name, value in
                                          x["floor_N2s"].items()) + " N²·s",
    ]
    lines += [f"warning: {w}" for w in x["warnings"]]
    return lines


def linearised(spec: PlantSpec, obj: ObjectParams) -> dict:
    """The model in contact with the spring object ``obj`` (module docstring), as arrays:
    the open loop V → (F, θ) continuous, and the closed inner loop p_ref → (F, θ) sampled."""
    if obj.kind != "spring":
        raise ValueError(f"linearised: {obj.name!r} is a {obj.kind} object; the linearised "
                         "model is for spring pads")
    m, d, rig = spec.motor, spec.drive, spec.rig
    contact = dict(moving_mass=rig.moving_mass, screw_damping=spec.screw.viscous_friction,
                   stiffness=obj.stiffness, object_damping=obj.damping,
                   pad_mass=SPRING_PAD_MASS)
    a, b = plant_matrices(m, d, **contact)
    force_row = SPRING_PAD_MASS * a[2] + np.array([0.0, obj.stiffness, obj.damping])
    c = np.vstack([force_row, [0.0, d.gear, 0.0]])
    dmat = np.zeros((2, 1))
    num, den = signal.ss2tf(a, b, c[:1], dmat[:1])
    design = _design(spec)
    loop = closed_loop(m, d, design.kp, design.kd, control_period=rig.control_period,
                       **contact)
    c_loop = np.zeros((2, loop.a.shape[0]))
    c_loop[0, :3], c_loop[1] = force_row, loop.c
    num_d, den_d = signal.ss2tf(loop.a, loop.b[:, None], c_loop[:1], np.zeros((1, 1)))
    return {
        "object": {"name": obj.name, "stiffness_N_per_m": obj.stiffness,
                   "damping_N_s_per_m": obj.damping, "pad_mass_kg": SPRING_PAD_MASS},
        "open_loop": {
            "states": ["current A", "squeeze from contact m", "jaw speed m/s"],
            "input": "voltage V", "outputs": ["load cell force N", "rotor angle rad"],
            "A": a, "B": b, "C": c, "D": dmat,
            "force_per_voltage_num": _trim(num[0]), "force_per_voltage_den": den},
        "closed_inner_loop": {
            "dt_s": rig.control_period,
            "states": ["current A", "squeeze from contact m", "jaw speed m/s",
                       "last angle rad", "speed estimate rad/s"],
            "input": "set-point p_ref m (from contact, position mode)",
            "outputs": ["load cell force N", "rotor angle rad"],
            "A": loop.a, "B": loop.b[:, None], "C": c_loop, "D": np.zeros((2, 1)),
            "force_per_setpoint_num": _trim(num_d[0]), "force_per_setpoint_den": den_d,
            "kp_V_per_rad": design.kp, "kd_V_s_per_rad": design.kd},
    }


def _trim(num: np.ndarray) -> np.ndarray:
    """ss2tf's numerator without the leading zeros its rounding leaves (|x| < 1e-12 of max)."""
    num = np.asarray(num, dtype=float)
    keep = np.flatnonzero(np.abs(num) > 1e-12 * np.max(np.abs(num)))
    return num[keep[0]:] if keep.size else num


def _plain(value):
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    return value


def export(spec: PlantSpec, obj: ObjectParams, out: str) -> list[str]:
    """Write ``out``/NAME.mat, NAME.json, NAME_step.png and NAME_bode.png (NAME: the
    object's); returns the paths."""
    model = linearised(spec, obj)
    os.makedirs(out, exist_ok=True)
    stem = os.path.join(out, f"plant_{obj.name}")
    paths = [f"{stem}.mat", f"{stem}.json", f"{stem}_step.png", f"{stem}_bode.png"]
    flat = {}
    for part, short in (("open_loop", "ol"), ("closed_inner_loop", "cl")):
        for key, value in model[part].items():
            if isinstance(value, (np.ndarray, float, int)):
                flat[f"{short}_{key}"] = np.asarray(value, dtype=float)
    with atomic_output(paths[0]) as tmp:
        sio.savemat(tmp, flat, format="5")
    with atomic_output(paths[1]) as tmp, open(tmp, "w", encoding="utf-8") as handle:
        json.dump({"source": spec.source, **_plain(model)}, handle, indent=1)
    _plots(model, paths[2], paths[3])
    return paths


def _plots(model: dict, step_path: str, bode_path: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ol, cl = model["open_loop"], model["closed_inner_loop"]
    open_tf = signal.TransferFunction(ol["force_per_voltage_num"], ol["force_per_voltage_den"])
    dt = cl["dt_s"]
    closed_tf = signal.dlti(cl["force_per_setpoint_num"], cl["force_per_setpoint_den"], dt=dt)
    poles = np.abs(np.real(np.roots(ol["force_per_voltage_den"])))
    slow = max(float(np.min(poles[poles > 0])), 1e-3) if np.any(poles > 0) else 1.0
    duration = min(5.0 / slow, 20.0)
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.6))
    t, y = signal.step(open_tf, T=np.linspace(0.0, duration, 2000))
    axes[0].plot(t, y)
    axes[0].set(title="open loop: F per V step", xlabel="s", ylabel="N/V")
    z = np.abs(np.linalg.eigvals(np.asarray(cl["A"])))
    decay = -math.log(max(float(np.max(z)), 1e-300)) / dt  # 1/s, the slowest mode's
    ticks = int(min(max(10.0 / max(decay, 1e-9) / dt, 50), 5000))
    td, yd = signal.dstep(closed_tf, n=ticks)
    axes[1].step(td, np.squeeze(yd[0]) * 1e-3, where="post")
    axes[1].set(title="closed inner loop: F per 1 mm set-point step", xlabel="s", ylabel="N")
    fig.suptitle(f"linearised in contact with {model['object']['name']}")
    fig.tight_layout()
    with atomic_output(step_path) as tmp:
        fig.savefig(tmp, format="png", dpi=110)
    plt.close(fig)
    fig, axes = plt.subplots(2, 1, figsize=(7, 6), sharex=True)
    w = np.logspace(-1, math.log10(math.pi / dt), 400)
    _, mag, phase = open_tf.bode(w=w)
    axes[0].semilogx(w, mag, label="open loop F/V (dB re 1 N/V)")
    axes[1].semilogx(w, phase, label="open loop")
    _, mag_d, phase_d = closed_tf.bode(w=w * dt)
    axes[0].semilogx(w, mag_d, label="closed inner loop F/p_ref (dB re 1 N/m)")
    axes[1].semilogx(w, phase_d, label="closed inner loop")
    axes[0].set(ylabel="dB")
    axes[1].set(ylabel="deg", xlabel="rad/s")
    for ax in axes:
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=8)
    fig.tight_layout()
    with atomic_output(bode_path) as tmp:
        fig.savefig(tmp, format="png", dpi=110)
    plt.close(fig)
