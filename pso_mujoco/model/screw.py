"""The lead screw's dry friction: Coulomb and load-dependent, with stiction, as callbacks.

The readable reference (:mod:`pso_mujoco.model.native.screw` is its C twin, bit for bit).
The scene builder (:func:`pso_mujoco.model.scene.build_spec`) gives a screw with thread
friction (:attr:`~pso_mujoco.model.params.ScrewParams.thread_friction`) two elements:

* the *screw actuator* ``screw_friction`` on the nut's joint (the carriage's, without
  backlash), gear 1: ``biastype="user"``, so its force, the thread's friction f (N), comes
  from ``mjcb_act_bias``; ``biasprm`` carries :data:`SCREW_TAG` and (F_c, c_f, c_b);
  its one activation (``dyntype="integrator"``, no control) holds the thread's axial load
  W (N) of the step before;
* the *load sensor* ``screw_load``, a user sensor at the acceleration stage on that
  actuator: ``mjcb_sensor`` writes W = −(constraint force on the nut's DOF) from this step's
  solve (the jaw's contacts and end stops, or the backlash coupling), and sets the
  activation's rate so that the step's integration stores it: the load lives in the
  integration state (``mj_getState``/``mj_setState`` carry it, ``mj_forward`` changes
  nothing), one step late. Then, this step's W known, it replaces the friction the bias
  computed from the step before's W by the one this W gives (the screw actuator's force,
  ``qfrc_actuator``, ``qfrc_smooth`` and ``qacc`` on the DOF), before the integrator reads
  them: a stuck nut stays stuck to the last bit while its load changes (issue 23; without
  it the nut crept −h²·ΔW/M̃, 0.45 µm as the gel relaxed 3.6 N).

**The friction law.** With c_f = 1/η_f − 1 and c_b = 1 − η_b, a thread under the axial
load W can take a friction force anywhere in

    [c − a, c + a],   c = (c_b − c_f)·W/2,   a = F_c + (c_b + c_f)·|W|/2,

that is −(F_c + c_f·W) ... F_c + c_b·W for W > 0: c_f·W against the motor advancing the
load, c_b·W against the load back-driving the motor. The callback computes the force that
stops the nut's DOF in this step, f_stick = −M̃·v/h − F (F: every other force on the DOF:
the actuators before it, the motor, passive forces, applied forces, and −W for the
constraint force, as last step), M̃ = M + h·D the Euler integrator's effective mass, and
returns it clamped to the interval: it sticks (v = 0 exactly, to rounding, when the load
has not changed) or it slides with the friction at the bound that opposes the motion. The
carriage's inertia does not load the thread (without backlash; with backlash the coupling
force includes it). docs/physics.md, "Lead-screw friction and backlash", gives the closed forms the
tests check.

**Order.** MuJoCo computes actuator forces in index order, so the motor's (an earlier
actuator) is known when the screw's bias is asked for; the scene adds the screw actuator
after the motor. The effective mass is exact for the Euler integrator (the default); the
implicit ones use M − h·∂f/∂v, in which the motor's own derivative may add a term: the
stuck velocity then decays over a few steps instead of in one.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator

import mujoco

from pso_mujoco.model import callbacks

__all__ = ["SCREW_TAG", "SLOT_BACK", "SLOT_COULOMB", "SLOT_FORWARD", "SLOT_TAG",
           "screw_actuators", "screw_callback", "screw_sensors"]

#: biasprm value that marks a pso_mujoco screw actuator ("PSOs" as an integer; exact).
SCREW_TAG = float(int.from_bytes(b"PSOs", "big"))
#: biasprm slots of the screw actuator. 0..2 stay 0: MuJoCo's compiler reads biasprm[2] of
#: an actuator whose gain equals −biasprm[1] (here 0 = −0) as a position servo's damping
#: ratio and rewrites it.
SLOT_TAG, SLOT_COULOMB, SLOT_FORWARD, SLOT_BACK = 3, 4, 5, 6

_JOINT_TRANSMISSIONS = (int(mujoco.mjtTrn.mjTRN_JOINT), int(mujoco.mjtTrn.mjTRN_JOINTINPARENT))


def screw_actuators(model: mujoco.MjModel) -> list[int]:
    """Ids of the model's screw actuators: user bias, :data:`SCREW_TAG`, a joint transmission."""
    return [i for i in range(model.nu)
            if int(model.actuator_biastype[i]) == mujoco.mjtBias.mjBIAS_USER
            and model.actuator_biasprm[i, SLOT_TAG] == SCREW_TAG
            and int(model.actuator_trntype[i]) in _JOINT_TRANSMISSIONS
            and model.actuator_actnum[i] == 1]


