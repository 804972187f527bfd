/* twddr_loop.h: the whole closed loop of twddr_gen.closedloop.engine.simulate in C, one call per run.
 *
 * The simulation side (not firmware): the controller of twddr_control.h (cascade or LQR, planner,
 * command delay, motor driver, complementary or Kalman estimator) closed around the generated plant
 * (generated/twddr_model.h: twddr_rk4_step_k or twddr_motor_rk4_step_k on the constants of
 * twddr_constants / twddr_motor_constants, computed once per run; n_sub RK4 steps per control
 * interval, inputs held: zero-order hold). The ground forces and wheel loads at each sample come
 * from the RK4 step's first stage (twddr_reactions_k), as the loop runs. Everything random or time-dependent is
 * computed by Python before the run and passed in as arrays: the disturbances sampled at the
 * interval midpoints, the target positions at the sample times, the IMU's noise and bias
 * draws (the same NumPy draws the Python loop adds), so both loops see the same numbers.
 *
 * Logs go into arrays the caller owns (NULL where not wanted, see each field). A run ends
 * early when |alpha| > pi/2 (TWDDR_FELL) or a state stops being finite (TWDDR_NON_FINITE):
 * `end` is then the number of completed intervals, as the Python loop reports it. A configuration
 * twddr_loop_start refuses (a delay out of range) leaves reason TWDDR_REFUSED and runs nothing.
 * No allocation, no globals, no I/O.
 */
#ifndef TWDDR_LOOP_H
#define TWDDR_LOOP_H

#include <stdint.h>

#include "twddr_control.h"
#include "twddr_model.h"

