/* twddr_control.c: see twddr_control.h. Each function follows its Python reference line by
 * line (the same operations in the same order), so the double build reproduces it. */
#include "twddr_control.h"

#include <math.h>

/* -ffast-math (-Ofast) lets the compiler assume no NaN and no infinity (it removes the isfinite
 * tests every update relies on) and reassociate (it removes the exact rounding of round_even). */
#if defined(__FAST_MATH__)
#error "twddr_control.c needs IEEE arithmetic: build without -ffast-math/-Ofast (-fno-math-errno alone is fine)"
#endif

/* libm chosen from the type (twddr_control.h: TWDDR_REAL_KIND) */
#if TWDDR_REAL_KIND == 1
#define R_ATAN2 atan2f
#define R_SIN sinf
#define R_HYPOT hypotf
#define R_SQRT sqrtf
#define R_COS cosf
#define R_FABS fabsf
#define R_REMAINDER remainderf
#define R_NEARBYINT nearbyintf
#define R_NAN ((float)NAN)
#define ROUND_SHIFT 12582912.0f /* 1.5 * 2^23 */
#define ROUND_EXACT_BELOW 4194304.0f /* 2^22 */
#elif TWDDR_REAL_KIND == 2
#define R_ATAN2 atan2
#define R_SIN sin
#define R_HYPOT hypot
#define R_SQRT sqrt
#define R_COS cos
#define R_FABS fabs
#define R_REMAINDER remainder
#define R_NEARBYINT nearbyint
#define R_NAN ((double)NAN)
#define ROUND_SHIFT 6755399441055744.0 /* 1.5 * 2^52 */
#define ROUND_EXACT_BELOW 2251799813685248.0 /* 2^51 */
#else
#error "twddr_control.c: TWDDR_REAL must be float or double"
#endif
#define FIN(x) isfinite(x)

#define TWDDR_PI ((twddr_real)3.14159265358979323846)
#define TWO_PI ((twddr_real)6.28318530717958647692)
#define INV_TWO_PI ((twddr_real)(1.0 / 6.28318530717958647692)) /* planner.py _INV_TWO_PI */
/* Loop signs of controllers/cascade.py */
#define PITCH_SIGN ((twddr_real)-1.0)
#define VELOCITY_SIGN ((twddr_real)1.0)
#define YAW_RATE_SIGN ((twddr_real)1.0)

int twddr_control_real_size(void) { return (int)sizeof(twddr_real); }

/* ---------------------------------------------------------------------------- faults */
/* Latch `bad` (nonzero) at sample `index` unless a fault is latched already. */
static void fault_latch(twddr_fault *f, uint32_t bad, uint32_t index)
{
    if (bad && !f->flags) {
        f->flags = bad;
        f->sample = index;
    }
}

/* Count one update and latch `bad` at its index; returns 1 while a fault is latched. */
static int fault_count(twddr_fault *f, uint32_t bad)
{
    uint32_t k = f->samples;
    if (k != UINT32_MAX) f->samples = k + 1u;
    fault_latch(f, bad, k);
    return f->flags != 0u;
}

/* The index of the update just counted (for a fault found in its results). */
static uint32_t fault_this(const twddr_fault *f) { return f->samples == UINT32_MAX ? UINT32_MAX : f->samples - 1u; }

static void fault_clear(twddr_fault *f)
{
    f->flags = 0u;
    f->sample = 0u;
    f->samples = 0u;
}

/* ------------------------------------------------------------------------------ PID */
int twddr_pid_init(twddr_pid *pid, twddr_real kp, twddr_real ki, twddr_real kd, twddr_real tf, twddr_real b,
                   twddr_real ts, twddr_real tt, int has_limits, twddr_real lo, twddr_real hi, int mode)
{
    if (!(FIN(kp) && FIN(ki) && FIN(kd) && tf >= 0 && FIN(tf) && b >= 0 && b <= 1 && ts > 0 && FIN(ts)
          && FIN(tt) && (!has_limits || lo < hi) && mode >= TWDDR_AW_NONE && mode <= TWDDR_AW_CLAMPING))
        return -1;
    if (!(tt > 0)) { /* pid.py default_tracking_time */
        if (ki != 0 && kd != 0) tt = R_SQRT(R_FABS(kd / ki));
        else if (ki != 0 && kp != 0) tt = R_FABS(kp / ki);
        else tt = ts;
        tt = tt > ts ? tt : ts; /* max(tt, ts) */
    } else if (tt < ts) {
        return -1;
    }
    pid->kp = kp;
    pid->one_minus_b = 1 - b;
    pid->ki_ts = ki * ts;
    pid->d_keep = tf / (tf + ts);
    pid->d_gain = kd / (tf + ts);
    pid->ts_over_tt = ts / tt;
    pid->has_limits = has_limits ? 1 : 0;
    pid->lo = has_limits ? lo : 0;
    pid->hi = has_limits ? hi : 0;
    pid->mode = mode;
    twddr_pid_reset(pid, 0);
    pid->has_y_prev = 0;
    return 0;
}

void twddr_pid_reset(twddr_pid *pid, twddr_real measurement)
{
    int ok = FIN(measurement);
    pid->derivative = 0;
    pid->y_prev = ok ? measurement : 0;
    pid->has_y_prev = ok;
    pid->integral = 0;
    pid->raw_p = 0;
    pid->raw_i = pid->integral;
    pid->raw_d = 0;
    pid->raw_v = 0;
    pid->raw_u = 0;
    pid->refused = 0;
}

