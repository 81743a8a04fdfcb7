/* pso_fw: the hybrid force controller and its grip cycle as a portable C99 library.
 *
 * The one definition of the controller. The simulation runs it inside the physics step
 * (pso_mujoco/evaluate/native_control.c, a thin shim over this file), a microcontroller
 * runs it from its 1 kHz timer (pso_app.c over the HAL of pso_hal.h; port/ holds a QEMU
 * port), and the tests hold both to the Python reference bit for bit:
 *
 *   pso_mujoco/control/controller.py   ScalarHybridForceController / HybridForceController .update
 *                                (the envelope), the Impedance law's two forms
 *   pso_mujoco/control/cycle.py  ScalarGripCycleRunner / GripCycleRunner .tick, _advance,
 *                                _guard (phases, metrics, travel guards, retreat)
 *
 * What it holds: the envelope (encoder speed filter, bang-bang band, the opening position
 * servo, the clamp, the force limit, the load-cell plausibility hold, the non-finite cut),
 * the Impedance law in both forms (indirect: admittance + PD servo; direct: m e'' + b e' +
 * k e), and the grip cycle (open, close, hold; metrics; travel guards; retreat).
 *
 * Rules: C99, no heap, no global state, nothing from libc but <math.h> (isnan, isfinite,
 * fabs: all exact), <stdint.h>, <string.h>. No transcendental function runs per tick (the
 * filters' coefficients come in the configuration, computed once with exp on the host), so
 * every tick is + - * / on IEEE doubles: the same bits on any IEEE-754 target with
 * correctly rounded arithmetic, hardware or software doubles. Build with -ffp-contract=off
 * (a fused multiply-add rounds once where the reference rounds twice).
 *
 * The state is one fixed-size struct of doubles (flags and counters too, exact as doubles):
 * the simulation keeps it in mjData.userdata, where Python reads and writes it by field name
 * (native_control.py parses the struct definitions below), and the rig protocol ships it
 * as it is. Set the configuration and the parameters between ticks, never during one.
 *
 * Use:
 *     pso_fw_state s;
 *     pso_fw_init(&s, &config);           once, or whenever the configuration changes
 *     pso_fw_set_params(&s, &params);     between cycles: (m, b, k)
 *     pso_fw_reset(&s, angle);            the controller from the encoder's angle
 *     pso_fw_start_cycle(&s);
 *     every tick: out = pso_fw_tick(&s, &in); drive out.voltage; stop at out.phase == DONE
 *     pso_fw_get_metrics(&s, &metrics);
 */
#ifndef PSO_FW_H
#define PSO_FW_H

#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

#define PSO_FW_VERSION_MAJOR 1
#define PSO_FW_VERSION_MINOR 0

/* Grip-cycle phases (cycle.py Phase). */
enum { PSO_FW_OPENING = 0, PSO_FW_CLOSING = 1, PSO_FW_HOLDING = 2, PSO_FW_DONE = 3 };
/* Why a cycle stopped early (cycle.py STOP_REASONS). */
enum { PSO_FW_STOP_NONE = 0, PSO_FW_STOP_NO_CONTACT = 1, PSO_FW_STOP_TRAVEL_END = 2,
       PSO_FW_STOP_NON_FINITE = 3 };
/* The Impedance law's two forms. */
enum { PSO_FW_FORM_INDIRECT = 1, PSO_FW_FORM_DIRECT = 2 };
/* The runner's order: the scalar runner's (a microcontroller's), or the vectorised runner's
 * (numpy's nan-propagating maxima, the stop code judged before the finished hold): the
 * simulation's swarm mode needs the latter to equal its numpy reference. */
enum { PSO_FW_ORDER_SCALAR = 0, PSO_FW_ORDER_VECTOR = 1 };
/* pso_fw_init / pso_fw_set_params results. */
enum { PSO_FW_OK = 0, PSO_FW_BAD_CONFIG = 1, PSO_FW_BAD_PARAMS = 2 };

/* The configuration: constants, set between cycles (pso_fw_init). Units at the jaw and the
 * motor shaft; native_control.py `configuration()` computes them from the Python objects. */
typedef struct {
  double period;            /* s, the control period h */
  double supply;            /* V, bang-bang +-V and the clamp */
  double error_upper;       /* N, E_U */
  double error_lower;       /* N, E_L */
  double bang_bang;         /* 1: bang-bang outside the band, 0: pure impedance */
  double kp;                /* V/rad, the inner servo */
  double kd;                /* V s/rad */
  double force_limit;       /* N: above it the drive is cut and stays cut */
  double force_rate_bound;  /* N per tick: a faster rise over the ceiling is a glitch */
  double glitch_hold;       /* readings held over at most in a row */
  double a_velocity;        /* encoder speed low-pass coefficient, 1 - exp(-2 pi fc h) */
  double gear;              /* rad/m, motor angle per jaw travel */
  double form;              /* PSO_FW_FORM_INDIRECT or PSO_FW_FORM_DIRECT */
  double a_error;           /* force-error low-pass coefficient (direct form) */
  double force_command;     /* N, the grip force */
  double open_position;     /* m, where the cycle opens to */
  double hold_time;         /* s */
  double close_timeout;     /* s */
  double open_timeout;      /* s */
  double open_tolerance;    /* m */
  double rest_speed;        /* m/s */
  double max_travel;        /* m, the end-stop guard; inf: no guard */
  double search_travel;     /* m, the no-contact guard; inf: no guard */
  double contact_threshold; /* N */
} pso_fw_config;

/* The particle: the Impedance law's (m, b, k), set between cycles (pso_fw_set_params). */
typedef struct {
  double mass;      /* m: kg (indirect), V s^2/N (direct) */
  double damping;   /* b: N s/m (indirect), V s/N (direct) */
  double stiffness; /* k: N/m (indirect), V/N (direct) */
} pso_fw_params;

