"""Issue 14, item 2: the motor drive's current limit and heating, each against a closed form.

* **Current limit** I_max: the stall force against the hard object is N·Km·min(I_max, V/R)
  within 1 % on both backends (N = 2π/lead); the callback's current never exceeds I_max,
  not by a bit, also where the callback clamps it itself (with heating on); a limit above
  every current the run reaches changes no bit of the trajectory. The native ``<dcmotor>``
  clamps the torque (its ``saturation``), not its current state.
* **Heating**, R(T) = R0 (1 + α (T − T0)), C_th dT/dt = i² R(T) − (T − T_amb)/R_th, at a held
  rotor: at the current limit (constant current) the ODE is linear, its exponential holds
  within 1 % (measured 2e-4, Euler's error); at a constant voltage the ODE is separable,
  its closed form t(T) holds within 1 % (measured 0.3 %: the current's L/R lag behind
  V/R(T)), and the stall current V/R(T) falls as R rises. Native and callback agree.
* The C and Python callbacks stay bit-identical with heating and the limit; both off, the
  model is the default one (the pinned summaries check the rest).
"""

from __future__ import annotations

import dataclasses
import math

import mujoco
import numpy as np
import pytest
from scipy.optimize import brentq

from pso_mujoco.model import native
from pso_mujoco.model.motor import limited_rate
from pso_mujoco.model.openloop import record
from pso_mujoco.model.params import DEFAULT_DRIVE, TABLE_I, CurrentLimit, ThermalParams
from pso_mujoco.model.plant import Plant
from pso_mujoco.model.plantfile import PlantSpec, load_plant
from pso_mujoco.model.scene import SceneConfig, current_address, load_model

#: A small motor's winding, fast on purpose (R_th·C_th = 1 s), so a test runs seconds.
HEAT = ThermalParams(thermal_resistance=2.0, thermal_capacitance=0.5,
                     temperature_coefficient=0.00393, reference_temperature=20.0,
                     ambient_temperature=25.0)
LIMIT = 3.0  # A, a quarter of Table I's 12 A stall current at 24 V


@pytest.fixture(autouse=True)
def _no_callback_left_behind():
    assert mujoco.get_mjcb_act_dyn() is None
    yield
    assert mujoco.get_mjcb_act_dyn() is None


@pytest.fixture(scope="module")
def c_available():
    reason = native.unavailable_reason()
    if reason is not None:
        pytest.skip(reason)


def _profile(t: float) -> float:  # close, hold, back off, reverse: every sign of V and ω
    return 24.0 if t < 0.45 else 6.0 if t < 0.7 else -3.0 if t < 0.85 else -24.0


def _hold_rotor(plant: Plant) -> None:
    """A brake on the carriage: 1e9 N·s/m (implicit in Euler), so ω stays below 1e-5 rad/s."""
    plant.model.dof_damping[plant.model.joint("gripper/carriage").dofadr[0]] = 1e9


def _run(plant: Plant, voltage: float, duration: float) -> np.ndarray:
    """Rows of (t s, temperature rise K, current A, rotor speed rad/s), every step."""
    plant.voltage = voltage
    rows = np.empty((int(round(duration / plant.timestep)), 4))
    for k in range(len(rows)):
        plant.step()
        rows[k] = (plant.time, plant.winding_temperature - HEAT.ambient_temperature,
                   plant.current, plant.rotor_speed)
    return rows


# --- the current limit ----------------------------------------------------------------------
@pytest.mark.parametrize("limit", [LIMIT, 15.0])  # below and above V/R = 12 A
@pytest.mark.parametrize("motor", ["callback", "native"])
def test_stall_force_is_gear_km_times_the_limited_current(motor, limit):
    expected = CurrentLimit(limit).stall_force(TABLE_I, DEFAULT_DRIVE)  # N·Km·min(I_max, V/R)
    assert expected == pytest.approx(DEFAULT_DRIVE.gear * 0.1 * min(limit, 12.0), rel=1e-12)
    with Plant.make(object="hard", motor=motor, current_limit=limit) as plant:
        plant.voltage = 24.0
        most = 0.0
        for _ in range(12000):  # 6 s: the squeeze settles with B N²/K = 0.63 s
            plant.step()
            most = max(most, abs(plant.current))
        assert abs(plant.jaw_velocity) < 1e-4
        assert plant.contact_force == pytest.approx(expected, rel=0.01)
        force = DEFAULT_DRIVE.gear * float(plant.data.actuator_force[0])  # N at the jaw
        assert force == pytest.approx(expected, rel=0.01)
        if motor == "callback":
            assert most <= limit  # the current itself, exactly
            if limit < 12.0:
                assert plant.current == limit
        elif limit < 12.0:  # the dcmotor clamps the torque; its current state is unlimited
            assert force == pytest.approx(expected, rel=1e-12)
            assert plant.current > 11.9