twddr_real twddr_pid_update(twddr_pid *pid, twddr_real setpoint, twddr_real measurement)
{
    twddr_real r = setpoint, y = measurement;
    twddr_real yp, e, p, d, i, v, u, di, ni;
    pid->refused = 1;
    if (!(FIN(r) && FIN(y))) return 0; /* nothing stored */
    yp = pid->has_y_prev ? pid->y_prev : y;
    e = r - y;
    p = pid->kp * (e - pid->one_minus_b * r);
    d = pid->d_keep * pid->derivative - pid->d_gain * (y - yp);
    i = pid->integral;
    v = p + i + d;
    u = v;
    if (pid->has_limits) { /* min(max(v, lo), hi); a NaN cannot reach here (checked below anyway) */
        u = v > pid->lo ? v : pid->lo;
        u = u < pid->hi ? u : pid->hi;
    }
    di = pid->ki_ts * e;
    if (pid->mode == TWDDR_AW_BACK_CALCULATION) {
        di += pid->ts_over_tt * (u - v);
    } else if (pid->mode == TWDDR_AW_CLAMPING) {
        if (u != v && di * (v - u) > 0) di = 0;
    }
    ni = i + di;
    if (!(FIN(v) && FIN(d) && FIN(ni))) return 0; /* a result not finite: nothing stored */
    pid->refused = 0;
    pid->integral = ni;
    pid->derivative = d;
    pid->y_prev = y;
    pid->has_y_prev = 1;
    pid->raw_p = p;
    pid->raw_i = i;
    pid->raw_d = d;
    pid->raw_v = v;
    pid->raw_u = u;
    return u;
}

int twddr_pid_hold_integral(twddr_pid *pid, twddr_real direction)
{
    if ((pid->integral - pid->raw_i) * direction > 0) {
        pid->integral = pid->raw_i;
        return 1;
    }
    return 0;
}

void twddr_pid_track(twddr_pid *pid, twddr_real applied)
{
    if (applied == pid->raw_u || !FIN(applied)) return;
    if (pid->mode == TWDDR_AW_BACK_CALCULATION) {
        pid->integral += pid->ts_over_tt * (applied - pid->raw_u);
    } else if (pid->mode == TWDDR_AW_CLAMPING) {
        twddr_real di = pid->integral - pid->raw_i;
        if (di * (pid->raw_v - applied) > 0) pid->integral = pid->raw_i;
    }
    pid->raw_u = applied;
}

/* -------------------------------------------------------------------------- cascade */
int twddr_cascade_reset(twddr_cascade *c, twddr_real alpha, twddr_real v, twddr_real theta_dot)
{
    uint32_t bad = (FIN(alpha) ? 0u : TWDDR_FAULT_ALPHA) | (FIN(v) ? 0u : TWDDR_FAULT_V)
                   | (FIN(theta_dot) ? 0u : TWDDR_FAULT_THETA_DOT);
    twddr_pid_reset(&c->pitch, alpha);
    twddr_pid_reset(&c->velocity, v);
    twddr_pid_reset(&c->yaw_rate, theta_dot);
    c->v_ref = FIN(v) ? v : 0;
    c->alpha_ref = 0;
    c->u = 0;
    c->phi = 0;
    c->saturated = 0;
    fault_clear(&c->fault);
    fault_latch(&c->fault, bad, 0u);
    return bad ? -1 : 0;
}

static twddr_real rmax(twddr_real a, twddr_real b) { return b > a ? b : a; } /* Python max(a, b) */
static twddr_real rmin(twddr_real a, twddr_real b) { return b < a ? b : a; } /* Python min(a, b) */

/* Python min(max(x, lo), hi) for lo <= hi, written so that a NaN gives lo, never itself */
static twddr_real clip(twddr_real x, twddr_real lo, twddr_real hi) { return x >= lo ? (x > hi ? hi : x) : lo; }

static int ts_ok(twddr_real ts) { return ts > 0 && FIN(ts); }

/* Every one of the n values finite (one test per value). */
static int all_finite(const twddr_real *x, int n)
{
    int i, ok = 1;
    for (i = 0; i < n; ++i) ok &= FIN(x[i]) ? 1 : 0;
    return ok;
}

/* cascade.py _share_torque */
static void share_torque(twddr_real u, twddr_real phi, twddr_real limit, twddr_real *u_s, twddr_real *phi_s)
{
    twddr_real both = 2 * limit;
    twddr_real us = clip(u, -both, both);
    twddr_real left = both - R_FABS(us);
    *phi_s = clip(phi, -left, left);
    *u_s = us;
}

/* cascade.py _share_within */
static void share_within(twddr_real u, twddr_real phi, twddr_real lo_l, twddr_real hi_l, twddr_real lo_r,
                         twddr_real hi_r, twddr_real *u_s, twddr_real *phi_s)
{
    twddr_real u_lo = lo_l + lo_r, u_hi = hi_l + hi_r;
    twddr_real us = clip(u, u_lo, u_hi);
    twddr_real p_lo = rmax(us - 2 * hi_l, 2 * lo_r - us);
    twddr_real p_hi = rmin(us - 2 * lo_l, 2 * hi_r - us);
    *phi_s = clip(phi, p_lo, p_hi);
    *u_s = us;
}

/* cascade.py _intersect */
static void intersect(twddr_real lo, twddr_real hi, int has_lim, twddr_real lim, twddr_real *a_out,
                      twddr_real *b_out)
{
    twddr_real a, b;
    if (!has_lim) {
        *a_out = lo;
        *b_out = hi;
        return;
    }
    a = rmax(lo, -lim);
    b = rmin(hi, lim);
    if (a > b) a = b = (hi < -lim ? hi : lo);
    *a_out = a;
    *b_out = b;
}


