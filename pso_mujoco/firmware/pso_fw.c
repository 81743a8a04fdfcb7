/* pso_fw: the controller, the Impedance law and the grip cycle (pso_fw.h).
 *
 * Operation for operation the Python reference's (controller.py, impedance.py, cycle.py; the tests hold the
 * two to bit-identical ticks): change an expression here only with its Python twin.
 */
#include "pso_fw.h"

#include <math.h>
#include <string.h>

/* The state is doubles only: Python addresses it by field, the link ships it as it is. */
typedef char pso_fw_state_is_doubles[(sizeof(pso_fw_state) % sizeof(double) == 0 &&
                                      sizeof(pso_fw_config) == 24 * sizeof(double) &&
                                      sizeof(pso_fw_params) == 3 * sizeof(double))
                                         ? 1
                                         : -1];

/* numpy.maximum: the larger, nan if either is nan. */
static double vector_max(double a, double b) { return (a >= b || isnan(a)) ? a : b; }

static int positive(double x) { return isfinite(x) && x > 0.0; }

int pso_fw_init(pso_fw_state* s, const pso_fw_config* config) {
  if (!(positive(config->period) && positive(config->supply) && positive(config->gear) &&
        (config->form == PSO_FW_FORM_INDIRECT || config->form == PSO_FW_FORM_DIRECT))) {
    return PSO_FW_BAD_CONFIG;
  }
  memset(s, 0, sizeof(*s));
  s->config = *config;
  pso_fw_reset(s, 0.0);
  s->phase = PSO_FW_DONE; /* idle, open, until a cycle starts */
  s->force_mode = 0.0;
  s->position_target = config->open_position;
  s->last_tick = -1.0;
  return PSO_FW_OK;
}

int pso_fw_set_params(pso_fw_state* s, const pso_fw_params* params) {
  if (!(positive(params->mass) && positive(params->damping) && positive(params->stiffness))) {
    return PSO_FW_BAD_PARAMS;
  }
  s->params = *params;
  return PSO_FW_OK;
}

void pso_fw_reset(pso_fw_state* s, double angle) {
  s->last_angle = angle;
  s->speed = 0.0;
  s->error = 0.0;
  s->voltage = 0.0;
  s->in_band = 0.0;
  s->tripped = 0.0;
  s->diverged = 0.0;
  s->accepted = 0.0;
  s->held = 0.0;
  s->glitch = 0.0;
  s->glitches = 0.0;
  s->active = 0.0;
  s->anchor = 0.0;
  s->offset = 0.0;
  s->offset_rate = 0.0;
  s->law_error = 0.0;
  s->law_error_rate = 0.0;
  s->law_error_accel = 0.0;
  s->ceiling = NAN;
  s->arming = s->config.glitch_hold;
}

void pso_fw_rearm(pso_fw_state* s) {
  s->held = 0.0;
  s->arming = s->config.glitch_hold;
}

void pso_fw_clear_trip(pso_fw_state* s) {
  s->tripped = 0.0;
  s->diverged = 0.0;
}

void pso_fw_start_cycle(pso_fw_state* s) {
  s->ise = 0.0;
  s->close_ise = 0.0;
  s->peak = 0.0;
  s->max_error = 0.0;
  s->force_ticks = 0.0;
  s->bangbang_ticks = 0.0;
  s->reached = 0.0;
  s->cycle_glitches = 0.0;
  s->phase = PSO_FW_OPENING;
  s->phase_time = 0.0;
  s->stop = PSO_FW_STOP_NONE;
  s->retreating = 0.0;
  s->force_mode = 0.0;
  s->command = 0.0;
  s->position_target = s->config.open_position;
}

void pso_fw_retreat(pso_fw_state* s) {
  s->phase = PSO_FW_OPENING;
  s->phase_time = 0.0;
  s->force_mode = 0.0;
  s->command = 0.0;
  s->retreating = 1.0;
  s->position_target = s->config.open_position;
}

/* The law inside the band (impedance.py, Impedance): returns the voltage used where band. */
static double law_update(pso_fw_state* s, double error, double angle, int band) {
  const pso_fw_config* c = &s->config;
  const double h = c->period;
  if (c->form == PSO_FW_FORM_DIRECT) {
    /* The filters run every tick, so that they are settled when the band is entered. */
    const double a = c->a_error;
    const double rate = (error - s->law_error) / h;
    const double accel = (rate - s->law_error_rate) / h;
    s->law_error_accel += a * (accel - s->law_error_accel);
    s->law_error_rate += a * (rate - s->law_error_rate);
    s->law_error = error;
    s->active = band ? 1.0 : 0.0;
    if (!band) {
      return 0.0;
    }
    /* direct_voltage: k e + b e' + m e'' */
    return s->params.stiffness * error + s->params.damping * s->law_error_rate +
           s->params.mass * s->law_error_accel;
  }
  if (!band) {
    s->active = 0.0;
    return 0.0;
  }
  if (s->active == 0.0) { /* bumpless entry: from the plant's position and speed */
    s->anchor = angle / c->gear;
    s->offset = 0.0;
    s->offset_rate = s->speed / c->gear;
    s->active = 1.0;
  }
  { /* admittance_step: backward Euler of m x'' + b x' + k x = e */
    const double m = s->params.mass, b = s->params.damping, k = s->params.stiffness;
    const double rate = (m * s->offset_rate + h * (error - k * s->offset)) / (m + b * h + k * (h * h));
    s->offset = s->offset + h * rate;
    s->offset_rate = rate;
  }
  /* servo_voltage: Kp (N p - theta) + Kd (N p' - omega) */
  return c->kp * (c->gear * (s->anchor + s->offset) - angle) +
         c->kd * (c->gear * s->offset_rate - s->speed);
}

