/* twddr_control.h: the controller of a two-wheeled self-balancing robot, in C99.
 *
 * Hand-written (not generated), the same arithmetic as the Python reference in
 * src/twddr_gen/controllers/ (pid.py, cascade.py, planner.py, delay.py, motor_driver.py, lqr.py,
 * estimators.py; the sensor path of closedloop/sensors.py), operation for operation, so that the double build gives the Python
 * controller's numbers (tests/test_cloop.py). The paper: J. Moritz, M. Musa, U. Wejinya,
 * "Design and Modeling of a Two-wheeled Differential Drive Robot": the PID of eq. (68),
 * the cascade of Fig. 9, the planner of eq. (58)-(67).
 *
 * Rules: no allocation, no globals, no I/O; every state lives in a struct the caller owns
 * (on the stack, static, or in an array). The structs are filled from the Python side
 * (twddr_gen.closedloop.cloop fills them from the same Cascade, LQR, Planner, MotorDriver and
 * KalmanGain objects the Python loop runs), or by hand in firmware (the README's main-loop example): the
 * "configuration" fields are constants derived once from the gains (each documented with
 * the formula), the "state" fields are what a run changes; the *_reset functions set them.
 *
 * Precision: twddr_real is double unless compiled with -DTWDDR_FLOAT (float arithmetic and the
 * float functions of libm, for a microcontroller without a double-precision unit; the README states the float build's
 * divergence from the double build over run 7.1).
 *
 * Units: SI throughout. Angles [rad], rates [rad/s], speeds [m/s], torques [N m], voltages [V]; flags
 * and counts [-] unless stated.
 *
 * Interrupts: no globals, no locks; a struct belongs to one context at a time. Run the whole control
 * sample (sensors, estimator, planner, controller, PWM) in the timer interrupt; let the main loop only
 * read results and ask for a reset through a volatile flag the interrupt polls at its next sample; a
 * configuration change from the main loop goes in with the timer interrupt disabled, or as a second
 * struct swapped in by pointer inside the interrupt (docs/firmware.md).
 *
 * Encoders: pass a hardware counter's reading as it is and set counter_bits to its width: a counter
 * that wraps needs no care (twddr_estimator).
 *
 * Build: C99, IEEE arithmetic (an #error under -ffast-math); -fno-math-errno is fine and makes sqrtf
 * an instruction on a Cortex-M4F.
 */
#ifndef TWDDR_CONTROL_H
#define TWDDR_CONTROL_H

#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

/* One switch: -DTWDDR_FLOAT (or -DTWDDR_REAL=float, the same build) selects float arithmetic and
 * the float functions of libm (sinf, atan2f, ...); nothing (or -DTWDDR_REAL=double) the double
 * build. Any other type is an #error in twddr_control.c, where libm is chosen from it. */
#if defined(TWDDR_FLOAT) && !defined(TWDDR_REAL)
#define TWDDR_REAL float
#endif
#ifndef TWDDR_REAL
#define TWDDR_REAL double
#endif
/* TWDDR_REAL_KIND: 1 for float, 2 for double, 0 for anything else (an #error below). */
#define TWDDR_REAL_KIND_float 1
#define TWDDR_REAL_KIND_double 2
#define TWDDR_CAT_(a, b) a##b
#define TWDDR_CAT(a, b) TWDDR_CAT_(a, b)
#define TWDDR_REAL_KIND TWDDR_CAT(TWDDR_REAL_KIND_, TWDDR_REAL)
#if TWDDR_REAL_KIND != 1 && TWDDR_REAL_KIND != 2
#error "TWDDR_REAL must be float or double (-DTWDDR_FLOAT is -DTWDDR_REAL=float)"
#endif
#if defined(TWDDR_FLOAT) && TWDDR_REAL_KIND != 1
#error "-DTWDDR_FLOAT with TWDDR_REAL other than float: pick one"
#endif
typedef TWDDR_REAL twddr_real;

/* sizeof(twddr_real) in bytes: 8 for the double build, 4 for the float build. */
int twddr_control_real_size(void);

/* ---------------------------------------------------------------------------- faults
 * Every update checks its inputs (finite; dt > 0 and the other ranges where the configuration
 * states them) before it uses them and its results before it stores them, so no integrator,
 * filter or command ever holds a NaN or an infinity. A bad sample latches a fault: `flags` says
 * which input (TWDDR_FAULT_* bits of that sample), `sample` when (the update's index since the
 * last reset, from 0). While latched, a controller commands zero torque (a motor driver the
 * voltage that gives zero current; a non-finite wheel rate gives 0 V) and an estimator reports
 * NaN ("no estimate"), which latches the controller it feeds; no state moves. Recovery is the
 * caller's decision, never automatic: once the inputs are good again (and the robot is upright
 * or held), call the *_reset function, which clears the fault and starts from the measurement.
 * The Python controllers (controllers/faults.py) do the same, bit for bit.
 */