/* Everything, in one fixed-size block of doubles (no padding; see PSO_FW_STATE_DOUBLES). */
typedef struct {
  pso_fw_config config;
  pso_fw_params params;
  /* the envelope (ScalarHybridForceController) */
  double force_mode;        /* 1: force control, 0: position servo to position_target */
  double position_target;   /* m */
  double in_band;           /* 1: the law acted this tick */
  double tripped;           /* 1: the force limit cut the drive (latched) */
  double diverged;          /* 1: a non-finite reading or output cut the drive (latched) */
  double speed;             /* rad/s, the filtered encoder speed */
  double last_angle;        /* rad */
  double error;             /* N, command - force */
  double voltage;           /* V, the last output */
  double accepted;          /* N, the last accepted load-cell reading */
  double ceiling;           /* N, the highest accepted since reset (nan: none yet) */
  double held;              /* readings held over in a row */
  double glitch;            /* 1: this tick's reading was held over */
  double glitches;          /* readings held over since reset */
  double arming;            /* readings still accepted unchecked (after reset or rearm) */
  /* the law: indirect form */
  double active;            /* 1: inside the band since the last entry */
  double anchor;            /* m, the travel at band entry */
  double offset;            /* m, the admittance's x_r */
  double offset_rate;       /* m/s */
  /* the law: direct form */
  double law_error;         /* N */
  double law_error_rate;    /* N/s, filtered */
  double law_error_accel;   /* N/s^2, filtered */
  /* the grip cycle (ScalarGripCycleRunner) */
  double phase;             /* PSO_FW_OPENING .. PSO_FW_DONE */
  double phase_time;        /* s in this phase */
  double command;           /* N, the force command */
  double stop;              /* PSO_FW_STOP_* */
  double retreating;        /* 1: a retreat (ends open, in position mode) */
  double ise;               /* N^2 s over the hold */
  double close_ise;         /* N^2 s over the close */
  double peak;              /* N */
  double max_error;         /* N */
  double force_ticks;       /* ticks closing or holding */
  double bangbang_ticks;    /* of which outside the band */
  double reached;           /* 1: the error entered the band */
  double cycle_glitches;    /* readings held over in the cycle */
  /* the timer: a diagnostic only, it changes no output */
  double last_tick;         /* the tick index of the last tick (-1: none yet) */
  double missed_ticks;      /* ticks whose index was not the last one's + 1 */
} pso_fw_state;

#define PSO_FW_STATE_DOUBLES ((int)(sizeof(pso_fw_state) / sizeof(double)))

/* One tick's sensors, as sampled at the tick. */
typedef struct {
  double force;  /* N, the load cell (nan/inf: a broken reading, latched as diverged) */
  double angle;  /* rad, the motor encoder */
  uint32_t tick; /* the timer's tick index (wraps; consecutive ticks differ by 1) */
} pso_fw_input;

/* One tick's output. */
typedef struct {
  double voltage; /* V, to the H-bridge: |voltage| <= supply, 0 when cut */
  int32_t phase;  /* PSO_FW_OPENING .. PSO_FW_DONE, after the tick */
  int32_t cut;    /* 1: the drive is cut (tripped or diverged) */
} pso_fw_output;

/* A cycle's results (cycle.py CycleMetrics, one plant). */
typedef struct {
  double ise;              /* N^2 s, the cost */
  double close_ise;        /* N^2 s */
  double peak_force;       /* N */
  double max_abs_error;    /* N */
  double bangbang_fraction;
  int32_t reached_band;
  int32_t tripped;
  int32_t diverged;
  int32_t stop;            /* PSO_FW_STOP_* */
  int32_t glitches;
  int32_t phase;
} pso_fw_metrics;

/* Configuration check and a fresh state: zeroes everything, copies the configuration,
 * resets the controller at angle 0 (call pso_fw_reset with the encoder's) and leaves the
 * cycle DONE until pso_fw_start_cycle. PSO_FW_BAD_CONFIG (nothing changed) for a
 * non-finite or non-positive period, supply, gear or a form that is neither. */
int pso_fw_init(pso_fw_state* s, const pso_fw_config* config);
/* (m, b, k) for the next ticks: PSO_FW_BAD_PARAMS (nothing changed) unless all are finite
 * and > 0. */
int pso_fw_set_params(pso_fw_state* s, const pso_fw_params* params);
/* The controller from rest at the encoder's angle (ScalarHybridForceController.reset):
 * speed, error, flags, plausibility and law state cleared; the next glitch_hold readings
 * accepted unchecked. */
void pso_fw_reset(pso_fw_state* s, double angle);
/* The next glitch_hold readings accepted unchecked (after the object changed). */
void pso_fw_rearm(pso_fw_state* s);
/* Clear the latched trip and divergence (the caller judged it safe). */
void pso_fw_clear_trip(pso_fw_state* s);
/* A new grip cycle: metrics cleared, open to open_position, then close and hold. */
void pso_fw_start_cycle(pso_fw_state* s);
/* Back off to open_position in position mode; the retreat ends DONE, open. */
void pso_fw_retreat(pso_fw_state* s);
/* One control tick in the scalar runner's order (a microcontroller's). */
pso_fw_output pso_fw_tick(pso_fw_state* s, const pso_fw_input* in);
/* One control tick in the given order (PSO_FW_ORDER_*). */
pso_fw_output pso_fw_tick_order(pso_fw_state* s, const pso_fw_input* in, int order);
/* The cycle's results so far. */
void pso_fw_get_metrics(const pso_fw_state* s, pso_fw_metrics* out);

#ifdef __cplusplus
}
#endif
#endif /* PSO_FW_H */