void twddr_cascade_update(twddr_cascade *c, twddr_real v_ref, twddr_real theta_dot_ref, twddr_real alpha,
                          twddr_real v, twddr_real theta_dot, const twddr_real *wheel_bounds,
                          twddr_real tau[2])
{
    twddr_real alpha_ref, u, phi, tau_l, tau_r, u_dem = 0;
    int clipped = 0;
    uint32_t bad = ((FIN(v_ref) && FIN(theta_dot_ref)) ? 0u : TWDDR_FAULT_SETPOINT)
                   | (FIN(alpha) ? 0u : TWDDR_FAULT_ALPHA) | (FIN(v) ? 0u : TWDDR_FAULT_V)
                   | (FIN(theta_dot) ? 0u : TWDDR_FAULT_THETA_DOT)
                   | ((wheel_bounds && !all_finite(wheel_bounds, 4)) ? TWDDR_FAULT_BOUNDS : 0u);
    if (fault_count(&c->fault, bad)) goto safe;
    if (c->has_dv_max) {
        twddr_real prev = c->v_ref, dv = c->dv_max;
        v_ref = clip(v_ref, prev - dv, prev + dv);
        c->v_ref = v_ref;
    }
    alpha_ref = c->velocity_loop ? VELOCITY_SIGN * twddr_pid_update(&c->velocity, v_ref, v) : 0;
    u = PITCH_SIGN * twddr_pid_update(&c->pitch, alpha_ref, alpha);
    phi = c->yaw_rate_loop ? YAW_RATE_SIGN * twddr_pid_update(&c->yaw_rate, theta_dot_ref, theta_dot) : 0;
    tau_l = (twddr_real)0.5 * (u - phi);
    tau_r = (twddr_real)0.5 * (u + phi);
    if (c->pitch.refused || (c->velocity_loop && c->velocity.refused) || (c->yaw_rate_loop && c->yaw_rate.refused)
        || !(FIN(tau_l) && FIN(tau_r))) {
        fault_latch(&c->fault, TWDDR_FAULT_STATE, fault_this(&c->fault));
        goto safe;
    }
    c->alpha_ref = alpha_ref;
    if (wheel_bounds) {
        twddr_real lo_l, hi_l, lo_r, hi_r;
        intersect(wheel_bounds[0], wheel_bounds[1], c->has_torque_limit, c->torque_limit, &lo_l, &hi_l);
        intersect(wheel_bounds[2], wheel_bounds[3], c->has_torque_limit, c->torque_limit, &lo_r, &hi_r);
        if (tau_l > hi_l || tau_l < lo_l || tau_r > hi_r || tau_r < lo_r) {
            u_dem = u;
            share_within(u, phi, lo_l, hi_l, lo_r, hi_r, &u, &phi);
            tau_l = clip((twddr_real)0.5 * (u - phi), lo_l, hi_l);
            tau_r = clip((twddr_real)0.5 * (u + phi), lo_r, hi_r);
            clipped = 1;
        }
    } else if (c->has_torque_limit) {
        twddr_real lim = c->torque_limit;
        if (tau_l > lim || tau_l < -lim || tau_r > lim || tau_r < -lim) {
            u_dem = u;
            share_torque(u, phi, lim, &u, &phi);
            tau_l = clip((twddr_real)0.5 * (u - phi), -lim, lim);
            tau_r = clip((twddr_real)0.5 * (u + phi), -lim, lim);
            clipped = 1;
        }
    }
    if (clipped) {
        twddr_pid_track(&c->pitch, u / PITCH_SIGN);
        if (c->yaw_rate_loop) twddr_pid_track(&c->yaw_rate, phi / YAW_RATE_SIGN);
        if (c->velocity_loop && c->velocity_anti_windup) {
            twddr_real over = u_dem != u ? u_dem - u : u_dem;
            twddr_real towards = over > 0 ? 1 : (over < 0 ? -1 : 0);
            twddr_pid_hold_integral(&c->velocity, VELOCITY_SIGN * c->demand_sign * towards);
        }
        c->saturated = 1;
    } else {
        c->saturated = 0;
    }
    c->u = u;
    c->phi = phi;
    tau[0] = tau_l;
    tau[1] = tau_r;
    return;
safe: /* a latched fault: zero torque, no state moves */
    c->alpha_ref = 0;
    c->u = 0;
    c->phi = 0;
    c->saturated = 0;
    tau[0] = 0;
    tau[1] = 0;
}

/* -------------------------------------------------------------------------- planner */
/* Python's round(x) (to the nearest integer, ties to even) without a libm call where |x| is below
 * 2^51 (2^22 in float): adding and subtracting 1.5 * 2^ (mantissa bits) rounds in the default
 * rounding mode, exactly (without -ffast-math the compiler keeps both operations); nearbyint above.
 * It is on the planner's dependency chain every sample. */
static twddr_real round_even(twddr_real x)
{
    if (R_FABS(x) < ROUND_EXACT_BELOW) {
        const twddr_real shifted = x + ROUND_SHIFT; /* the assignment rounds to twddr_real (C99) */
        return shifted - ROUND_SHIFT;
    }
    return R_NEARBYINT(x);
}

int twddr_planner_init(twddr_planner *pl, twddr_real rho_theta)
{
    if (!(pl->rho > 0 && FIN(pl->rho) && FIN(rho_theta)) || (pl->has_heading && !(pl->heading > 0))) return -1;
    pl->k_a = pl->v_far / pl->rho;
    pl->k_b = pl->rho * pl->k_a;
    pl->k_b_theta = R_FABS(rho_theta * pl->k_a_theta);
    pl->heading_scale = pl->has_heading ? (twddr_real)0.5 * TWDDR_PI / pl->heading : 0;
    return twddr_planner_reset(pl, 0);
}