@pytest.mark.parametrize("motor", ["callback", "native"])
def test_a_limit_above_every_current_changes_no_bit(motor):
    runs = {}
    for limit in (None, 15.0):
        with Plant.make(object="hard", motor=motor, current_limit=limit) as plant:
            runs[limit] = record(plant, voltage=_profile, duration=1.0)
    assert np.abs(runs[None].current).max() < 15.0
    for field in ("current", "jaw_position", "contact_force"):
        assert np.array_equal(getattr(runs[None], field), getattr(runs[15.0], field)), field


def test_the_backends_agree_with_a_current_limit():
    """Free motion at the limit: the callback clamps the current, the dcmotor the torque;
    the jaw differs only after the limit lets go (the dcmotor's current state decays from
    above I_max first): 21 µm of 8.3 mm, 0.25 % (measured)."""
    runs = {}
    for motor in ("callback", "native"):
        with Plant.make(object="hard", motor=motor, current_limit=LIMIT,
                        current_update="exact") as plant:
            runs[motor] = record(plant, voltage=_profile, duration=1.0)
    travel = np.abs(runs["callback"].jaw_position).max()
    assert travel > 5e-3
    assert np.abs(runs["callback"].jaw_position - runs["native"].jaw_position).max() < (
        0.005 * travel)


def _overshooting(step: float, count: int) -> list[float]:
    """Currents from which the plain clamp's slope (I_max − i)/h, in MuJoCo's Euler update
    i + h·slope, lands an ulp above I_max (about 1 in 100 in [0, 1) A; none within a factor 2
    of the limit, where Table I's at most 0.4 A a step reach it from)."""
    rng = np.random.default_rng(0)
    found = [c for c in rng.uniform(0.0, 1.0, 400 * count) if c + (LIMIT - c) / step * step > LIMIT]
    assert len(found) >= count, "the plain clamp overshoots for some currents"
    return found[:count]


def test_limited_rate_never_overshoots_by_a_bit():
    h = 5e-4
    for current in _overshooting(h, 20):
        assert current + limited_rate(current, 1e6, LIMIT, h) * h <= LIMIT
        assert -current + limited_rate(-current, -1e6, LIMIT, h) * h >= -LIMIT
    assert limited_rate(1.0, 5.0, LIMIT, h) == 5.0  # within the limit: untouched


@pytest.mark.parametrize("code", ["c", "python"])
def test_with_heating_the_callback_keeps_the_limit_exactly(c_available, code):
    """With heating on, MuJoCo's actrange would clamp the temperature too: the callback
    clamps the current itself. A motor of L/R = 50 us, where one step jumps past the limit
    from a current at which the plain clamp overshoots by an ulp."""
    fast = dataclasses.replace(TABLE_I, inductance=1e-4)
    with Plant.make(object="nominal", thermal=HEAT, current_limit=LIMIT, motor_code=code,
                    motor_params=fast, current_update="exact") as plant:
        assert plant.model.actuator_actlimited[0] == 0 and plant.model.actuator_actnum[0] == 2
        for start in _overshooting(plant.timestep, 5):
            for sign in (1.0, -1.0):
                plant.reset()
                plant.voltage = 24.0 * sign
                plant.data.act[current_address(plant.model, 0)] = start * sign
                plant.step()
                assert 0.0 <= LIMIT - plant.current * sign <= 1e-15  # at most an ulp below
        rows = _run(plant, 24.0, 0.01)
        assert np.abs(rows[:, 2]).max() == LIMIT


# --- heating --------------------------------------------------------------------------------
@pytest.mark.parametrize(("current_update", "code"),
                         [("euler", "auto"), ("exact", "auto"), ("euler", "python")])