def screw_sensors(model: mujoco.MjModel) -> list[tuple[int, int]]:
    """(sensor, actuator) of the load sensors: user sensors at the acceleration stage on a
    screw actuator."""
    screws = set(screw_actuators(model))
    return [(i, int(model.sensor_objid[i])) for i in range(model.nsensor)
            if int(model.sensor_type[i]) == mujoco.mjtSensor.mjSENS_USER
            and int(model.sensor_needstage[i]) == mujoco.mjtStage.mjSTAGE_ACC
            and int(model.sensor_objtype[i]) == mujoco.mjtObj.mjOBJ_ACTUATOR
            and int(model.sensor_objid[i]) in screws]


def _joint_damping(m: mujoco.MjModel, joint: int, dof: int) -> float:
    """N·s/m on the DOF, as the Euler integrator takes it implicitly: the joint's damping
    and every joint-transmission actuator's on it, times its gear squared."""
    damping = m.dof_damping[dof]
    for k in range(m.nu):
        if int(m.actuator_trntype[k]) in _JOINT_TRANSMISSIONS and m.actuator_trnid[k, 0] == joint:
            gear = m.actuator_gear[k, 0]
            damping = damping + m.actuator_damping[k] * (gear * gear)
    return float(damping)


def _bias_handler(m: mujoco.MjModel, actuator: int):
    joint = int(m.actuator_trnid[actuator, 0])
    dof = int(m.jnt_dofadr[joint])
    diagonal = int(m.M_rowadr[dof] + m.M_rownnz[dof] - 1)
    act = int(m.actuator_actadr[actuator])
    h = float(m.opt.timestep)
    coulomb, forward, back = (float(m.actuator_biasprm[actuator, slot])
                              for slot in (SLOT_COULOMB, SLOT_FORWARD, SLOT_BACK))
    damping = _joint_damping(m, joint, dof)
    outputs = [(int(m.actuator_outadr[k]) + j) for k in range(actuator)
               for j in range(int(m.actuator_outnum[k]))]

    def friction(_m: mujoco.MjModel, d: mujoco.MjData, _i: int,
                 load: float | None = None) -> float:
        """The friction under ``load`` (N; default: the stored W of the step before)."""
        inertia = d.M[diagonal] + h * damping
        drive = 0.0
        for out in outputs:  # the forces of the actuators before this one, on the DOF
            adr = int(d.moment_rowadr[out])
            for j in range(int(d.moment_rownnz[out])):
                if d.moment_colind[adr + j] == dof:
                    drive = drive + d.actuator_moment[adr + j] * d.actuator_force[out]
        if load is None:
            load = d.act[act]
        other = drive + d.qfrc_passive[dof] - d.qfrc_bias[dof] + d.qfrc_applied[dof] - load
        stick = -inertia * d.qvel[dof] / h - other
        centre = 0.5 * (back - forward) * load
        capacity = coulomb + 0.5 * (back + forward) * abs(load)
        low, high = centre - capacity, centre + capacity
        return float(low if stick < low else high if stick > high else stick)

    return friction


def _sensor_handler(m: mujoco.MjModel):
    entries = [(int(m.sensor_adr[sensor]), int(m.actuator_actadr[actuator]),
                int(m.jnt_dofadr[m.actuator_trnid[actuator, 0]]), actuator,
                _bias_handler(m, actuator),
                int(m.M_rowadr[m.jnt_dofadr[m.actuator_trnid[actuator, 0]]]
                    + m.M_rownnz[m.jnt_dofadr[m.actuator_trnid[actuator, 0]]] - 1))
               for sensor, actuator in screw_sensors(m)]
    h = float(m.opt.timestep)
    stage = int(mujoco.mjtStage.mjSTAGE_ACC)

    def load_sensor(_m: mujoco.MjModel, d: mujoco.MjData, at: int) -> None:
        if int(at) != stage:
            return
        for adr, act, dof, actuator, friction, diagonal in entries:
            load = -d.qfrc_constraint[dof]
            d.sensordata[adr] = load
            d.act_dot[act] = (load - d.act[act]) / h
            correction = friction(_m, d, actuator, load) - d.actuator_force[actuator]
            d.actuator_force[actuator] += correction
            d.qfrc_actuator[dof] += correction
            d.qfrc_smooth[dof] += correction
            d.qacc[dof] += correction / d.M[diagonal]

    return load_sensor


@contextlib.contextmanager
def screw_callback(model: mujoco.MjModel) -> Iterator[list[int]]:
    """Install the Python screw friction for ``model``'s screw actuators; yields their ids.

    ``mjcb_act_bias`` for the screw actuators and ``mjcb_sensor`` for the model, through
    :mod:`pso_mujoco.model.callbacks` (anything else goes to the callback installed before).
    """
    ids = screw_actuators(model)
    if ids and not screw_sensors(model):
        raise ValueError("the model's screw actuators have no load sensor (a user sensor at "
                         "the acceleration stage on the actuator): build it with "
                         "pso_mujoco.model.scene")
    with contextlib.ExitStack() as stack:
        for actuator in ids:
            stack.enter_context(callbacks.act_bias_owner(model, actuator,
                                                         _bias_handler(model, actuator)))
        if ids:
            stack.enter_context(callbacks.sensor_owner(model, _sensor_handler(model)))
        yield ids