int twddr_planner_reset(twddr_planner *pl, twddr_real theta0)
{
    int ok = FIN(theta0);
    pl->theta_des = ok ? theta0 : 0;
    fault_clear(&pl->fault);
    fault_latch(&pl->fault, ok ? 0u : TWDDR_FAULT_POSE, 0u);
    return ok ? 0 : -1;
}

void twddr_planner_step(twddr_planner *pl, twddr_real tx, twddr_real ty, twddr_real x, twddr_real y,
                        twddr_real theta, twddr_real v, twddr_real out[2])
{
    twddr_real ex = tx - x, ey = ty - y, n, v_sp, e_theta, w, kb, w_sp, theta_des = pl->theta_des;
    uint32_t bad = ((FIN(tx) && FIN(ty)) ? 0u : TWDDR_FAULT_SETPOINT)
                   | ((FIN(x) && FIN(y) && FIN(theta)) ? 0u : TWDDR_FAULT_POSE) | (FIN(v) ? 0u : TWDDR_FAULT_V);
    if (fault_count(&pl->fault, bad)) goto safe;
    n = R_SQRT(ex * ex + ey * ey);
    /* eq. (64), the magnitude of the field along the error, in closed form (as planner.py):
     * k_a n inside rho, k_b outside (eq. (62)); v_near, v_far for the cone of Fig. 7 */
    if (pl->soft) v_sp = n <= pl->rho ? pl->k_a * n : pl->k_b;
    else v_sp = n > pl->rho ? pl->v_far : (n > 0 ? pl->v_near : 0);
    if (v_sp > 0) { /* eq. (65)-(67): wind_up, the branch of atan2 nearest the previous value */
        twddr_real ang = R_ATAN2(ey, ex); /* the field is the error times a factor > 0 here */
        theta_des = ang + TWO_PI * round_even((theta_des - ang) * INV_TWO_PI);
    }
    e_theta = theta_des - theta; /* math.remainder(., 2 pi), exact; it is e itself for |e| <= pi */
    if (!(R_FABS(e_theta) <= TWDDR_PI)) e_theta = R_REMAINDER(e_theta, TWO_PI);
    w = pl->k_a_theta * e_theta;
    kb = pl->k_b_theta;
    w_sp = clip(w, -kb, kb);
    if (pl->has_heading) {
        twddr_real wid = pl->heading, a = R_FABS(e_theta);
        v_sp *= a < wid ? R_COS(a * pl->heading_scale) : 0; /* cos(pi/2 a / wid) */
    }
    if (pl->has_brake) v_sp = rmin(v_sp, R_SQRT(2 * pl->a_brake * n));
    if (pl->has_lat) {
        twddr_real cap = pl->a_lat / rmax(R_FABS(v), pl->v_floor);
        w_sp = clip(w_sp, -cap, cap);
    }
    if (!(FIN(v_sp) && FIN(w_sp) && FIN(theta_des))) {
        fault_latch(&pl->fault, TWDDR_FAULT_STATE, fault_this(&pl->fault));
        goto safe;
    }
    pl->theta_des = theta_des;
    out[0] = v_sp;
    out[1] = w_sp;
    return;
safe: /* stop and do not turn; theta_des held */
    out[0] = 0;
    out[1] = 0;
}

/* ---------------------------------------------------------------- command delay */
int twddr_delay_reset(twddr_delay *d, int samples)
{
    int i, j, ok = samples >= 0 && samples <= TWDDR_DELAY_MAX;
    d->samples = ok ? samples : 0; /* refused: no delay, never an index past the queue */
    d->head = 0;
    for (i = 0; i < TWDDR_DELAY_MAX; ++i)
        for (j = 0; j < TWDDR_DELAY_WIDTH; ++j) d->queue[i][j] = 0;
    return ok ? 0 : -1;
}

void twddr_delay_step(twddr_delay *d, twddr_real cmd[TWDDR_DELAY_WIDTH])
{
    int j;
    /* a struct not set by twddr_delay_reset (samples or head out of range) passes the command through */
    if (d->samples <= 0 || d->samples > TWDDR_DELAY_MAX || d->head < 0 || d->head >= d->samples) return;
    for (j = 0; j < TWDDR_DELAY_WIDTH; ++j) {
        twddr_real old = d->queue[d->head][j];
        d->queue[d->head][j] = cmd[j];
        cmd[j] = old;
    }
    d->head = (d->head + 1) % d->samples;
}

/* ----------------------------------------------------------------- motor driver */
void twddr_motor_torque_bounds(const twddr_motor_driver *m, twddr_real w_l, twddr_real w_r,
                               twddr_real bounds[4])
{
    twddr_real g = m->gain, e = m->emf, vm = m->v_max;
    twddr_real bl = e * w_l, br = e * w_r;
    bounds[0] = g * (-vm - bl);
    bounds[1] = g * (vm - bl);
    bounds[2] = g * (-vm - br);
    bounds[3] = g * (vm - br);
}

twddr_real twddr_motor_voltage(const twddr_motor_driver *m, twddr_real tau, twddr_real w)
{
    twddr_real v, vm = m->v_max;
    if (!(FIN(tau) && FIN(w))) return 0; /* 0 V: the motor short-circuited, braking */
    v = tau / m->gain + m->emf * w;
    return clip(v, -vm, vm);
}