/* The envelope (controller.py, ScalarHybridForceController.update): one tick, voltage out. */
static double controller_update(pso_fw_state* s, double command, double force, double angle) {
  const pso_fw_config* c = &s->config;
  const double h = c->period;
  const int finite_force = isfinite(force);
  if (!(finite_force && isfinite(angle))) {
    /* A broken reading: latch, and tick on the last finite values. */
    s->diverged = 1.0;
    if (!isfinite(angle)) {
      angle = s->last_angle;
    }
    if (!finite_force) {
      force = command - s->error;
    }
  }
  /* Plausibility: a finite reading too far above the ceiling is held over (a nan ceiling,
   * nothing accepted yet, compares false: the reading is accepted). */
  s->glitch = 0.0;
  if (finite_force) {
    const double held = s->held;
    if (force > s->ceiling + c->force_rate_bound * (held + 1.0) && held < c->glitch_hold &&
        s->arming == 0.0) {
      s->glitch = 1.0;
      s->glitches += 1.0;
      s->held = held + 1.0;
      force = s->accepted;
    } else {
      s->held = 0.0;
      s->accepted = force;
      if (!(force <= s->ceiling)) {
        s->ceiling = force;
      }
      if (s->arming != 0.0) {
        s->arming -= 1.0;
      }
    }
  }
  s->speed += c->a_velocity * ((angle - s->last_angle) / h - s->speed);
  s->last_angle = angle;
  {
    const double error = command - force;
    const int above = error > c->error_upper;
    const int below = error < c->error_lower;
    const int force_mode = s->force_mode != 0.0;
    const int band = force_mode && !(c->bang_bang != 0.0 && (above || below));
    const double inside = law_update(s, error, angle, band);
    const double limit = c->supply;
    double out;
    s->error = error;
    s->in_band = band ? 1.0 : 0.0;
    if (band) {
      out = inside;
    } else if (force_mode) { /* bang-bang, in the paper's order */
      out = above ? c->supply : -c->supply;
    } else { /* position mode: servo_voltage(kp, kd, gear, target, 0.0, angle, speed) */
      out = c->kp * (c->gear * s->position_target - angle) + c->kd * (c->gear * 0.0 - s->speed);
    }
    out = out > limit ? limit : (out < -limit ? -limit : out);
    if (force > c->force_limit) {
      s->tripped = 1.0;
    }
    if (out != out) { /* nan: inf - inf of extreme readings */
      s->diverged = 1.0;
    }
    if (s->tripped != 0.0 || s->diverged != 0.0) {
      out = 0.0;
    }
    s->voltage = out;
    return out;
  }
}

/* The travel guards (cycle.py _guard): stop the drive short of the end stop. */
static void guard(pso_fw_state* s, double force, double travel) {
  const pso_fw_config* c = &s->config;
  int end, lost;
  if (s->stop != PSO_FW_STOP_NONE || s->retreating != 0.0) { /* stopped, or backing off */
    return;
  }
  end = travel > c->max_travel;
  lost = !end && s->force_mode != 0.0 && travel > c->search_travel &&
         force < c->contact_threshold;
  if (!(end || lost)) {
    return;
  }
  s->stop = end ? PSO_FW_STOP_TRAVEL_END : PSO_FW_STOP_NO_CONTACT;
  s->phase = PSO_FW_DONE;
  s->force_mode = 0.0;
  s->position_target = c->open_position;
  s->command = 0.0;
}