def test_heating_at_a_constant_current_is_the_exponential(current_update, code):
    """At the limit the current is constant: C dθ/dt = a − b θ, θ = θ_ss + (θ1 − θ_ss) e^(−b t/C)
    from the step where the current reaches I_max (4.5 ms in)."""
    with Plant.make(object="nominal", thermal=HEAT, current_limit=LIMIT, motor_code=code,
                    current_update=current_update) as plant:
        _hold_rotor(plant)
        rows = _run(plant, 24.0, 3.0)
    assert np.abs(rows[:, 3]).max() < 1e-5  # held
    first = int(np.argmax(rows[:, 2] == LIMIT))
    assert rows[first, 0] < 0.01 and np.all(rows[first:, 2] == LIMIT)
    t, rise = rows[first:, 0] - rows[first, 0], rows[first:, 1]
    expected = np.array([HEAT.constant_current_rise(TABLE_I, LIMIT, x, start=rise[0])
                         for x in t])
    assert np.max(np.abs(rise - expected) / expected) < 0.01
    steady = HEAT.constant_current_rise(TABLE_I, LIMIT, math.inf)
    assert steady == pytest.approx(42.76, rel=1e-3) and rise[-1] > 0.9 * steady
    # and from the start, ignoring the first 4.5 ms: within 1 % of the steady rise
    from_zero = [HEAT.constant_current_rise(TABLE_I, LIMIT, x) for x in rows[:, 0]]
    assert np.max(np.abs(rows[:, 1] - from_zero)) < 0.01 * steady


def _constant_voltage_time(voltage: float):
    """t(θ) at a held rotor and constant voltage, quasi-static current V/R(T): separable,

        dt = C R_th u dθ / (V² R_th − R0 θ u),  u = u0 + α θ,  u0 = 1 + α (T_amb − T0),

    the denominator −R0 α (θ − θ+)(θ − θ−), partial fractions: logarithms. θ+ the steady rise.
    """
    r0, alpha = TABLE_I.resistance, HEAT.temperature_coefficient
    r_th, c_th = HEAT.thermal_resistance, HEAT.thermal_capacitance
    u0 = 1 + alpha * (HEAT.ambient_temperature - HEAT.reference_temperature)
    root = math.sqrt((r0 * u0) ** 2 + 4 * r0 * alpha * voltage**2 * r_th)
    high, low = (-r0 * u0 + root) / (2 * r0 * alpha), (-r0 * u0 - root) / (2 * r0 * alpha)
    a, b = (u0 + alpha * high) / (high - low), (u0 + alpha * low) / (low - high)

    def time(rise: float) -> float:
        return -(c_th * r_th / alpha) * (a * math.log(high - rise) + b * math.log(rise - low))

    return time, high


@pytest.mark.parametrize(("motor", "current_update", "code"),
                         [("callback", "euler", "auto"), ("callback", "exact", "auto"),
                          ("callback", "euler", "python"), ("native", "exact", "auto")])
def test_heating_at_a_constant_voltage_and_the_stall_current_falling(motor, current_update,
                                                                     code):
    voltage = 6.0  # 3 A cold, 18 W
    time, steady = _constant_voltage_time(voltage)
    with Plant.make(object="nominal", motor=motor, thermal=HEAT, motor_code=code,
                    current_update=current_update) as plant:
        _hold_rotor(plant)
        rows = _run(plant, voltage, 4.0)
        assert plant.winding_resistance == pytest.approx(
            TABLE_I.resistance * (1 + HEAT.temperature_coefficient
                                  * (plant.winding_temperature - HEAT.reference_temperature)),
            rel=1e-12)
    rows = rows[int(round(0.1 / plant.timestep)) - 1:]  # from 0.1 s: 7 L/R after the step
    t0, rise0 = rows[0, 0], rows[0, 1]
    expected = np.array([brentq(lambda x, t=t: time(x) - time(rise0) - (t - t0), rise0,
                                steady - 1e-12) if t > t0 else rise0 for t in rows[:, 0]])
    assert np.max(np.abs(rows[:, 1] - expected) / expected) < 0.01
    assert rows[-1, 1] > 0.9 * steady  # 4 s: near the steady 32 K
    stall = voltage / (TABLE_I.resistance * (1 + HEAT.temperature_coefficient * (
        rows[:, 1] + HEAT.ambient_temperature - HEAT.reference_temperature)))
    assert np.max(np.abs(rows[:, 2] / stall - 1)) < 0.01  # i = V/R(T)
    assert np.all(np.diff(rows[:, 2]) < 0) and rows[-1, 2] < 0.92 * rows[0, 2]  # falls as R rises