void twddr_motor_command(const twddr_motor_driver *m, twddr_cascade *c, twddr_real v_sp,
                         twddr_real theta_dot_sp, twddr_real alpha, twddr_real v, twddr_real theta_dot,
                         twddr_real w_l, twddr_real w_r, twddr_real out[4])
{
    twddr_real bounds[4], tau[2];
    twddr_motor_torque_bounds(m, w_l, w_r, bounds);
    twddr_cascade_update(c, v_sp, theta_dot_sp, alpha, v, theta_dot, bounds, tau);
    out[0] = tau[0];
    out[1] = tau[1];
    out[2] = twddr_motor_voltage(m, tau[0], w_l);
    out[3] = twddr_motor_voltage(m, tau[1], w_r);
}

/* ------------------------------------------------------- complementary estimator */
int twddr_estimator_init(twddr_estimator *e, twddr_real tau)
{
    if (!(tau > 0 && FIN(tau) && ts_ok(e->ts))) return -1;
    e->a = tau / (tau + e->ts);
    twddr_estimator_reset(e);
    return 0;
}

void twddr_estimator_reset(twddr_estimator *e)
{
    e->alpha = 0;
    e->v_lp = 0;
    e->has_v_lp = 0;
    e->started = 0;
    e->prev_counts[0] = 0;
    e->prev_counts[1] = 0;
    e->gyro_last[0] = e->gyro_last[1] = e->gyro_last[2] = 0;
    e->gyro_same = 0;
    e->clip_same = 0;
    fault_clear(&e->fault);
}

/* The change of an encoder count from `before` to `now`. bits 1..32: a hardware counter of that width,
 * the difference taken modulo 2^bits and sign-extended, so a counter that wraps between two samples
 * gives its true step (|step| below 2^(bits-1) counts per sample), in 32-bit arithmetic only. bits 0:
 * the full 64-bit difference (counts that never wrap), converted in two 32-bit halves (hi 2^32 + lo:
 * one rounding, the conversion of the 64-bit value itself in the double build), so that no 64-bit
 * conversion helper (__aeabi_l2f, __aeabi_l2d) is needed either way. */
static twddr_real count_step(int64_t now, int64_t before, int bits)
{
    uint32_t d, mask;
    if (bits <= 0) {
        uint64_t d64 = (uint64_t)now - (uint64_t)before;
        uint32_t lo = (uint32_t)d64, hi = (uint32_t)(d64 >> 32);
        twddr_real h;
        if (hi != (lo & 0x80000000u ? 0xFFFFFFFFu : 0u)) { /* beyond 32 bits: hi 2^32 + lo, one rounding */
            h = hi <= 0x7FFFFFFFu ? (twddr_real)(int32_t)hi : -(twddr_real)(int32_t)(~hi) - 1;
            return h * (twddr_real)4294967296.0 + (twddr_real)lo;
        }
        d = lo; /* within 32 bits: converted as an int32_t, as below */
    } else {
        mask = bits >= 32 ? 0xFFFFFFFFu : ((1u << bits) - 1u);
        d = ((uint32_t)(uint64_t)now - (uint32_t)(uint64_t)before) & mask;
        if (d & ~(mask >> 1)) d |= ~mask; /* the sign bit of a bits-wide difference */
    }
    return d <= 0x7FFFFFFFu ? (twddr_real)(int32_t)d : -(twddr_real)(int32_t)(~d) - 1;
}

/* The wheels' rates relative to the body from two successive encoder counts (count_rad c [rad],
 * period ts [s]): zero at the first sample. Both estimators read the encoders through it. */
static void encoder_rates(const int64_t prev[2], const int64_t counts[2], int first, int bits, twddr_real c,
                          twddr_real ts, twddr_real *wl, twddr_real *wr)
{
    if (first) {
        *wl = (twddr_real)0 * c / ts; /* (counts - counts) c / ts, as the Python loop's */
        *wr = *wl;
        return;
    }
    *wl = count_step(counts[0], prev[0], bits) * c / ts;
    *wr = count_step(counts[1], prev[1], bits) * c / ts;
}

/* The readings' faults: not finite; at full scale (max > 0) or, for the gyro, repeating bit for bit,
 * `persist` samples in a row (persist > 0; the counts move on only for finite readings). */
static uint32_t reading_faults(const twddr_real gyro[3], const twddr_real accel[3], twddr_real gyro_max,
                               twddr_real accel_max, int persist, int started, twddr_real last[3], int *same,
                               int *clip_same)
{
    uint32_t bad = 0, clipped = 0;
    int i;
    if (!all_finite(gyro, 3)) bad |= TWDDR_FAULT_GYRO;
    if (!all_finite(accel, 3)) bad |= TWDDR_FAULT_ACCEL;
    if (persist <= 0 || bad) return bad;
    for (i = 0; i < 3; ++i) {
        if (gyro_max > 0 && !(R_FABS(gyro[i]) < gyro_max)) clipped |= TWDDR_FAULT_GYRO;
        if (accel_max > 0 && !(R_FABS(accel[i]) < accel_max)) clipped |= TWDDR_FAULT_ACCEL;
    }
    *clip_same = clipped ? (*clip_same < persist ? *clip_same + 1 : persist) : 0;
    if (*clip_same >= persist) bad |= clipped;
    {
        int repeat = started && gyro[0] == last[0] && gyro[1] == last[1] && gyro[2] == last[2];
        *same = repeat ? (*same < persist ? *same + 1 : persist) : 0;
    }
    for (i = 0; i < 3; ++i) last[i] = gyro[i];
    if (*same >= persist) bad |= TWDDR_FAULT_GYRO;
    return bad;
}

static void fill_nan(twddr_real *out, int n)
{
    int i;
    for (i = 0; i < n; ++i) out[i] = R_NAN;
}

