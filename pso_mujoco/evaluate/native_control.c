/* The hybrid force controller and the grip cycle inside the physics step: mjcb_control in C.
 *
 * A thin shim over the firmware core (pso_mujoco/firmware/pso_fw.c, the one definition of
 * the controller, the Impedance law and the grip cycle, also built for microcontrollers):
 * this file samples the sensors from mjData, calls the core's tick, writes the voltage and
 * keeps the simulation's own bookkeeping:
 *
 *   pso_mujoco/evaluate/online.py InStepControl._control (sample-and-hold, the trace row)
 *   pso_mujoco/evaluate/batch.py  BatchEvaluator._run (the swarm's supervisor and sampling)
 *
 * The core is the twin of the Python reference (controller.py, impedance.py, cycle.py), operation for
 * operation; the tests hold the two to bit-identical ticks, cycle metrics and trajectories.
 *
 * Everything one simulation needs lives in its mjData's userdata, as the doubles of
 * pso_state below, the core's pso_fw_state inside it (pso_mujoco/evaluate/native_control.py
 * reads the field names from this file and pso_fw.h, expanding the nested structs): the
 * layout, the core's configuration (constants computed in Python, math.exp included, and
 * written once), the particle's (m, b, k), the controller's, the law's and the cycle's
 * state, the trace's buffer and the swarm's bookkeeping.
 * Reentrant: no global state but the chained callback (configuration, written only while
 * this callback is not installed), so mujoco.rollout and mujoco.batch may step many
 * simulations at once on several threads with this controller inside the step.
 *
 * A simulation is owned while userdata[0] holds PSO_CONTROL_TAG (written by Python, for
 * exactly an evaluator's with block or a swarm's call); any other mjData goes to the C
 * callback installed before, or nothing happens. mj_resetData zeroes userdata, and with it
 * the tag: the controller then does nothing, and Python sees it (native_control.py).
 *
 * Two modes, by the state's `mode`:
 *
 *   1 online: every `ratio` physics steps, sample the load cell and the encoder from
 *     d->sensordata as the callback sees them (the encoder current, the load cell the
 *     previous step's: the force of the step that ends now, docs/physics.md "Sensors"), run one
 *     tick in the scalar runner's order, write d->ctrl; hold between.
 *   2 swarm: the vectorised runner's order (its nan-propagating maxima and its stop code)
 *     and batch mode's sampling, where both readings are those after the previous
 *     physics step: the encoder is the one this callback saw one step before. The
 *     supervisor of BatchEvaluator._run runs here: a MuJoCo warning seen at every
 *     `check`-th tick stops the cycle; a finished cycle freezes (its metrics, end tick,
 *     finite state and warnings as at that tick) and the controller stops; at max_ticks
 *     an unfinished cycle freezes as it stands.
 *
 * Build with -ffp-contract=off (build.py does): no fused multiply-adds, so every
 * operation rounds as Python's does.
 */

#include <math.h>
#include <stdint.h>
#include <stddef.h>

#include <mujoco/mujoco.h>

#include "pso_fw.h"

#if !defined(PSO_CONTROL_TAG)
#error "build through pso_mujoco.evaluate.native_control, which defines the owner tag"
#endif

#if defined(_WIN32)
#define PSO_EXPORT __declspec(dllexport)
#else
#define PSO_EXPORT __attribute__((visibility("default")))
#endif

/* Modes. */
#define PSO_MODE_ONLINE 1.0
#define PSO_MODE_SWARM 2.0
#define PSO_TRACE_FIELDS 9