def test_heating_native_and_callback_agree():
    """The dcmotor holds L/R0, not L, fixed (its inductance scales with R(T)/R0): its
    electrical transient is 2 % slower here, where T_amb is 5 K above T0, so the current
    differs by 0.7 % in the first 15 ms (measured); after it, temperature and current agree
    to 1e-3 (measured 5e-4 and 1e-4)."""
    runs = {}
    for motor in ("callback", "native"):
        with Plant.make(object="nominal", motor=motor, thermal=HEAT,
                        current_update="exact") as plant:
            _hold_rotor(plant)
            runs[motor] = _run(plant, 6.0, 2.0)
    difference = np.abs(runs["callback"] - runs["native"])
    scale = runs["native"].max(axis=0)
    assert difference[:, 1].max() < 1e-3 * scale[1]  # the temperature rise, all along
    assert difference[:, 2].max() < 0.01 * scale[2]  # the current, with its transient
    after = int(round(0.1 / plant.timestep))
    assert difference[after:, 2].max() < 1e-3 * scale[2]


@pytest.mark.parametrize("limit", [None, LIMIT])
@pytest.mark.parametrize("current_update", ["euler", "exact"])
def test_c_and_python_are_bit_identical_with_heating(c_available, current_update, limit):
    runs, acts = {}, {}
    for code in ("c", "python"):
        with Plant.make(object="hard", thermal=HEAT, current_limit=limit, motor_code=code,
                        current_update=current_update) as plant:
            assert plant.motor_code == code
            runs[code] = record(plant, voltage=_profile, duration=1.0)
            acts[code] = plant.data.act.copy()
    assert acts["c"][0] > 1.0, "the winding heated"
    for field in ("current", "jaw_position", "jaw_velocity", "contact_force"):
        assert np.array_equal(getattr(runs["c"], field), getattr(runs["python"], field)), field
    assert np.array_equal(acts["c"], acts["python"])


# --- off by default, the model, the plant file ------------------------------------------------
def test_off_by_default_and_the_model_of_each():
    for motor in ("callback", "native"):
        with Plant.make(object="nominal", motor=motor) as plant:
            m, a = plant.model, plant.model.actuator("gripper/motor").id
            assert (m.na, m.actuator_actlimited[a], m.actuator_forcelimited[a]) == (1, 0, 0)
            assert not m.actuator_biasprm[a].any()
            assert plant.winding_resistance == TABLE_I.resistance
            with pytest.raises(ValueError, match="motor heating is off"):
                _ = plant.winding_temperature
    limited = load_model(SceneConfig.make(current_limit=LIMIT))
    assert limited.actuator_actlimited[0] and list(limited.actuator_actrange[0]) == [-3.0, 3.0]
    native_limited = load_model(SceneConfig.make(motor="native", current_limit=LIMIT))
    assert list(native_limited.actuator_forcerange[0]) == pytest.approx([-0.3, 0.3])
    for motor in ("callback", "native"):
        heated = load_model(SceneConfig.make(motor=motor, thermal=HEAT))
        assert heated.na == 2 and current_address(heated, 0) == 1
    with pytest.raises(ValueError, match="motor='native': current_limit with thermal"):
        SceneConfig.make(motor="native", current_limit=LIMIT, thermal=HEAT)
    with pytest.raises(TypeError, match="thermal must be a ThermalParams"):
        SceneConfig.make(thermal=2.0)


@pytest.mark.parametrize(("kwargs", "message"), [
    (dict(current=0.0), "CurrentLimit.current must be finite and > 0"),
    (dict(thermal_resistance=-1.0, thermal_capacitance=1.0),
     "ThermalParams.thermal_resistance must be finite and > 0"),
    (dict(thermal_resistance=1.0, thermal_capacitance=1.0, temperature_coefficient=-0.1),
     "temperature_coefficient must be finite and >= 0"),
    (dict(thermal_resistance=1.0, thermal_capacitance=1.0, ambient_temperature=-300.0),
     "ambient_temperature must be finite and above absolute zero"),
])
def test_parameters_are_validated(kwargs, message):
    kind = CurrentLimit if "current" in kwargs else ThermalParams
    with pytest.raises(ValueError, match=message):
        kind(**kwargs)