#define TWDDR_FAULT_SETPOINT 0x0001u  /* v_ref or theta_dot_ref (planner: the target) not finite */
#define TWDDR_FAULT_ALPHA 0x0002u     /* pitch not finite */
#define TWDDR_FAULT_V 0x0004u         /* forward speed not finite */
#define TWDDR_FAULT_THETA_DOT 0x0008u /* yaw rate not finite */
#define TWDDR_FAULT_ALPHA_DOT 0x0010u /* pitch rate not finite */
#define TWDDR_FAULT_BOUNDS 0x0020u    /* a wheel interval (wheel_bounds) not finite */
#define TWDDR_FAULT_POSE 0x0040u      /* planner: x, y or theta not finite */
#define TWDDR_FAULT_GYRO 0x0080u      /* a gyro reading not finite, or clipped or stuck for persist_samples */
#define TWDDR_FAULT_ACCEL 0x0100u     /* an accelerometer reading not finite, or clipped for persist_samples */
#define TWDDR_FAULT_INPUT 0x0200u     /* Kalman filter: a held command u (or a measurement y) not finite */
#define TWDDR_FAULT_STATE 0x0400u     /* a result (state, output) would not be finite: not stored */
#define TWDDR_FAULT_CONFIG 0x0800u    /* the configuration: T_s (dt) not > 0 and finite */

typedef struct {
    uint32_t flags;         /* TWDDR_FAULT_* bits of the sample that latched it; 0: no fault */
    uint32_t sample;        /* index of that sample (updates since the reset, from 0) [samples] */
    uint32_t samples;       /* updates since the reset, saturating at UINT32_MAX [samples] */
} twddr_fault;

/* ------------------------------------------------------------------------------ PID
 * The discrete PID of eq. (68) (controllers/pid.py):
 *   D_k = d_keep D_{k-1} - d_gain (y_k - y_{k-1})           derivative on the measurement
 *   v_k = kp (e_k - one_minus_b r_k) + I_k + D_k,  e = r - y   (kp (b r - y) + I + D)
 *   u_k = sat(v_k) to [lo, hi] when has_limits
 *   I_{k+1} = I_k + ki_ts e_k (+ ts_over_tt (u_k - v_k) with back-calculation;
 *             the increment dropped under clamping when it drives further into saturation)
 */
#define TWDDR_AW_NONE 0            /* integrate always */
#define TWDDR_AW_BACK_CALCULATION 1 /* back-calculation with tracking time T_t */
#define TWDDR_AW_CLAMPING 2        /* conditional integration */

typedef struct {
    /* configuration */
    twddr_real kp;          /* K_P [output unit / measurement unit] */
    twddr_real one_minus_b; /* 1 - b, b the set-point weight [-] (0 for eq. 68) */
    twddr_real ki_ts;       /* K_I T_s [output unit / measurement unit] */
    twddr_real d_keep;      /* T_f / (T_f + T_s) [-] (derivative filter pole) */
    twddr_real d_gain;      /* K_D / (T_f + T_s) [output unit / measurement unit] */
    twddr_real ts_over_tt;  /* T_s / T_t [-], T_t the tracking time constant */
    twddr_real lo, hi;      /* output limits [output unit], used when has_limits */
    int has_limits;         /* 1: saturate the output to [lo, hi]; 0: no limit [-] */
    int mode;               /* TWDDR_AW_* [-] */
    /* state */
    twddr_real integral;    /* I, used by the next update [output unit] */
    twddr_real derivative;  /* D of the last sample [output unit] */
    twddr_real y_prev;      /* y_{k-1} [measurement unit], valid when has_y_prev */
    int has_y_prev;         /* 0: the next update differences against its own y (no kick) [-] */
    twddr_real raw_p, raw_i, raw_d, raw_v, raw_u; /* last sample's P, I_k, D, v [output unit], u
                                                   * (or the applied u) [output unit] */
    int refused;            /* 1: the last update refused its sample (an input or a result not finite) */
} twddr_pid;