#ifdef __cplusplus
extern "C" {
#endif

#define TWDDR_RUNNING 0     /* not finished, or completed every interval */
#define TWDDR_FELL 1        /* |alpha| > pi/2 */
#define TWDDR_NON_FINITE 2  /* a state not finite */
#define TWDDR_REFUSED 3     /* twddr_loop_start refused the configuration (delay.samples out of range): no interval runs */

#define TWDDR_PLANT_TORQUE 0 /* inputs tau_L, tau_R, F_d, tau_d */
#define TWDDR_PLANT_MOTOR 1  /* inputs V_L, V_R, F_d, tau_d (motor-driven model) */

#define TWDDR_CONTROLLER_CASCADE 0 /* the cascade of Fig. 9 (field cascade) */
#define TWDDR_CONTROLLER_LQR 1     /* the LQR (field lqr) */

#define TWDDR_ESTIMATOR_COMPLEMENTARY 0 /* field estimator */
#define TWDDR_ESTIMATOR_KALMAN 1        /* field kalman */

typedef struct {
    /* ------------------------------------------------------------ configuration */
    int n;                  /* control intervals of the run */
    int n_sub;              /* RK4 steps per interval */
    double h;               /* RK4 step [s] = T_s / n_sub */
    double ts;              /* control period T_s [s] */
    int plant;              /* TWDDR_PLANT_* */
    double p[TWDDR_NP];     /* robot parameters (model.param_vector) */
    double motor[TWDDR_NM]; /* motor constants (model.motor_vector), motor plant only */
    int has_planner;        /* 1: set points from the planner and `target`; 0: v_ref, theta_dot_ref */
    double v_ref;           /* constant speed set point [m/s] */
    double theta_dot_ref;   /* constant yaw-rate set point [rad/s] */
    int sensed;             /* 1: the loops read the estimator (sensors simulated); 0: exact states */
    double imu_height;      /* IMU height on the body axis above the axle [m] */
    double gyro_lsb, gyro_full_scale;   /* [rad/s] (lsb 0: no quantization) */
    double accel_lsb, accel_full_scale; /* [m/s^2] */
    double count_rad;       /* encoder count [rad] */
    double mu;              /* friction coefficient of the slip ratio [-] */
    int controller;         /* TWDDR_CONTROLLER_*: which of cascade and lqr runs */
    twddr_cascade cascade;  /* the controller (configuration filled; reset by twddr_loop_start) */
    twddr_lqr lqr;          /* the controller when controller is TWDDR_CONTROLLER_LQR */
    int estimator_kind;     /* TWDDR_ESTIMATOR_* (sensed only) */
    twddr_kalman kalman;    /* sensed, estimator_kind TWDDR_ESTIMATOR_KALMAN */
    twddr_planner planner;  /* used when has_planner */
    twddr_delay delay;      /* command delay (samples 0: none) */
    twddr_motor_driver driver; /* motor plant only */
    twddr_estimator estimator; /* sensed only */
    /* ------------------------------------------------- inputs (caller's arrays) */
    const double *target;   /* [n][2] target position at t_k [m] (has_planner) */
    const double *f_d;      /* [n] F_d at the interval midpoints [N] */
    const double *tau_d;    /* [n] tau_d at the interval midpoints [N m] */
    const double *gyro_bias;  /* [n][3] gyro bias [rad/s] (sensed) */
    const double *gyro_noise; /* [n][3] gyro white noise [rad/s] (sensed) */
    const double *accel_bias; /* [3] accelerometer turn-on bias [m/s^2] (sensed) */
    const double *accel_noise;/* [n][3] accelerometer white noise [m/s^2] (sensed) */
    /* --------------------------------------------------- logs (caller's arrays) */
    double *states;         /* [n+1][7] states; row 0 = x0, set by the caller */
    double *inputs;         /* [n][4] the plant's held inputs (torques, or a motor run's voltages) */
    double *t;              /* [n+1] sample times k * ts [s] (NULL: skip) */
    double *torques;        /* [n][2] commanded wheel torques [N m] (motor plant; NULL otherwise) */
    double *v_sp;           /* [n] speed set point [m/s] */
    double *theta_dot_sp;   /* [n] yaw-rate set point [rad/s] */
    double *theta_des;      /* [n] desired yaw [rad] (NaN without planner) */
    double *alpha_ref;      /* [n] pitch set point [rad] */
    double *alpha_hat, *v_hat, *theta_dot_hat; /* [n] estimates (sensed; else NULL) */
    double *alpha_dot_hat;  /* [n] pitch-rate estimate [rad/s]: the Kalman filter's, else the gyro's (sensed) */
    double *imu;            /* [n][6] IMU reports (sensed; else NULL) */
    int64_t *counts;        /* [n][2] encoder counts (sensed; else NULL) */
    double *forces;         /* [n][3] constraint forces [N] (at each step; NULL: skip) */
    double *loads;          /* [n][2] wheel loads [N] (at each step; NULL: skip) */
    double *currents;       /* [n][2] armature currents [A] (motor plant; NULL: skip) */
    double *ratio;          /* [n][2] horizontal force over mu times the load per wheel (engine.wheel_slip_ratio;
                             * needs forces and loads; NULL: skip) */
    uint8_t *flags;         /* [n] per sample (NULL: skip): bit 0 saturated (a wheel torque at
                             * the torque limit, or a motor's voltage at V_max to 1e-9 of it), bit 1 slipped (a
                             * ratio above 1; needs ratio), bit 2 lifted (a load below 0; needs loads) */
    double torque_limit;    /* the saturation test's limit [N m] (0: none) */
    double v_max;           /* the saturation test's supply voltage [V] (motor plant) */
    /* ------------------------------------------------------------------ state */
    int k;                  /* next interval to run */
    int end;                /* completed intervals */
    int reason;             /* TWDDR_RUNNING, TWDDR_FELL, TWDDR_NON_FINITE, TWDDR_REFUSED */
    double phi[2];          /* the wheels' angles relative to the body, integrated [rad] */
    double phid[2];         /* their rates at the last sample [rad/s] */
    double *constants;      /* [twddr_loop_constants_size()] the caller's scratch: the plant's constants
                             * (twddr_constants or twddr_motor_constants), filled by twddr_loop_start */
    double trig[4];         /* sin, cos of alpha and theta of the state at k (twddr_rk4_step_k's carry) */
} twddr_loop;

/* sizeof(twddr_loop) (the Python side checks its mirror of the struct against it). */
int twddr_loop_size(void);
/* The length of the constants array (the larger of TWDDR_NK and TWDDR_MOTOR_NK). */
int twddr_loop_constants_size(void);
/* Reset the controller from the initial state (row 0 of states) and the run's state. */
void twddr_loop_start(twddr_loop *L);
/* Run intervals until k_stop (or the end of the run, or a fall); returns L->reason. */
int twddr_loop_advance(twddr_loop *L, int k_stop);
/* A batch: start and advance to the end each of count runs; returns how many fell or
 * stopped non-finite. */
int twddr_loop_batch(twddr_loop *runs, int count);

#ifdef __cplusplus
}
#endif

#endif /* TWDDR_LOOP_H */
