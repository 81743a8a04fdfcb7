/* The PMDC motor's electrical dynamics as a MuJoCo mjcb_act_dyn callback, in C.
 *
 * The C twin of pso_mujoco/model/motor.py (the readable reference); the tests hold the
 * two to bit-identical trajectories. For a motor actuator (dyntype="user", activation
 * = armature current i) it returns
 *
 *     euler:  di/dt = (V - R i - Kb w) / L
 *     exact:  (i_exact(t+h) - i) / h,  i_exact(t+h) = s + (i - s) e^(-h R/L),
 *             s = (V - Kb w) / R                   (V and w held over the step)
 *
 * with the operations in the order motor.py performs them. R, L, Kb and the owner
 * marks live in the actuator's dynprm (slot numbers come from pso_mujoco.model.native
 * as -D definitions, so Python is their one source of truth):
 *
 *     dynprm[0..2]          R (ohm), L (H), Kb (V s/rad)          written by scene.py
 *     dynprm[PSO_SLOT_TAG]  PSO_MOTOR_TAG: "a pso_mujoco motor"   written by scene.py
 *     dynprm[PSO_SLOT_MODE] 0: not owned, 1: euler, 2: exact      written on install,
 *     dynprm[PSO_SLOT_STEP] h (s), read once on install           cleared on removal
 *     dynprm[PSO_SLOT_DECAY] e^(-h R/L), exact only, from Python's math.exp
 *
 * Motor heating (off by default; docs/physics.md, "Motor drive realism"): the actuator then has two
 * activations, act[adr] = the winding's temperature rise theta above ambient (K) and
 * act[adr+1] = i (MuJoCo's force reads the last one), and MuJoCo ignores the return value:
 * the callback writes both act_dot itself (MuJoCo's engine_forward.c, user dynamics with
 * actnum > 1). With R(T) = R0 (1 + alpha (theta + T_amb - T0)) it writes
 *
 *     d theta/dt = (R(T) i^2 - theta / R_th) / C_th          (as MuJoCo's dcmotor thermal)
 *     di/dt      = euler or exact above, with R(T) for R      (exact: e^(-h R(T)/L) each call)
 *
 * and, with a current limit I_max > 0, clamps di/dt so that MuJoCo's Euler update
 * i + h di/dt lands within +-I_max, to the last bit (without heating the limit is
 * MuJoCo's own actrange clamp). Its parameters live in biasprm (MuJoCo reads no biasprm
 * with biastype "none"):
 *
 *     biasprm[PSO_BIAS_THERMAL + 0..4]  R_th (K/W), C_th (J/K), alpha (1/K), T0, T_amb (C)
 *     biasprm[PSO_BIAS_CURRENT_LIMIT]   I_max (A), 0: none                  written by scene.py
 *
 * Any other actuator goes to the previously installed C callback, or gets 0.
 *
 * Reentrant: mujoco.rollout and mujoco.batch call this from several threads at once.
 * It keeps no simulation state: everything comes from the const model and data. The
 * one static, the previous callback, is configuration: pso_mujoco writes it only while
 * this callback is not installed (C99 has no portable atomics; none are needed then).
 */

#include <math.h>

#include <mujoco/mujoco.h>

#if !defined(PSO_MOTOR_TAG) || !defined(PSO_SLOT_TAG) || !defined(PSO_SLOT_MODE) || \
    !defined(PSO_SLOT_STEP) || !defined(PSO_SLOT_DECAY) || !defined(PSO_BIAS_THERMAL) || \
    !defined(PSO_BIAS_CURRENT_LIMIT)
#error "build through pso_mujoco.model.native.build, which defines the dynprm slots"
#endif

#define PSO_MODE_EULER 1.0
#define PSO_MODE_EXACT 2.0

#if defined(_WIN32)
#define PSO_EXPORT __declspec(dllexport)
#else
#define PSO_EXPORT __attribute__((visibility("default")))
#endif

static mjfAct pso_previous = 0;

PSO_EXPORT void pso_motor_set_previous(mjfAct previous) { pso_previous = previous; }