/* The configuration from the gains (pid.py PID.__init__, the same operations): kp [output/measurement
 * unit], ki [output/(measurement unit s)], kd [output unit s/measurement unit], tf the derivative filter
 * [s] (>= 0), b the set-point weight [-], ts [s] (> 0), tt the tracking time [s] (<= 0: pid.py's
 * default_tracking_time; else >= ts), lo < hi the output limits when has_limits, mode TWDDR_AW_*;
 * the state reset. Returns 0, or -1 (nothing written) for a value out of range. */
int twddr_pid_init(twddr_pid *pid, twddr_real kp, twddr_real ki, twddr_real kd, twddr_real tf, twddr_real b,
                   twddr_real ts, twddr_real tt, int has_limits, twddr_real lo, twddr_real hi, int mode);
/* Clear the state; y_{-1} = measurement (no derivative kick), I = 0 (a non-finite measurement: the
 * next update differences against its own). */
void twddr_pid_reset(twddr_pid *pid, twddr_real measurement);
/* One sample: set point r_k and measurement y_k -> u_k. A non-finite r_k or y_k, or a result that
 * would not be finite, leaves the state as it was and returns 0 (the cascade latches the fault). */
twddr_real twddr_pid_update(twddr_pid *pid, twddr_real setpoint, twddr_real measurement);
/* The last update's integrator change undone if (I_{k+1} - I_k) direction > 0; returns 1 if undone. */
int twddr_pid_hold_integral(twddr_pid *pid, twddr_real direction);
/* Tell the PID that `applied`, not its own output, acted in the last sample (anti-windup). */
void twddr_pid_track(twddr_pid *pid, twddr_real applied);

/* -------------------------------------------------------------------------- cascade
 * The cascade of Fig. 9 (controllers/cascade.py):
 *   alpha_ref = +PID_v(v_ref - v); u = -PID_alpha(alpha_ref - alpha); phi = +PID_yaw(...)
 *   tau_L = (u - phi)/2, tau_R = (u + phi)/2;
 * under the torque limit or per-wheel intervals: balance first (u clipped to what both wheels
 * give, phi to what is left), the pitch and yaw PIDs told the applied values, the velocity
 * integrator held where its increment pushes further into the saturation.
 */
typedef struct {
    /* configuration */
    twddr_pid pitch;        /* alpha [rad] -> u / PITCH_SIGN [N m] */
    twddr_pid velocity;     /* v [m/s] -> alpha_ref [rad] (its limits: the lean set-point limit) */
    twddr_pid yaw_rate;     /* theta_dot [rad/s] -> phi [N m] */
    int velocity_loop;      /* 1: run the velocity PID; 0: alpha_ref = 0 */
    int yaw_rate_loop;      /* 1: run the yaw-rate PID; 0: phi = 0 */
    int has_torque_limit;   /* 1: per-wheel limit torque_limit applies */
    twddr_real torque_limit;/* tau_max [N m] */
    int velocity_anti_windup; /* 1: conditional integration of the velocity PID while clipped */
    int has_dv_max;         /* 1: slew-limit the speed set point */
    twddr_real dv_max;      /* a_ref T_s [m/s per sample] */
    twddr_real demand_sign; /* sign of d(demanded u)/d(alpha_ref): PITCH_SIGN sign(b K_P or K_I) [-] */
    /* state */
    twddr_real v_ref;       /* the (slew-limited) speed set point of the last sample [m/s] */
    twddr_real alpha_ref;   /* last pitch set point [rad] */
    twddr_real u, phi;      /* last applied u = tau_L + tau_R, phi = tau_R - tau_L [N m] */
    int saturated;          /* 1: a wheel was clipped in the last sample */
    twddr_fault fault;      /* latched fault (zero torque until twddr_cascade_reset) */
} twddr_cascade;

/* Start a run from the measured alpha [rad], v [m/s], theta_dot [rad/s]; clears the fault. Returns
 * 0, or -1 if a measurement is not finite (the fault is then latched, the state cleared to zeros). */
int twddr_cascade_reset(twddr_cascade *c, twddr_real alpha, twddr_real v, twddr_real theta_dot);
/* One sample -> tau[0] = tau_L, tau[1] = tau_R [N m]. wheel_bounds: NULL, or this sample's
 * intervals {lo_L, hi_L, lo_R, hi_R} [N m] (a voltage-limited motor's), applied within the
 * torque limit. A non-finite input latches c->fault: tau = {0, 0} until the reset. */