/* BEGIN STATE (doubles, and the core's pso_fw_state: native_control.py parses this block) */
typedef struct {
  double tag;               /* PSO_CONTROL_TAG while owned */
  double mode;              /* PSO_MODE_ONLINE or PSO_MODE_SWARM */
  double ratio;             /* physics steps per control tick */
  double countdown;         /* steps to the next tick */
  double force_adr;         /* sensordata address of the load cell */
  double angle_adr;         /* sensordata address of the encoder */
  double motor;             /* ctrl index of the motor */
  double current_adr;       /* act address of the motor current (trace) */
  double travel_adr;        /* qpos address of the jaw travel (trace) */
  pso_fw_state fw;          /* the core: configuration, particle, controller, law, cycle */
  double trace_lo;          /* trace: the rows' address, low and high 32 bits */
  double trace_hi;
  double trace_capacity;    /* rows; 0: no trace */
  double trace_size;
  double trace_start;       /* swarm: s, the start time (t = start + tick * period) */
  double tick;              /* control ticks so far (swarm: of this cycle) */
  double max_ticks;
  double check;             /* ticks between the supervisor's looks at the warnings */
  double angle_prev;        /* the encoder as the previous callback saw it */
  double warnings_prev;     /* MuJoCo's warning count as the previous callback saw it */
  double warnings_before;   /* the count the cycle started with */
  double frozen;            /* 1: the cycle ended, its results are final */
  double end_tick;
  double end_finite;        /* the state was finite at the end */
  double end_warned;        /* MuJoCo warned during the cycle */
  double unfinished;        /* 1: frozen at max_ticks */
  double errored;           /* 1: stopped by a warning */
} pso_state;
/* END STATE */

static mjfGeneric pso_previous = 0;

PSO_EXPORT void pso_control_set_previous(mjfGeneric previous) { pso_previous = previous; }

PSO_EXPORT int pso_control_state_size(void) { return (int)(sizeof(pso_state) / sizeof(double)); }

/* The core's state inside a simulation's block: its offset in doubles. */
PSO_EXPORT int pso_control_core_offset(void) {
  return (int)(offsetof(pso_state, fw) / sizeof(double));
}

static double runner_tick(pso_state* s, double force, double angle, int vector) {
  pso_fw_input in;
  in.force = force;
  in.angle = angle;
  in.tick = (uint32_t)(int64_t)s->tick;
  return pso_fw_tick_order(&s->fw, &in, vector ? PSO_FW_ORDER_VECTOR : PSO_FW_ORDER_SCALAR)
      .voltage;
}

/* Exported for the tests: one tick on a state block, with no physics. */
PSO_EXPORT double pso_control_tick(double* state, double force, double angle, int vector) {
  pso_state* s = (pso_state*)state;
  const double voltage = runner_tick(s, force, angle, vector);
  s->tick += 1.0;
  return voltage;
}

static void trace_row(pso_state* s, double t, double force, double voltage, double angle,
                      double current, double travel) {
  double* row;
  if (!(s->trace_size < s->trace_capacity)) {
    return;
  }
  row = (double*)(uintptr_t)((uint64_t)s->trace_lo | ((uint64_t)s->trace_hi << 32));
  row += (size_t)s->trace_size * PSO_TRACE_FIELDS;
  row[0] = t;
  row[1] = force;
  row[2] = s->fw.command;
  row[3] = voltage;
  row[4] = angle;
  row[5] = s->fw.in_band;
  row[6] = s->fw.phase;
  row[7] = current;
  row[8] = travel;
  s->trace_size += 1.0;
}

/* InStepControl._control: sample-and-hold at the control period. */
static void online_step(mjData* d, pso_state* s) {
  double force, angle, voltage;
  if (s->countdown != 0.0) {
    s->countdown -= 1.0;
    return;
  }
  s->countdown = s->ratio - 1.0;
  force = d->sensordata[(size_t)s->force_adr];
  angle = d->sensordata[(size_t)s->angle_adr];
  voltage = runner_tick(s, force, angle, 0);
  s->tick += 1.0;
  d->ctrl[(size_t)s->motor] = voltage;
  if (s->trace_capacity > 0.0) {
    trace_row(s, d->time, force, voltage, angle, d->act[(size_t)s->current_adr],
              d->qpos[(size_t)s->travel_adr]);
  }
}