PLANT = """
[motor]
resistance = "2 ohm"
inductance = "30 mH"
torque_constant = "0.1 N*m/A"
back_emf_constant = "0.1 V*s/rad"
viscous_friction = "0.2 N*m*s/rad"
rotor_inertia = "2e-5 kg*m^2"
[motor.thermal]
thermal_resistance = "2 K/W"
thermal_capacitance = "0.5 J/K"
temperature_coefficient = "0.393 %/K"
reference_temperature = "20 °C"
ambient_temperature = "25 degC"
[drive]
lead = "50 mm"
supply_voltage = "24 V"
current_limit = "3000 mA"
"""


def test_the_plant_file_reads_both(tmp_path):
    path = tmp_path / "hot.toml"
    path.write_text(PLANT)
    spec = load_plant(path)
    assert spec.current_limit == CurrentLimit(3.0) and spec.thermal == HEAT
    assert spec.scene_options()["thermal"] == HEAT
    assert set(PlantSpec().scene_options()) == {"motor_params", "drive", "sim", "screw"}
    with Plant.make(object="nominal", **spec.scene_options()) as plant:
        assert plant.model.na == 2 and plant.winding_temperature == 25.0
    path.write_text(PLANT.replace('ambient_temperature = "25 degC"\n', ""))
    assert load_plant(path).thermal.ambient_temperature == 20.0  # left out: T0


@pytest.mark.parametrize(("edit", "key", "message"), [
    (("thermal_resistance =", "thermal_resistanse ="), "motor.thermal.thermal_resistanse",
     "did you mean 'motor.thermal.thermal_resistance'?"),
    (("[motor.thermal]", "[motor.thermall]"), "motor.thermall", "did you mean 'motor.thermal'?"),
    (('"2 K/W"', '"2 K/J"'), "motor.thermal.thermal_resistance",
     "unknown unit 'K/J': expected one of K/W"),
    (('"20 °C"', '"-300 °C"'), "motor.thermal.reference_temperature", "must be > -273.15"),
    (('"0.393 %/K"', '"-1 %/K"'), "motor.thermal.temperature_coefficient", "must be >= 0"),
    (('thermal_capacitance = "0.5 J/K"\n', ""), "motor.thermal.thermal_capacitance",
     "missing: [motor.thermal] needs thermal_resistance, thermal_capacitance"),
    (('"3000 mA"', '"3 V"'), "drive.current_limit", "unknown unit 'V': expected one of A, mA"),
    (('"3000 mA"', '"0 A"'), "drive.current_limit", "must be > 0"),
])
def test_plant_file_errors_are_one_line(tmp_path, edit, key, message):
    path = tmp_path / "bad.toml"
    path.write_text(PLANT.replace(*edit))
    with pytest.raises(ValueError) as error:
        load_plant(path)
    text = str(error.value)
    assert "\n" not in text and str(path) in text and key in text and message in text, text


def test_the_job_and_the_command_line_refuse_the_native_limit_with_heating(tmp_path):
    from pso_mujoco.cli import UsageError, _job_config, parse
    from pso_mujoco.job import JobConfig

    path = tmp_path / "hot.toml"
    path.write_text(PLANT)
    JobConfig(plant=load_plant(path))  # the callback motor, online: fine
    for options in (dict(motor="native"), dict(mode="batch")):
        with pytest.raises(ValueError, match="current limit with motor heating"):
            JobConfig(plant=load_plant(path), **options)
    for argv in (["--motor", "native"], ["--mode", "batch"]):  # JobConfig's one check
        with pytest.raises(UsageError, match=f"^argument {argv[0]}: .*current limit with"):
            _job_config(parse(["--plant", str(path), *argv]))
    path.write_text(PLANT.replace('current_limit = "3000 mA"\n', ""))
    JobConfig(plant=load_plant(path), mode="batch")  # heating alone runs on the dcmotor