void twddr_cascade_update(twddr_cascade *c, twddr_real v_ref, twddr_real theta_dot_ref, twddr_real alpha,
                          twddr_real v, twddr_real theta_dot, const twddr_real *wheel_bounds,
                          twddr_real tau[2]);

/* -------------------------------------------------------------------------- planner
 * The potential-field planner of eq. (58)-(67) (controllers/planner.py, Planner.step).
 */
typedef struct {
    /* configuration */
    int soft;               /* 1: eq. (62) soft-landing field; 0: Fig. 7 truncated cone */
    twddr_real rho;         /* rho_x [m] */
    twddr_real v_far;       /* speed outside rho_x [m/s] */
    twddr_real v_near;      /* speed inside rho_x (truncated cone) [m/s] */
    twddr_real k_a;         /* v_far / rho_x [1/s] (soft landing) */
    twddr_real k_b;         /* rho_x k_a [m/s] (soft landing) */
    twddr_real k_a_theta;   /* angular gain [1/s] */
    twddr_real k_b_theta;   /* |rho_theta k_a_theta| [rad/s] */
    int has_heading;        /* 1: heading slowdown of width `heading` */
    twddr_real heading;     /* w [rad] */
    twddr_real heading_scale; /* pi / (2 w) [1/rad]: the slowdown is cos(|e_theta| heading_scale) */
    int has_brake;          /* 1: v_sp <= sqrt(2 a_brake |e|) */
    twddr_real a_brake;     /* [m/s^2] */
    int has_lat;            /* 1: |theta_dot_sp| <= a_lat / max(|v|, v_floor) */
    twddr_real a_lat;       /* [m/s^2] */
    twddr_real v_floor;     /* [m/s] */
    /* state */
    twddr_real theta_des;   /* desired yaw, wound up (eq. 65-67) [rad] */
    twddr_fault fault;      /* latched fault (set points 0 until twddr_planner_reset) */
} twddr_planner;

/* The derived fields from the planner's settings (planner.py Planner.__init__): k_a = v_far / rho,
 * k_b = rho k_a, k_b_theta = |rho_theta k_a_theta|, heading_scale = pi / (2 heading) (has_heading);
 * the other fields as given before the call (soft, rho, v_far, v_near, k_a_theta, has_*, heading,
 * a_brake, a_lat, v_floor). Returns 0, or -1 for rho <= 0 or a heading <= 0. */
int twddr_planner_init(twddr_planner *pl, twddr_real rho_theta);
/* Start a run: theta_des = theta0 [rad]; clears the fault. Returns 0, or -1 (fault latched,
 * theta_des = 0) if theta0 is not finite. */
int twddr_planner_reset(twddr_planner *pl, twddr_real theta0);
/* One step: target (tx, ty) [m], pose x, y [m], theta [rad], speed v [m/s] ->
 * out[0] = v_sp [m/s], out[1] = theta_dot_sp [rad/s]; theta_des updated. A non-finite input
 * latches pl->fault: out = {0, 0} (stop, do not turn) until the reset. */
void twddr_planner_step(twddr_planner *pl, twddr_real tx, twddr_real ty, twddr_real x, twddr_real y,
                        twddr_real theta, twddr_real v, twddr_real out[2]);

/* ---------------------------------------------------------------- command delay
 * The computation delay (controllers/delay.py): the command computed now acts `samples`
 * calls later (zeros before). At most TWDDR_DELAY_MAX samples, 4 values each.
 */
#define TWDDR_DELAY_MAX 16  /* [samples] */
#define TWDDR_DELAY_WIDTH 4 /* values per command: out[] of twddr_motor_command (TWDDR_CMD_*) */
typedef struct {
    int samples;            /* delay [samples], 0 .. TWDDR_DELAY_MAX */
    int head;               /* index of the oldest entry (state) */
    twddr_real queue[TWDDR_DELAY_MAX][TWDDR_DELAY_WIDTH]; /* the commands in flight [N m, V] (state) */
} twddr_delay;

/* Empty the pipeline (zeros) for `samples` stages; returns 0, or -1 if samples is out of range:
 * the delay is then left empty with samples = 0 (no delay, never an index past the queue); the
 * caller must check the return value (a configuration error, not a run-time fault). */
int twddr_delay_reset(twddr_delay *d, int samples);
/* Push cmd[4], pop the command of `samples` calls ago into cmd (in place). */
void twddr_delay_step(twddr_delay *d, twddr_real cmd[TWDDR_DELAY_WIDTH]);