static double warning_count(const mjData* d) {
  double total = 0.0;
  int i;
  for (i = 0; i < mjNWARNING; i++) {
    total += (double)d->warning[i].number;
  }
  return total;
}

static int all_finite(const mjtNum* x, size_t n) {
  size_t i;
  for (i = 0; i < n; i++) {
    if (!isfinite(x[i])) {
      return 0;
    }
  }
  return 1;
}

/* The mjSTATE_INTEGRATION vector is finite (userdata aside: batch mode has none). */
static int state_finite(const mjModel* m, const mjData* d) {
  return isfinite(d->time) && all_finite(d->qpos, (size_t)m->nq) &&
         all_finite(d->qvel, (size_t)m->nv) && all_finite(d->act, (size_t)m->na) &&
         all_finite(d->history, (size_t)m->nhistory) &&
         all_finite(d->plastic, (size_t)m->nplastic) &&
         all_finite(d->qacc_warmstart, (size_t)m->nv) && all_finite(d->ctrl, (size_t)m->nu) &&
         all_finite(d->qfrc_applied, (size_t)m->nv) &&
         all_finite(d->xfrc_applied, (size_t)m->nbody * 6) &&
         all_finite(d->mocap_pos, (size_t)m->nmocap * 3) &&
         all_finite(d->mocap_quat, (size_t)m->nmocap * 4) &&
         all_finite(d->plugin_state, (size_t)m->npluginstate);
}

static void freeze(const mjModel* m, const mjData* d, pso_state* s, double end_tick) {
  s->frozen = 1.0;
  s->end_tick = end_tick;
  s->end_finite = state_finite(m, d) ? 1.0 : 0.0;
  s->end_warned = s->warnings_prev > s->warnings_before ? 1.0 : 0.0;
}

/* BatchEvaluator._run for one simulation, inside its steps. */
static void swarm_step(const mjModel* m, mjData* d, pso_state* s) {
  double encoder, warnings, index, force, angle, voltage;
  if (s->frozen != 0.0) {
    return;
  }
  encoder = d->sensordata[(size_t)s->angle_adr];
  warnings = warning_count(d);
  if (s->countdown != 0.0) {
    s->countdown -= 1.0;
    s->angle_prev = encoder;
    s->warnings_prev = warnings;
    return;
  }
  index = s->tick;
  if (index >= s->max_ticks) { /* out of ticks: measured as it stands */
    s->unfinished = 1.0;
    freeze(m, d, s, index);
    return;
  }
  force = d->sensordata[(size_t)s->force_adr];
  angle = s->angle_prev; /* as after the previous physics step */
  voltage = runner_tick(s, force, angle, 1);
  if (s->trace_capacity > 0.0) {
    trace_row(s, s->trace_start + index * s->fw.config.period, force, voltage, angle, NAN, NAN);
  }
  if ((int64_t)index % (int64_t)s->check == 0 && s->warnings_prev > s->warnings_before) {
    s->errored = 1.0; /* the supervisor: a simulation that warned stops */
  }
  d->ctrl[(size_t)s->motor] = voltage; /* as the loop writes it, stepped on or not */
  if (s->fw.phase == PSO_FW_DONE || s->errored != 0.0) {
    freeze(m, d, s, index); /* the rest of the call steps on with the drive as it is */
    return;
  }
  s->tick = index + 1.0;
  s->countdown = s->ratio - 1.0;
  s->angle_prev = encoder;
  s->warnings_prev = warnings;
}

PSO_EXPORT void pso_control(const mjModel* m, mjData* d) {
  if ((size_t)m->nuserdata >= sizeof(pso_state) / sizeof(double) &&
      d->userdata[0] == PSO_CONTROL_TAG) {
    pso_state* s = (pso_state*)d->userdata;
    if (s->mode == PSO_MODE_ONLINE) {
      online_step(d, s);
    } else if (s->mode == PSO_MODE_SWARM) {
      swarm_step(m, d, s);
    }
    return;
  }
  if (pso_previous) {
    pso_previous(m, d);
  }
}