def test_a_recovery_reset_keeps_the_winding_hot_and_reset_cools_it():
    """reset_open (the recovery from a non-finite state) opens the jaw and zeroes the
    current but cannot cool the copper; reset (a new run) starts it at T_amb again."""
    with Plant.make(object="nominal", thermal=HEAT, current_limit=LIMIT) as plant:
        _hold_rotor(plant)
        _run(plant, 24.0, 0.5)
        hot = plant.winding_temperature
        assert hot > HEAT.ambient_temperature + 10.0
        plant.reset_open()
        assert plant.winding_temperature == hot and plant.current == 0.0
        assert plant.jaw_position == 0.0
        plant.reset()
        assert plant.winding_temperature == HEAT.ambient_temperature


# --- issue 23, item 5: a stall that burns the winding is said, in one line ----------------
def test_stall_heating_settles_where_the_closed_forms_say():
    """At a voltage stall θ/R_th = V²/R(T): α R0 θ² + R0 (1 + α (T_amb − T0)) θ − R_th V² = 0;
    current-limited all the way, θ = I² R(T_amb)/(1/R_th − I² R0 α) (constant_current_rise's
    θ_ss)."""
    from pso_mujoco.model.params import DEFAULT_DRIVE, CurrentLimit, stall_heating

    heat = ThermalParams(thermal_resistance=5.0, thermal_capacitance=20.0,
                         ambient_temperature=30.0)
    r0, alpha, volts = TABLE_I.resistance, heat.temperature_coefficient, 24.0
    a, b, c = alpha * r0, r0 * (1 + alpha * 5.0), heat.thermal_resistance * volts**2
    expected = (-b + math.sqrt(b * b + 4 * a * c)) / (2 * a)
    start, gain, rise = stall_heating(heat, TABLE_I, DEFAULT_DRIVE)
    assert rise == pytest.approx(expected, rel=1e-12)
    assert start == pytest.approx(volts / heat.resistance(TABLE_I, 30.0), rel=1e-12)
    assert gain == pytest.approx(start**2 * r0 * alpha * 5.0, rel=1e-12)
    cool = ThermalParams(thermal_resistance=0.5, thermal_capacitance=20.0)
    _, _, rise = stall_heating(cool, TABLE_I, DEFAULT_DRIVE, CurrentLimit(3.0))
    assert rise == pytest.approx(9.0 * r0 / (1 / 0.5 - 9.0 * r0 * alpha), rel=1e-12)
    assert rise == pytest.approx(cool.constant_current_rise(TABLE_I, 3.0, 1e6), rel=1e-9)


def test_a_stall_that_runs_away_or_passes_the_insulation_class_is_one_warning_line():
    from pso_mujoco.model.params import DEFAULT_DRIVE, CurrentLimit, stall_heating_warning

    hot = ThermalParams(thermal_resistance=5.0, thermal_capacitance=20.0)
    with pytest.warns(RuntimeWarning) as caught:
        SceneConfig.make(object="nominal", thermal=hot)
    (warning,) = caught
    text = str(warning.message)
    assert "\n" not in text
    assert "I²·R0·α·R_th = 5.66 >= 1 at the stall current 12 A" in text
    assert "+491 K (516.3 °C), past the 155 °C" in text
    # just past the runaway loop gain: both are said, with their numbers
    mild = ThermalParams(thermal_resistance=0.9, thermal_capacitance=20.0)
    text = stall_heating_warning(mild, TABLE_I, DEFAULT_DRIVE)
    assert "I²·R0·α·R_th = 1.02 >= 1" in text and "+159 K (184.4 °C)" in text
    # below both (R_th 0.5 K/W: loop gain 0.57, +103 K): nothing
    assert stall_heating_warning(ThermalParams(thermal_resistance=0.5, thermal_capacitance=20.0),
                                 TABLE_I, DEFAULT_DRIVE) is None
    cool = stall_heating_warning(ThermalParams(thermal_resistance=0.2, thermal_capacitance=20.0),
                                 TABLE_I, DEFAULT_DRIVE, CurrentLimit(3.0))
    assert cool is None
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        SceneConfig.make(object="nominal", thermal=ThermalParams(thermal_resistance=0.2,
                                                                 thermal_capacitance=20.0),
                         current_limit=3.0)