/* ----------------------------------------------------------------- motor driver
 * Torque demands to armature voltages (controllers/motor_driver.py):
 *   bounds: tau in gain (+-V_max - emf w), V = tau / gain + emf w clipped to +-V_max,
 * w the wheel's rate relative to the body (the encoder's) [rad/s].
 */
typedef struct {
    twddr_real gain;        /* n_g K_t / R_a [N m/V] */
    twddr_real emf;         /* K_b n_g [V s/rad] */
    twddr_real v_max;       /* supply V_max [V] */
} twddr_motor_driver;

/* bounds[4] = {lo_L, hi_L, lo_R, hi_R} [N m] at the relative rates w_l, w_r [rad/s]. */
void twddr_motor_torque_bounds(const twddr_motor_driver *m, twddr_real w_l, twddr_real w_r,
                               twddr_real bounds[4]);
/* The voltage [V] for the torque tau [N m] at the relative rate w [rad/s], within +-v_max; 0 V
 * (the motor short-circuited: braking) if tau or w is not finite. */
twddr_real twddr_motor_voltage(const twddr_motor_driver *m, twddr_real tau, twddr_real w);
/* One sample through the motors: out[4] = {tau_L, tau_R, V_L, V_R}. */
void twddr_motor_command(const twddr_motor_driver *m, twddr_cascade *c, twddr_real v_sp,
                         twddr_real theta_dot_sp, twddr_real alpha, twddr_real v, twddr_real theta_dot,
                         twddr_real w_l, twddr_real w_r, twddr_real out[4]);

/* Named indices of the arrays the functions below fill: the estimates (out[] of
 * twddr_estimator_update: the first five; of twddr_kalman_update: all six), a motor command (out[]
 * of twddr_motor_command and twddr_motor_command_lqr) and a wheel interval (wheel_bounds, bounds). */
#define TWDDR_EST_ALPHA 0       /* alpha_hat [rad] */
#define TWDDR_EST_V 1           /* v_hat [m/s] */
#define TWDDR_EST_THETA_DOT 2   /* theta_dot_hat [rad/s] */
#define TWDDR_EST_W_L 3         /* left wheel's rate relative to the body [rad/s] */
#define TWDDR_EST_W_R 4         /* right wheel's [rad/s] */
#define TWDDR_EST_ALPHA_DOT 5   /* alpha_dot_hat [rad/s] (Kalman filter only) */
#define TWDDR_CMD_TAU_L 0       /* [N m] */
#define TWDDR_CMD_TAU_R 1       /* [N m] */
#define TWDDR_CMD_V_L 2         /* [V] */
#define TWDDR_CMD_V_R 3         /* [V] */
#define TWDDR_BOUND_LO_L 0      /* [N m] or [V] */
#define TWDDR_BOUND_HI_L 1
#define TWDDR_BOUND_LO_R 2
#define TWDDR_BOUND_HI_R 3

/* ------------------------------------------------------- complementary estimator
 * What the firmware estimates from the IMU and the encoders (controllers/estimators.py,
 * closedloop/sensors.py SensedLoop.estimate): pitch from the complementary filter
 *   alpha_k = a (alpha_{k-1} + T_s gyro_y) + (1 - a) atan2(-a_x, a_z),  a = tau / (tau + T_s),
 * the forward acceleration from the encoders taken off the accelerometer first when
 * tau_a > 0; v = r ((w_L + w_R)/2 + gyro_y), theta_dot = r (w_R - w_L) / d from the change
 * of the counts over the sample.
 */
/* The first sample's plausibility window: the accelerometer's tilt is taken as the start where the
 * reading's magnitude in the x-z plane is within (TWDDR_G_LOW g0, TWDDR_G_HIGH g0), else 0 rad. */