void twddr_estimator_update(twddr_estimator *e, const twddr_real gyro[3], const twddr_real accel[3],
                            const int64_t counts[2], twddr_real out[5])
{
    twddr_real c = e->count_rad, ts = e->ts, wl, wr, v_hat, w_hat, ax = accel[0], az = accel[2], a, alpha;
    twddr_real v_lp = e->v_lp;
    int first = !e->started;
    uint32_t bad = (ts_ok(ts) ? 0u : TWDDR_FAULT_CONFIG)
                   | reading_faults(gyro, accel, e->gyro_max, e->accel_max, e->persist_samples, e->started,
                                    e->gyro_last, &e->gyro_same, &e->clip_same);
    if (fault_count(&e->fault, bad)) {
        fill_nan(out, 5);
        return;
    }
    encoder_rates(e->prev_counts, counts, first, e->counter_bits, c, ts, &wl, &wr);
    v_hat = e->r * ((twddr_real)0.5 * (wl + wr) + gyro[1]);
    alpha = e->alpha;
    if (e->tau_a > 0) { /* the forward acceleration off the accelerometer */
        twddr_real dv;
        if (!e->has_v_lp) v_lp = v_hat;
        v_lp += (ts / (e->tau_a + ts)) * (v_hat - v_lp);
        dv = (v_hat - v_lp) / e->tau_a;
        ax = ax - dv * R_COS(alpha);
        az = az - dv * R_SIN(alpha);
    }
    if (first) { /* start from the accelerometer's tilt where it reads about g */
        twddr_real g_read = R_HYPOT(ax, az);
        alpha = (TWDDR_G_LOW * e->g0 < g_read && g_read < TWDDR_G_HIGH * e->g0) ? R_ATAN2(-ax, az) : 0;
    }
    a = e->a;
    alpha = a * (alpha + ts * gyro[1]) + (1 - a) * R_ATAN2(-ax, az);
    w_hat = e->r * (wr - wl) / e->d;
    if (!(FIN(alpha) && FIN(v_hat) && FIN(w_hat) && FIN(v_lp) && FIN(wl) && FIN(wr))) {
        fault_latch(&e->fault, TWDDR_FAULT_STATE, fault_this(&e->fault));
        fill_nan(out, 5);
        return;
    }
    e->alpha = alpha;
    if (e->tau_a > 0) {
        e->v_lp = v_lp;
        e->has_v_lp = 1;
    }
    e->started = 1;
    e->prev_counts[0] = counts[0];
    e->prev_counts[1] = counts[1];
    out[TWDDR_EST_ALPHA] = alpha;
    out[TWDDR_EST_V] = v_hat;
    out[TWDDR_EST_THETA_DOT] = w_hat;
    out[TWDDR_EST_W_L] = wl;
    out[TWDDR_EST_W_R] = wr;
}

/* ---------------------------------------------------------------------------- LQR */
int twddr_lqr_reset(twddr_lqr *c, twddr_real alpha, twddr_real v, twddr_real theta_dot)
{
    uint32_t bad = FIN(v) ? 0u : TWDDR_FAULT_V;
    (void)alpha;
    (void)theta_dot;
    fault_clear(&c->fault);
    fault_latch(&c->fault, bad, 0u);
    c->v_ref = FIN(v) ? v : 0;
    c->z_v = 0;
    c->z_w = 0;
    c->u = 0;
    c->phi = 0;
    c->saturated = 0;
    return bad ? -1 : 0;
}

void twddr_lqr_update(twddr_lqr *c, twddr_real v_ref, twddr_real theta_dot_ref, twddr_real alpha,
                      twddr_real v, twddr_real theta_dot, twddr_real alpha_dot, const twddr_real *wheel_bounds,
                      twddr_real cmd[2])
{
    const twddr_real *kl = c->kl, *kr = c->kr;
    twddr_real ev, ew, zv = c->z_v, zw = c->z_w, ul, ur, u, phi, dzv, dzw;
    int has_lim = !c->voltage && c->has_torque_limit, clipped = 0;
    uint32_t bad = ((FIN(v_ref) && FIN(theta_dot_ref)) ? 0u : TWDDR_FAULT_SETPOINT)
                   | (FIN(alpha) ? 0u : TWDDR_FAULT_ALPHA) | (FIN(v) ? 0u : TWDDR_FAULT_V)
                   | (FIN(theta_dot) ? 0u : TWDDR_FAULT_THETA_DOT) | (FIN(alpha_dot) ? 0u : TWDDR_FAULT_ALPHA_DOT)
                   | ((wheel_bounds && !all_finite(wheel_bounds, 4)) ? TWDDR_FAULT_BOUNDS : 0u)
                   | (ts_ok(c->ts) ? 0u : TWDDR_FAULT_CONFIG);
    if (fault_count(&c->fault, bad)) goto safe;
    if (c->has_dv_max) {
        twddr_real prev = c->v_ref, dv = c->dv_max;
        v_ref = clip(v_ref, prev - dv, prev + dv);
        c->v_ref = v_ref;
    }
    ev = v_ref - v;
    ew = theta_dot_ref - theta_dot;
    ul = c->nl[0] * v_ref + c->nl[1] * theta_dot_ref
         - (kl[0] * alpha + kl[1] * (v - c->bv * v_ref) + kl[2] * (theta_dot - c->bw * theta_dot_ref)
            + kl[3] * alpha_dot + kl[4] * zv + kl[5] * zw);
    ur = c->nr[0] * v_ref + c->nr[1] * theta_dot_ref
         - (kr[0] * alpha + kr[1] * (v - c->bv * v_ref) + kr[2] * (theta_dot - c->bw * theta_dot_ref)
            + kr[3] * alpha_dot + kr[4] * zv + kr[5] * zw);
    u = ul + ur;
    phi = ur - ul;
    dzv = c->ts * ev;
    dzw = c->ts * ew;
    if (!(FIN(u) && FIN(phi) && FIN(zv + dzv) && FIN(zw + dzw))) {
        fault_latch(&c->fault, TWDDR_FAULT_STATE, fault_this(&c->fault));
        goto safe;
    }
    if (wheel_bounds || has_lim) {
        twddr_real lo_l, hi_l, lo_r, hi_r;
        if (!wheel_bounds) {
            lo_l = lo_r = -c->torque_limit;
            hi_l = hi_r = c->torque_limit;
        } else {
            intersect(wheel_bounds[0], wheel_bounds[1], has_lim, c->torque_limit, &lo_l, &hi_l);
            intersect(wheel_bounds[2], wheel_bounds[3], has_lim, c->torque_limit, &lo_r, &hi_r);
        }
        if (ul > hi_l || ul < lo_l || ur > hi_r || ur < lo_r) {
            twddr_real u_s, phi_s, su, sp;
            share_within(u, phi, lo_l, hi_l, lo_r, hi_r, &u_s, &phi_s);
            ul = clip((twddr_real)0.5 * (u_s - phi_s), lo_l, hi_l);
            ur = clip((twddr_real)0.5 * (u_s + phi_s), lo_r, hi_r);
            su = u - u_s; /* > 0: u was cut from above */
            sp = phi - phi_s;
            /* conditional integration: drop an increment that drives a cut command further */
            if (dzv != 0) {
                twddr_real du = -(kl[4] + kr[4]) * dzv, dp = -(kr[4] - kl[4]) * dzv;
                if (du * su > 0 || dp * sp > 0) dzv = 0;
            }
            if (dzw != 0) {
                twddr_real du = -(kl[5] + kr[5]) * dzw, dp = -(kr[5] - kl[5]) * dzw;
                if (du * su > 0 || dp * sp > 0) dzw = 0;
            }
            u = u_s;
            phi = phi_s;
            clipped = 1;
        }
    }
    c->z_v = zv + dzv;
    c->z_w = zw + dzw;
    c->saturated = clipped;
    c->u = u;
    c->phi = phi;
    cmd[0] = ul;
    cmd[1] = ur;
    return;
safe: /* a latched fault: zero commands, no state moves */
    c->u = 0;
    c->phi = 0;
    c->saturated = 0;
    cmd[0] = 0;
    cmd[1] = 0;
}