/* The phases (cycle.py _advance). */
static void advance(pso_fw_state* s, double force, double angle, int vector) {
  const pso_fw_config* c = &s->config;
  const double gear = c->gear;
  const double travel = angle / gear;
  if (travel > c->search_travel || travel > c->max_travel) { /* inf when unguarded */
    guard(s, force, travel);
  }
  if (s->phase == PSO_FW_OPENING) { /* open -> close: there and at rest, or out of time */
    const int there = fabs(travel - c->open_position) < c->open_tolerance &&
                      fabs(s->speed / gear) < c->rest_speed;
    if (there || s->phase_time >= c->open_timeout) {
      if (s->retreating != 0.0) { /* a retreat ends open, in position mode */
        s->phase = PSO_FW_DONE;
        s->retreating = 0.0;
      } else {
        s->phase = PSO_FW_CLOSING;
        s->phase_time = 0.0;
        s->force_mode = 1.0;
        s->command = c->force_command;
      }
    }
  }
  if (s->phase == PSO_FW_CLOSING) { /* close -> hold: first entry into the band, or out of time */
    const double error = s->command - force;
    const int entered = c->error_lower <= error && error <= c->error_upper;
    if (entered) {
      s->reached = 1.0;
    }
    if (entered || s->phase_time >= c->close_timeout) {
      s->phase = PSO_FW_HOLDING;
      s->phase_time = 0.0;
    }
  }
  {
    const int held = s->phase == PSO_FW_HOLDING && s->phase_time >= c->hold_time - 1e-12;
    const int cut = s->tripped != 0.0 || s->diverged != 0.0;
    if (vector) {
      /* GripCycleRunner: the stop code is judged before the finished hold is DONE. */
      const int trip = cut && s->phase != PSO_FW_DONE;
      if (s->diverged != 0.0 && s->phase != PSO_FW_DONE && s->stop == PSO_FW_STOP_NONE) {
        s->stop = PSO_FW_STOP_NON_FINITE;
      }
      if (held || trip) {
        s->phase = PSO_FW_DONE;
      }
    } else {
      if (held) {
        s->phase = PSO_FW_DONE;
      }
      if (cut && s->phase != PSO_FW_DONE) {
        if (s->diverged != 0.0 && s->stop == PSO_FW_STOP_NONE) {
          s->stop = PSO_FW_STOP_NON_FINITE;
        }
        s->phase = PSO_FW_DONE;
      }
    }
  }
}

/* One tick of the grip-cycle runner (cycle.py tick): readings in, voltage out. */
static double runner_tick(pso_fw_state* s, double force, double angle, int vector) {
  const double h = s->config.period;
  const double voltage = controller_update(s, s->command, force, angle);
  const double phase = s->phase;
  double error;
  if (s->glitch != 0.0) { /* a reading held over: the cycle sees what the controller used */
    s->cycle_glitches += 1.0;
    force = s->accepted;
  }
  error = s->command - force;
  s->phase_time += h;
  if (vector) {
    s->peak = vector_max(s->peak, force);
  } else if (force > s->peak) {
    s->peak = force;
  }
  if (phase == PSO_FW_CLOSING || phase == PSO_FW_HOLDING) {
    const double square = error * error * h;
    const double size = fabs(error);
    if (phase == PSO_FW_CLOSING) {
      s->close_ise += square;
    } else {
      s->ise += square;
    }
    if (vector) {
      s->max_error = vector_max(s->max_error, size);
    } else if (size > s->max_error) {
      s->max_error = size;
    }
    s->force_ticks += 1.0;
    if (s->in_band == 0.0) {
      s->bangbang_ticks += 1.0;
    }
  }
  advance(s, force, angle, vector);
  return voltage;
}

pso_fw_output pso_fw_tick_order(pso_fw_state* s, const pso_fw_input* in, int order) {
  pso_fw_output out;
  /* The timer's diagnostic: a tick whose index does not follow the last one's (an overrun,
   * a missed interrupt) is counted; the controller still runs on h (the reference's). */
  if (s->last_tick >= 0.0 && (uint32_t)(in->tick - (uint32_t)s->last_tick) != 1u) {
    s->missed_ticks += 1.0;
  }
  s->last_tick = (double)in->tick;
  out.voltage = runner_tick(s, in->force, in->angle, order == PSO_FW_ORDER_VECTOR);
  out.phase = (int32_t)s->phase;
  out.cut = (s->tripped != 0.0 || s->diverged != 0.0) ? 1 : 0;
  return out;
}

pso_fw_output pso_fw_tick(pso_fw_state* s, const pso_fw_input* in) {
  return pso_fw_tick_order(s, in, PSO_FW_ORDER_SCALAR);
}

void pso_fw_get_metrics(const pso_fw_state* s, pso_fw_metrics* out) {
  const double ticks = s->force_ticks > 1.0 ? s->force_ticks : 1.0;
  out->ise = s->ise;
  out->close_ise = s->close_ise;
  out->peak_force = s->peak;
  out->max_abs_error = s->max_error;
  out->bangbang_fraction = s->bangbang_ticks / ticks;
  out->reached_band = s->reached != 0.0;
  out->tripped = s->tripped != 0.0;
  out->diverged = s->diverged != 0.0;
  out->stop = (int32_t)s->stop;
  out->glitches = (int32_t)s->cycle_glitches;
  out->phase = (int32_t)s->phase;
}