#define TWDDR_G_LOW ((twddr_real)0.8)
#define TWDDR_G_HIGH ((twddr_real)1.2)
typedef struct {
    /* configuration */
    twddr_real a;           /* tau / (tau + T_s) [-] */
    twddr_real ts;          /* T_s [s] */
    twddr_real tau_a;       /* acceleration filter time constant [s] (0: off) */
    twddr_real count_rad;   /* encoder count [rad] */
    twddr_real r;           /* wheel radius [m] */
    twddr_real d;           /* track width [m] */
    twddr_real g0;          /* standard gravity [m/s^2] (the first sample's plausibility test) */
    twddr_real gyro_max;    /* gyro full scale [rad/s] (0: no full-scale test of the gyro) */
    twddr_real accel_max;   /* accelerometer full scale [m/s^2] (0: no full-scale test of it) */
    int persist_samples;    /* a fault when, this many samples in a row [samples], a reading stays at its full
                             * scale (|x| >= max: clipped; a shorter clip, a hard manoeuvre, is no fault) or
                             * the gyro's three readings repeat bit for bit (stuck; a real gyro's noise moves
                             * its LSB every sample); 0: neither test */
    int counter_bits;       /* width of the hardware encoder counters [bits], 1..32: pass the counter's
                             * reading as it is, the difference is taken modulo 2^bits (a counter that wraps
                             * needs no care, up to 2^(bits-1) counts per sample); 0: counts that never wrap
                             * (the full 64-bit difference) */
    /* state */
    twddr_real alpha;       /* pitch estimate [rad] */
    twddr_real v_lp;        /* low-passed speed [m/s], valid when has_v_lp */
    int has_v_lp;           /* 1: v_lp holds a value (set on the first sample when tau_a > 0) [-] */
    int started;            /* 0 before the first sample [-] */
    int64_t prev_counts[2]; /* counts of the last sample [counts] */
    twddr_real gyro_last[3];/* the last gyro readings (the stuck test) [rad/s] */
    int gyro_same;          /* samples in a row with those readings [samples] */
    int clip_same;          /* samples in a row with a reading at full scale [samples] */
    twddr_fault fault;      /* latched fault (out = NaN until twddr_estimator_reset) */
} twddr_estimator;

/* The derived field a = tau / (tau + T_s) from the pitch filter's time constant tau [s] (estimators.py
 * ComplementaryFilter), e->ts set before the call; then the reset. Returns 0, or -1 for tau <= 0 or
 * T_s <= 0. */
int twddr_estimator_init(twddr_estimator *e, twddr_real tau);
/* Before a run (and to recover from a fault): the state and the fault cleared. */
void twddr_estimator_reset(twddr_estimator *e);
/* One sample: gyro[3] [rad/s], accel[3] [m/s^2], counts[2] -> out[5] = {alpha_hat [rad],
 * v_hat [m/s], theta_dot_hat [rad/s], w_L, w_R [rad/s, wheel rates relative to the body]}; index
 * with TWDDR_EST_*. A bad reading (not finite; clipped or stuck for persist_samples) or T_s not > 0 latches
 * e->fault: out = NaN, the state untouched, until the reset. */
void twddr_estimator_update(twddr_estimator *e, const twddr_real gyro[3], const twddr_real accel[3],
                            const int64_t counts[2], twddr_real out[5]);

/* ---------------------------------------------------------------------------- LQR
 * The discrete LQR with integral action (controllers/lqr.py, LQR.update), u = N_u W r - K x:
 *   x = (alpha, v - b_v v_sp, theta_dot - b_w theta_dot_sp, alpha_dot, z_v, z_w),
 *   (u_L, u_R) = (nl . r - kl . x, nr . r - kr . x), r = (v_sp, theta_dot_sp),
 *   z_v += T_s (v_sp - v), z_w += T_s (theta_dot_sp - theta_dot) (forward Euler);
 * the commands are wheel torques [N m] (voltage = 0) or armature voltages [V] (voltage = 1).
 * Saturation as the cascade's, balance first: u = u_L + u_R clipped to what the two wheels give
 * (the torque limit and/or this sample's per-wheel intervals), then phi = u_R - u_L to what is
 * left; anti-windup by conditional integration: an integrator's increment is dropped in a sample
 * in which a command was cut if it would push the demanded u or phi further the way it was cut.
 */
typedef struct {
    /* configuration */
    twddr_real kl[6];       /* row tau_L (or V_L) of K, columns alpha, v, theta_dot, alpha_dot, z_v, z_w
                             * [N m (or V) per rad, m/s, rad/s, rad/s, m, rad] */
    twddr_real kr[6];       /* row tau_R (or V_R) of K, same columns */
    twddr_real bv, bw;      /* set-point weights b_v, b_w in the speed and yaw-rate states [-] */
    twddr_real nl[2], nr[2];/* the set points' direct path b * N_u per wheel: (b_v N_u[.][0], b_w N_u[.][1])
                             * [N m (or V) per m/s, per rad/s] */
    twddr_real ts;          /* T_s [s] */
    int voltage;            /* 1: the commands are voltages (the torque limit does not apply to them) */
    int has_torque_limit;   /* 1: per-wheel limit torque_limit applies (torque commands) */
    twddr_real torque_limit;/* tau_max [N m] (for voltage commands: the motor driver's, twddr_motor_command_lqr) */
    int has_dv_max;         /* 1: slew-limit the speed set point */
    twddr_real dv_max;      /* a_ref T_s [m/s per sample] */
    /* state */
    twddr_real v_ref;       /* the (slew-limited) speed set point of the last sample [m/s] */
    twddr_real z_v;         /* integral of the speed error [m] */
    twddr_real z_w;         /* integral of the yaw-rate error [rad] */
    twddr_real u, phi;      /* last applied u = u_L + u_R, phi = u_R - u_L [N m or V] */
    int saturated;          /* 1: a command was clipped in the last sample */
    twddr_fault fault;      /* latched fault (zero commands until twddr_lqr_reset) */
} twddr_lqr;