void twddr_motor_voltage_bounds(const twddr_motor_driver *m, twddr_real w_l, twddr_real w_r, int has_limit,
                                twddr_real torque_limit, twddr_real bounds[4])
{
    twddr_real vm = m->v_max, d;
    const twddr_real w[2] = {w_l, w_r};
    int i;
    if (!has_limit) {
        bounds[0] = bounds[2] = -vm;
        bounds[1] = bounds[3] = vm;
        return;
    }
    d = torque_limit / m->gain;
    for (i = 0; i < 2; ++i) {
        twddr_real e = m->emf * w[i];
        twddr_real lo = rmax(-vm, e - d), hi = rmin(vm, e + d);
        if (lo > hi) lo = hi = (e - d > vm ? vm : -vm);
        bounds[2 * i] = lo;
        bounds[2 * i + 1] = hi;
    }
}

void twddr_motor_command_lqr(const twddr_motor_driver *m, twddr_lqr *c, twddr_real v_sp, twddr_real theta_dot_sp,
                             twddr_real alpha, twddr_real v, twddr_real theta_dot, twddr_real alpha_dot,
                             twddr_real w_l, twddr_real w_r, twddr_real out[4])
{
    twddr_real bounds[4], cmd[2];
    if (!c->voltage) { /* MotorDriver.command */
        twddr_motor_torque_bounds(m, w_l, w_r, bounds);
        twddr_lqr_update(c, v_sp, theta_dot_sp, alpha, v, theta_dot, alpha_dot, bounds, cmd);
        out[0] = cmd[0];
        out[1] = cmd[1];
        out[2] = twddr_motor_voltage(m, cmd[0], w_l);
        out[3] = twddr_motor_voltage(m, cmd[1], w_r);
    } else { /* MotorDriver.command_voltages within the torque limit */
        twddr_real g = m->gain, e = m->emf;
        twddr_motor_voltage_bounds(m, w_l, w_r, c->has_torque_limit, c->torque_limit, bounds);
        twddr_lqr_update(c, v_sp, theta_dot_sp, alpha, v, theta_dot, alpha_dot, bounds, cmd);
        /* the motor law's torques; 0 where the rate is not finite (the LQR's fault gave 0 V) */
        out[0] = FIN(w_l) ? g * (cmd[0] - e * w_l) : 0;
        out[1] = FIN(w_r) ? g * (cmd[1] - e * w_r) : 0;
        out[2] = cmd[0];
        out[3] = cmd[1];
    }
}

/* ------------------------------------------------------ steady-state Kalman filter */
/* a row times a vector, summed left to right (estimators.py _dot) */
static twddr_real dot(const twddr_real *a, const twddr_real *b, int n)
{
    twddr_real s = a[0] * b[0];
    int j;
    for (j = 1; j < n; ++j) s += a[j] * b[j];
    return s;
}

void twddr_kalman_reset(twddr_kalman *kf)
{
    int i;
    for (i = 0; i < TWDDR_KALMAN_NX; ++i) kf->x[i] = kf->est[i] = 0;
    kf->u[0] = kf->u[1] = 0;
    kf->started = 0;
    kf->prev_counts[0] = 0;
    kf->prev_counts[1] = 0;
    kf->gyro_last[0] = kf->gyro_last[1] = kf->gyro_last[2] = 0;
    kf->gyro_same = 0;
    kf->clip_same = 0;
    fault_clear(&kf->fault);
}