/* The slope within +-limit after MuJoCo's Euler update current + rate h (mj_nextActivation),
 * to the last bit: the clamped slope, stepped down (up) an ulp while the update overshoots. */
static mjtNum limited_rate(mjtNum current, mjtNum rate, mjtNum limit, mjtNum h) {
  if (current + rate * h > limit) {
    rate = (limit - current) / h;
    while (current + rate * h > limit) {
      rate = nextafter(rate, -INFINITY);
    }
  } else if (current + rate * h < -limit) {
    rate = (-limit - current) / h;
    while (current + rate * h < -limit) {
      rate = nextafter(rate, INFINITY);
    }
  }
  return rate;
}

/* Motor heating: writes act_dot of both activations (temperature rise, current). */
static void thermal_rates(const mjModel* m, const mjData* d, int id, const mjtNum* prm,
                          mjtNum mode) {
  const mjtNum* bias = m->actuator_biasprm + (size_t)id * mjNBIAS;
  const mjtNum r_th = bias[PSO_BIAS_THERMAL], c_th = bias[PSO_BIAS_THERMAL + 1];
  const mjtNum alpha = bias[PSO_BIAS_THERMAL + 2], t0 = bias[PSO_BIAS_THERMAL + 3];
  const mjtNum t_amb = bias[PSO_BIAS_THERMAL + 4], limit = bias[PSO_BIAS_CURRENT_LIMIT];
  const int adr = m->actuator_actadr[id];
  const mjtNum inductance = prm[1], back_emf = prm[2];
  const mjtNum rise = d->act[adr], current = d->act[adr + 1];
  const mjtNum resistance = prm[0] * (1 + alpha * (rise + t_amb - t0));
  const mjtNum voltage = d->ctrl[id];
  const mjtNum speed = d->actuator_velocity[m->actuator_outadr[id]];
  mjtNum rate;
  d->act_dot[adr] = (resistance * current * current - rise / r_th) / c_th;
  if (mode == PSO_MODE_EULER) {
    rate = (voltage - resistance * current - back_emf * speed) / inductance;
  } else {
    const mjtNum h = prm[PSO_SLOT_STEP];
    const mjtNum steady = (voltage - back_emf * speed) / resistance;
    const mjtNum decay = exp(-h * resistance / inductance);
    rate = (steady + (current - steady) * decay - current) / h;
  }
  if (limit > 0) {
    rate = limited_rate(current, rate, limit, m->opt.timestep);
  }
  d->act_dot[adr + 1] = rate;
}

PSO_EXPORT mjtNum pso_motor_act_dyn(const mjModel* m, const mjData* d, int id) {
  const mjtNum* prm = m->actuator_dynprm + (size_t)id * mjNDYN;
  if (m->actuator_dyntype[id] == mjDYN_USER && prm[PSO_SLOT_TAG] == PSO_MOTOR_TAG) {
    const mjtNum mode = prm[PSO_SLOT_MODE];
    if ((mode == PSO_MODE_EULER || mode == PSO_MODE_EXACT) && m->actuator_actnum[id] == 2) {
      thermal_rates(m, d, id, prm, mode);
      return 0;  /* ignored by MuJoCo for actnum > 1: act_dot is written */
    }
    if (mode == PSO_MODE_EULER || mode == PSO_MODE_EXACT) {
      const mjtNum resistance = prm[0], inductance = prm[1], back_emf = prm[2];
      const mjtNum voltage = d->ctrl[id];
      const mjtNum current = d->act[m->actuator_actadr[id]];
      const mjtNum speed = d->actuator_velocity[m->actuator_outadr[id]];
      if (mode == PSO_MODE_EULER) {
        return (voltage - resistance * current - back_emf * speed) / inductance;
      } else {
        const mjtNum h = prm[PSO_SLOT_STEP], decay = prm[PSO_SLOT_DECAY];
        const mjtNum steady = (voltage - back_emf * speed) / resistance;
        return (steady + (current - steady) * decay - current) / h;
      }
    }
  }
  if (pso_previous) {
    return pso_previous(m, d, id);
  }
  return 0;
}