/* Start a run: integrators cleared, the speed set point's slew from v [m/s]; clears the fault. Returns
 * 0, or -1 if v is not finite (fault latched, v_ref = 0). */
int twddr_lqr_reset(twddr_lqr *c, twddr_real alpha, twddr_real v, twddr_real theta_dot);
/* One sample -> cmd[0] = u_L, cmd[1] = u_R (torques [N m] or voltages [V]). alpha_dot [rad/s]: the
 * pitch rate (exact or estimated). wheel_bounds: NULL, or this sample's intervals
 * {lo_L, hi_L, lo_R, hi_R} in the commands' unit, applied within the torque limit. A non-finite
 * input, or T_s not > 0, latches c->fault: cmd = {0, 0} until the reset (a voltage LQR: through
 * twddr_motor_command_lqr, the voltages of zero torque instead). */
void twddr_lqr_update(twddr_lqr *c, twddr_real v_ref, twddr_real theta_dot_ref, twddr_real alpha,
                      twddr_real v, twddr_real theta_dot, twddr_real alpha_dot, const twddr_real *wheel_bounds,
                      twddr_real cmd[2]);
/* bounds[4] = {lo_L, hi_L, lo_R, hi_R} [V]: the supply's voltages within those that keep the wheel torque
 * inside +-torque_limit at the relative rates w_l, w_r [rad/s] when has_limit (motor_driver.py
 * voltage_bounds; where that cannot be met, the supply's bound nearest to it). */
void twddr_motor_voltage_bounds(const twddr_motor_driver *m, twddr_real w_l, twddr_real w_r, int has_limit,
                                twddr_real torque_limit, twddr_real bounds[4]);
/* One sample of the LQR through the motors: out[4] = {tau_L, tau_R, V_L, V_R} (motor_driver.py sampler):
 * a torque LQR gets the torque intervals and its torques become voltages (as twddr_motor_command); a
 * voltage LQR gets twddr_motor_voltage_bounds and the torques are the motor law's at w_l, w_r. */
void twddr_motor_command_lqr(const twddr_motor_driver *m, twddr_lqr *c, twddr_real v_sp, twddr_real theta_dot_sp,
                             twddr_real alpha, twddr_real v, twddr_real theta_dot, twddr_real alpha_dot,
                             twddr_real w_l, twddr_real w_r, twddr_real out[4]);

/* ------------------------------------------------------ steady-state Kalman filter
 * The fixed-gain filter of controllers/estimators.py (SteadyKalman) as closedloop/sensors.py
 * (SensedLoop._kalman) runs it; states (alpha [rad], alpha_dot [rad/s], v [m/s], theta_dot [rad/s],
 * gyro_bias_y [rad/s]), measurements y = (gyro_y [rad/s], accel_x [m/s^2], w_L, w_R [rad/s, the
 * encoders' wheel rates relative to the body]), inputs the two wheel commands held over the sample
 * before (torques [N m], or a motor robot's voltages [V]):
 *   update:  e = y - C x - D u_prev,  x_hat = x + L e     (x the prediction x_{k|k-1})
 *   predict: x = A x_hat + B u,  u_prev = u.
 * Each matrix-vector product sums its row left to right, s = a_0 b_0 + a_1 b_1 + ... (the Python
 * filter's order, a plain loop, not a BLAS kernel's: bit for bit the same in the double build).
 * The first sample starts from the accelerometer's tilt (where it reads about g), the gyro's
 * pitch rate, the encoders' speed and yaw rate and no bias, without a prediction.
 */