void twddr_kalman_start(twddr_kalman *kf, const twddr_real x0[TWDDR_KALMAN_NX])
{
    int i, ok = all_finite(x0, TWDDR_KALMAN_NX);
    for (i = 0; i < TWDDR_KALMAN_NX; ++i) kf->x[i] = ok ? x0[i] : 0;
    kf->u[0] = kf->u[1] = 0;
    fault_clear(&kf->fault);
    fault_latch(&kf->fault, ok ? 0u : TWDDR_FAULT_INPUT, 0u);
}

void twddr_kalman_correct(twddr_kalman *kf, const twddr_real y[TWDDR_KALMAN_NY], twddr_real est[TWDDR_KALMAN_NX])
{
    twddr_real e[TWDDR_KALMAN_NY], x[TWDDR_KALMAN_NX];
    int i;
    if (fault_count(&kf->fault, all_finite(y, TWDDR_KALMAN_NY) ? 0u : TWDDR_FAULT_INPUT)) {
        fill_nan(est, TWDDR_KALMAN_NX);
        return;
    }
    for (i = 0; i < TWDDR_KALMAN_NY; ++i)
        e[i] = y[i] - dot(kf->C + TWDDR_KALMAN_NX * i, kf->x, TWDDR_KALMAN_NX)
               - dot(kf->D + TWDDR_KALMAN_NU * i, kf->u, TWDDR_KALMAN_NU);
    for (i = 0; i < TWDDR_KALMAN_NX; ++i) x[i] = kf->x[i] + dot(kf->L + TWDDR_KALMAN_NY * i, e, TWDDR_KALMAN_NY);
    if (!all_finite(x, TWDDR_KALMAN_NX)) {
        fault_latch(&kf->fault, TWDDR_FAULT_STATE, fault_this(&kf->fault));
        fill_nan(est, TWDDR_KALMAN_NX);
        return;
    }
    for (i = 0; i < TWDDR_KALMAN_NX; ++i) est[i] = kf->est[i] = x[i];
}

void twddr_kalman_predict(twddr_kalman *kf, const twddr_real u[TWDDR_KALMAN_NU])
{
    twddr_real x[TWDDR_KALMAN_NX];
    int i;
    if (kf->fault.flags) return;
    if (!all_finite(u, TWDDR_KALMAN_NU)) {
        fault_latch(&kf->fault, TWDDR_FAULT_INPUT, kf->fault.samples);
        return;
    }
    for (i = 0; i < TWDDR_KALMAN_NX; ++i)
        x[i] = dot(kf->A + TWDDR_KALMAN_NX * i, kf->est, TWDDR_KALMAN_NX) + dot(kf->B + TWDDR_KALMAN_NU * i, u, TWDDR_KALMAN_NU);
    if (!all_finite(x, TWDDR_KALMAN_NX)) {
        fault_latch(&kf->fault, TWDDR_FAULT_STATE, kf->fault.samples);
        return;
    }
    kf->u[0] = u[0];
    kf->u[1] = u[1];
    for (i = 0; i < TWDDR_KALMAN_NX; ++i) kf->x[i] = x[i];
}

void twddr_kalman_update(twddr_kalman *kf, const twddr_real gyro[3], const twddr_real accel[3],
                         const int64_t counts[2], const twddr_real u_before[2], twddr_real out[6])
{
    twddr_real c = kf->count_rad, ts = kf->ts, wl, wr, y[TWDDR_KALMAN_NY], est[TWDDR_KALMAN_NX];
    int first = !kf->started;
    uint32_t bad = (ts_ok(ts) ? 0u : TWDDR_FAULT_CONFIG)
                   | reading_faults(gyro, accel, kf->gyro_max, kf->accel_max, kf->persist_samples, kf->started,
                                    kf->gyro_last, &kf->gyro_same, &kf->clip_same)
                   | ((first || all_finite(u_before, TWDDR_KALMAN_NU)) ? 0u : TWDDR_FAULT_INPUT);
    if (bad || kf->fault.flags) {
        fault_count(&kf->fault, bad);
        fill_nan(out, 6);
        return;
    }
    encoder_rates(kf->prev_counts, counts, first, kf->counter_bits, c, ts, &wl, &wr);
    if (first) { /* start from the accelerometer's tilt where it reads about g */
        twddr_real g_read = R_HYPOT(accel[0], accel[2]), x0[TWDDR_KALMAN_NX];
        x0[0] = (TWDDR_G_LOW * kf->g0 < g_read && g_read < TWDDR_G_HIGH * kf->g0) ? R_ATAN2(-accel[0], accel[2]) : 0;
        x0[1] = gyro[1];
        x0[2] = kf->r * ((twddr_real)0.5 * (wl + wr) + gyro[1]);
        x0[3] = kf->r * (wr - wl) / kf->d;
        x0[4] = 0;
        twddr_kalman_start(kf, x0);
    } else {
        twddr_kalman_predict(kf, u_before);
    }
    y[0] = gyro[1];
    y[1] = accel[0];
    y[2] = wl;
    y[3] = wr;
    twddr_kalman_correct(kf, y, est);
    if (kf->fault.flags) {
        fill_nan(out, 6);
        return;
    }
    kf->started = 1;
    kf->prev_counts[0] = counts[0];
    kf->prev_counts[1] = counts[1];
    out[TWDDR_EST_ALPHA] = est[0];
    out[TWDDR_EST_V] = est[2];
    out[TWDDR_EST_THETA_DOT] = est[3];
    out[TWDDR_EST_W_L] = wl;
    out[TWDDR_EST_W_R] = wr;
    out[TWDDR_EST_ALPHA_DOT] = est[1];
}