#define TWDDR_KALMAN_NX 5
#define TWDDR_KALMAN_NY 4
#define TWDDR_KALMAN_NU 2
typedef struct {
    /* configuration (the design of linear/estimation.py, KalmanGain; row-major) */
    /* Entry (i, j) of each matrix is [unit of row i's quantity / unit of column j's], the quantities:
     * states (alpha [rad], alpha_dot [rad/s], v [m/s], theta_dot [rad/s], gyro_bias_y [rad/s]),
     * measurements (gyro_y [rad/s], accel_x [m/s^2], w_L [rad/s], w_R [rad/s]), inputs ([N m] or [V]). */
    twddr_real A[TWDDR_KALMAN_NX * TWDDR_KALMAN_NX]; /* discrete state matrix [state i / state j] */
    twddr_real B[TWDDR_KALMAN_NX * TWDDR_KALMAN_NU]; /* discrete input matrix [state i / input j] */
    twddr_real C[TWDDR_KALMAN_NY * TWDDR_KALMAN_NX]; /* measurement matrix [measurement i / state j] */
    twddr_real D[TWDDR_KALMAN_NY * TWDDR_KALMAN_NU]; /* the held input's part [measurement i / input j] */
    twddr_real L[TWDDR_KALMAN_NX * TWDDR_KALMAN_NY]; /* filter gain P C^T (C P C^T + R)^-1 [state i / measurement j] */
    twddr_real ts;          /* T_s [s] */
    twddr_real count_rad;   /* encoder count [rad] */
    twddr_real r;           /* wheel radius [m] */
    twddr_real d;           /* track width [m] */
    twddr_real g0;          /* standard gravity [m/s^2] (the first sample's plausibility test) */
    twddr_real gyro_max;    /* gyro full scale [rad/s] (0: no test), as twddr_estimator's */
    twddr_real accel_max;   /* accelerometer full scale [m/s^2] (0: no test) */
    int persist_samples;    /* the clipped and stuck tests [samples] (0: neither), as twddr_estimator's */
    int counter_bits;       /* encoder counter width [bits] (0: counts that never wrap), as twddr_estimator's */
    /* state */
    twddr_real x[TWDDR_KALMAN_NX];   /* the prediction x_{k|k-1} [state units] */
    twddr_real u[TWDDR_KALMAN_NU];   /* the input of the last prediction [N m or V] */
    twddr_real est[TWDDR_KALMAN_NX]; /* the last estimate x_{k|k} [state units] */
    int started;            /* 0 before the first sample [-] */
    int64_t prev_counts[2]; /* counts of the last sample [counts] */
    twddr_real gyro_last[3];/* the last gyro readings (the stuck test) [rad/s] */
    int gyro_same;          /* samples in a row with those readings [samples] */
    int clip_same;          /* samples in a row with a reading at full scale [samples] */
    twddr_fault fault;      /* latched fault (out = NaN until twddr_kalman_reset) */
} twddr_kalman;

/* Before a run (and to recover from a fault): the state and the fault cleared. */
void twddr_kalman_reset(twddr_kalman *kf);
/* The filter alone: set the prediction to x0 and the held input to zero, the fault cleared (latched,
 * the prediction zeros, where x0 is not finite) (SteadyKalman.reset). */
void twddr_kalman_start(twddr_kalman *kf, const twddr_real x0[TWDDR_KALMAN_NX]);
/* The filter alone: correct with y -> est (SteadyKalman.update). A non-finite y (or result) latches
 * kf->fault and est = NaN, the state untouched; so does predict with a non-finite u. */
void twddr_kalman_correct(twddr_kalman *kf, const twddr_real y[TWDDR_KALMAN_NY], twddr_real est[TWDDR_KALMAN_NX]);
/* The filter alone: advance with the input u applied over the coming sample (SteadyKalman.predict). */
void twddr_kalman_predict(twddr_kalman *kf, const twddr_real u[TWDDR_KALMAN_NU]);
/* One sample as the firmware runs it: gyro[3] [rad/s], accel[3] [m/s^2], counts[2], the wheel commands
 * held over the sample before u_before[2] (ignored on the first sample) -> out[6] = {alpha_hat [rad],
 * v_hat [m/s], theta_dot_hat [rad/s], w_L, w_R [rad/s], alpha_dot_hat [rad/s]} (TWDDR_EST_*). Faults
 * as twddr_estimator_update's (a non-finite held command too): out = NaN until twddr_kalman_reset. */
void twddr_kalman_update(twddr_kalman *kf, const twddr_real gyro[3], const twddr_real accel[3],
                         const int64_t counts[2], const twddr_real u_before[2], twddr_real out[6]);

#ifdef __cplusplus
}
#endif

#endif /* TWDDR_CONTROL_H */
