/* twddr_control.c: see twddr_control.h. Each function follows its Python reference line by
 * line (the same operations in the same order), so the double build reproduces it. */
#include "twddr_control.h"

#include <math.h>

#if defined(TWDDR_FLOAT)
#define R_ATAN2 atan2f
#define R_SIN sinf
#define R_HYPOT hypotf
#define R_SQRT sqrtf
#define R_COS cosf
#define R_FABS fabsf
#define R_REMAINDER remainderf
#define R_NEARBYINT nearbyintf
#define ROUND_SHIFT 12582912.0f /* 1.5 * 2^23 */
#define ROUND_EXACT_BELOW 4194304.0f /* 2^22 */
#else
#define R_ATAN2 atan2
#define R_SIN sin
#define R_HYPOT hypot
#define R_SQRT sqrt
#define R_COS cos
#define R_FABS fabs
#define R_REMAINDER remainder
#define R_NEARBYINT nearbyint
#define ROUND_SHIFT 6755399441055744.0 /* 1.5 * 2^52 */
#define ROUND_EXACT_BELOW 2251799813685248.0 /* 2^51 */
#endif

#define TWDDR_PI ((twddr_real)3.14159265358979323846)
#define TWO_PI ((twddr_real)6.28318530717958647692)
#define INV_TWO_PI ((twddr_real)(1.0 / 6.28318530717958647692)) /* planner.py _INV_TWO_PI */
/* Loop signs of controllers/cascade.py */
#define PITCH_SIGN ((twddr_real)-1.0)
#define VELOCITY_SIGN ((twddr_real)1.0)
#define YAW_RATE_SIGN ((twddr_real)1.0)

int twddr_control_real_size(void) { return (int)sizeof(twddr_real); }

/* ------------------------------------------------------------------------------ PID */
void twddr_pid_reset(twddr_pid *pid, twddr_real measurement)
{
    pid->derivative = 0;
    pid->y_prev = measurement;
    pid->has_y_prev = 1;
    pid->integral = 0;
    pid->raw_p = 0;
    pid->raw_i = pid->integral;
    pid->raw_d = 0;
    pid->raw_v = 0;
    pid->raw_u = 0;
}

twddr_real twddr_pid_update(twddr_pid *pid, twddr_real setpoint, twddr_real measurement)
{
    twddr_real r = setpoint, y = measurement;
    twddr_real yp = pid->has_y_prev ? pid->y_prev : y;
    twddr_real e = r - y;
    twddr_real p = pid->kp * (e - pid->one_minus_b * r);
    twddr_real d = pid->d_keep * pid->derivative - pid->d_gain * (y - yp);
    twddr_real i = pid->integral;
    twddr_real v = p + i + d;
    twddr_real u = v;
    twddr_real di;
    if (pid->has_limits) {
        u = v > pid->lo ? v : pid->lo;   /* max(v, lo) */
        u = u < pid->hi ? u : pid->hi;   /* min(., hi) */
    }
    di = pid->ki_ts * e;
    if (pid->mode == TWDDR_AW_BACK_CALCULATION) {
        di += pid->ts_over_tt * (u - v);
    } else if (pid->mode == TWDDR_AW_CLAMPING) {
        if (u != v && di * (v - u) > 0) di = 0;
    }
    pid->integral = i + di;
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
    if (applied == pid->raw_u) return;
    if (pid->mode == TWDDR_AW_BACK_CALCULATION) {
        pid->integral += pid->ts_over_tt * (applied - pid->raw_u);
    } else if (pid->mode == TWDDR_AW_CLAMPING) {
        twddr_real di = pid->integral - pid->raw_i;
        if (di * (pid->raw_v - applied) > 0) pid->integral = pid->raw_i;
    }
    pid->raw_u = applied;
}

/* -------------------------------------------------------------------------- cascade */
void twddr_cascade_reset(twddr_cascade *c, twddr_real alpha, twddr_real v, twddr_real theta_dot)
{
    twddr_pid_reset(&c->pitch, alpha);
    twddr_pid_reset(&c->velocity, v);
    twddr_pid_reset(&c->yaw_rate, theta_dot);
    c->v_ref = v;
    c->alpha_ref = 0;
    c->u = 0;
    c->phi = 0;
    c->saturated = 0;
}

static twddr_real rmax(twddr_real a, twddr_real b) { return b > a ? b : a; } /* Python max(a, b) */
static twddr_real rmin(twddr_real a, twddr_real b) { return b < a ? b : a; } /* Python min(a, b) */

/* cascade.py _share_torque */
static void share_torque(twddr_real u, twddr_real phi, twddr_real limit, twddr_real *u_s, twddr_real *phi_s)
{
    twddr_real both = 2 * limit;
    twddr_real us = u > both ? both : (u < -both ? -both : u);
    twddr_real left = both - R_FABS(us);
    *phi_s = phi > left ? left : (phi < -left ? -left : phi);
    *u_s = us;
}

/* cascade.py _share_within */
static void share_within(twddr_real u, twddr_real phi, twddr_real lo_l, twddr_real hi_l, twddr_real lo_r,
                         twddr_real hi_r, twddr_real *u_s, twddr_real *phi_s)
{
    twddr_real u_lo = lo_l + lo_r, u_hi = hi_l + hi_r;
    twddr_real us = u > u_hi ? u_hi : (u < u_lo ? u_lo : u);
    twddr_real p_lo = rmax(us - 2 * hi_l, 2 * lo_r - us);
    twddr_real p_hi = rmin(us - 2 * lo_l, 2 * hi_r - us);
    *phi_s = phi > p_hi ? p_hi : (phi < p_lo ? p_lo : phi);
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

/* Python min(max(x, lo), hi) */
static twddr_real clip(twddr_real x, twddr_real lo, twddr_real hi) { return rmin(rmax(x, lo), hi); }

void twddr_cascade_update(twddr_cascade *c, twddr_real v_ref, twddr_real theta_dot_ref, twddr_real alpha,
                          twddr_real v, twddr_real theta_dot, const twddr_real *wheel_bounds,
                          twddr_real tau[2])
{
    twddr_real alpha_ref, u, phi, tau_l, tau_r, u_dem = 0;
    int clipped = 0;
    if (c->has_dv_max) {
        twddr_real prev = c->v_ref, dv = c->dv_max;
        v_ref = v_ref > prev + dv ? prev + dv : (v_ref < prev - dv ? prev - dv : v_ref);
        c->v_ref = v_ref;
    }
    alpha_ref = c->velocity_loop ? VELOCITY_SIGN * twddr_pid_update(&c->velocity, v_ref, v) : 0;
    u = PITCH_SIGN * twddr_pid_update(&c->pitch, alpha_ref, alpha);
    phi = c->yaw_rate_loop ? YAW_RATE_SIGN * twddr_pid_update(&c->yaw_rate, theta_dot_ref, theta_dot) : 0;
    tau_l = (twddr_real)0.5 * (u - phi);
    tau_r = (twddr_real)0.5 * (u + phi);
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

void twddr_planner_reset(twddr_planner *pl, twddr_real theta0) { pl->theta_des = theta0; }

void twddr_planner_step(twddr_planner *pl, twddr_real tx, twddr_real ty, twddr_real x, twddr_real y,
                        twddr_real theta, twddr_real v, twddr_real out[2])
{
    twddr_real ex = tx - x, ey = ty - y;
    twddr_real n = R_SQRT(ex * ex + ey * ey);
    twddr_real v_sp, e_theta, w, kb, w_sp;
    /* eq. (64), the magnitude of the field along the error, in closed form (as planner.py):
     * k_a n inside rho, k_b outside (eq. (62)); v_near, v_far for the cone of Fig. 7 */
    if (pl->soft) v_sp = n <= pl->rho ? pl->k_a * n : pl->k_b;
    else v_sp = n > pl->rho ? pl->v_far : (n > 0 ? pl->v_near : 0);
    if (v_sp > 0) { /* eq. (65)-(67): wind_up, the branch of atan2 nearest the previous value */
        twddr_real ang = R_ATAN2(ey, ex); /* the field is the error times a factor > 0 here */
        pl->theta_des = ang + TWO_PI * round_even((pl->theta_des - ang) * INV_TWO_PI);
    }
    e_theta = pl->theta_des - theta; /* math.remainder(., 2 pi), exact; it is e itself for |e| <= pi */
    if (!(R_FABS(e_theta) <= TWDDR_PI)) e_theta = R_REMAINDER(e_theta, TWO_PI);
    w = pl->k_a_theta * e_theta;
    kb = pl->k_b_theta;
    w_sp = w > kb ? kb : (w < -kb ? -kb : w);
    if (pl->has_heading) {
        twddr_real wid = pl->heading, a = R_FABS(e_theta);
        v_sp *= a < wid ? R_COS(a * pl->heading_scale) : 0; /* cos(pi/2 a / wid) */
    }
    if (pl->has_brake) v_sp = rmin(v_sp, R_SQRT(2 * pl->a_brake * n));
    if (pl->has_lat) {
        twddr_real cap = pl->a_lat / rmax(R_FABS(v), pl->v_floor);
        w_sp = rmin(rmax(w_sp, -cap), cap);
    }
    out[0] = v_sp;
    out[1] = w_sp;
}

/* ---------------------------------------------------------------- command delay */
int twddr_delay_reset(twddr_delay *d, int samples)
{
    int i, j;
    if (samples < 0 || samples > TWDDR_DELAY_MAX) return -1;
    d->samples = samples;
    d->head = 0;
    for (i = 0; i < TWDDR_DELAY_MAX; ++i)
        for (j = 0; j < 4; ++j) d->queue[i][j] = 0;
    return 0;
}

void twddr_delay_step(twddr_delay *d, twddr_real cmd[4])
{
    int j;
    if (d->samples == 0) return;
    for (j = 0; j < 4; ++j) {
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
    twddr_real v = tau / m->gain + m->emf * w;
    twddr_real vm = m->v_max;
    return v > vm ? vm : (v < -vm ? -vm : v);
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
void twddr_estimator_reset(twddr_estimator *e)
{
    e->alpha = 0;
    e->v_lp = 0;
    e->has_v_lp = 0;
    e->started = 0;
    e->prev_counts[0] = 0;
    e->prev_counts[1] = 0;
}

/* The wheels' rates relative to the body from two successive encoder counts (count_rad c [rad],
 * period ts [s]): zero at the first sample (prev taken from counts); prev moves on to counts.
 * Both estimators read the encoders through it. */
static void encoder_rates(int64_t prev[2], const int64_t counts[2], int first, twddr_real c, twddr_real ts,
                          twddr_real *wl, twddr_real *wr)
{
    if (first) {
        prev[0] = counts[0];
        prev[1] = counts[1];
    }
    *wl = (twddr_real)(counts[0] - prev[0]) * c / ts;
    *wr = (twddr_real)(counts[1] - prev[1]) * c / ts;
    prev[0] = counts[0];
    prev[1] = counts[1];
}

void twddr_estimator_update(twddr_estimator *e, const twddr_real gyro[3], const twddr_real accel[3],
                            const int64_t counts[2], twddr_real out[5])
{
    twddr_real c = e->count_rad, wl, wr, v_hat, ax = accel[0], az = accel[2], a;
    int first = !e->started;
    encoder_rates(e->prev_counts, counts, first, c, e->ts, &wl, &wr);
    v_hat = e->r * ((twddr_real)0.5 * (wl + wr) + gyro[1]);
    if (e->tau_a > 0) { /* the forward acceleration off the accelerometer */
        twddr_real dv, a_prev;
        if (!e->has_v_lp) {
            e->v_lp = v_hat;
            e->has_v_lp = 1;
        }
        e->v_lp += (e->ts / (e->tau_a + e->ts)) * (v_hat - e->v_lp);
        dv = (v_hat - e->v_lp) / e->tau_a;
        a_prev = e->alpha;
        ax = ax - dv * R_COS(a_prev);
        az = az - dv * R_SIN(a_prev);
    }
    if (first) { /* start from the accelerometer's tilt where it reads about g */
        twddr_real g_read = R_HYPOT(ax, az);
        e->alpha = ((twddr_real)0.8 * e->g0 < g_read && g_read < (twddr_real)1.2 * e->g0) ? R_ATAN2(-ax, az) : 0;
        e->started = 1;
    }
    a = e->a;
    e->alpha = a * (e->alpha + e->ts * gyro[1]) + (1 - a) * R_ATAN2(-ax, az);
    out[0] = e->alpha;
    out[1] = v_hat;
    out[2] = e->r * (wr - wl) / e->d;
    out[3] = wl;
    out[4] = wr;
}

/* ---------------------------------------------------------------------------- LQR */
void twddr_lqr_reset(twddr_lqr *c, twddr_real alpha, twddr_real v, twddr_real theta_dot)
{
    (void)alpha;
    (void)theta_dot;
    c->v_ref = v;
    c->z_v = 0;
    c->z_w = 0;
    c->u = 0;
    c->phi = 0;
    c->saturated = 0;
}

void twddr_lqr_update(twddr_lqr *c, twddr_real v_ref, twddr_real theta_dot_ref, twddr_real alpha,
                      twddr_real v, twddr_real theta_dot, twddr_real alpha_dot, const twddr_real *wheel_bounds,
                      twddr_real cmd[2])
{
    const twddr_real *kl = c->kl, *kr = c->kr;
    twddr_real ev, ew, zv = c->z_v, zw = c->z_w, ul, ur, u, phi, dzv, dzw;
    int has_lim = !c->voltage && c->has_torque_limit, clipped = 0;
    if (c->has_dv_max) {
        twddr_real prev = c->v_ref, dv = c->dv_max;
        v_ref = v_ref > prev + dv ? prev + dv : (v_ref < prev - dv ? prev - dv : v_ref);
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
        out[0] = g * (cmd[0] - e * w_l);
        out[1] = g * (cmd[1] - e * w_r);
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
}

void twddr_kalman_start(twddr_kalman *kf, const twddr_real x0[TWDDR_KALMAN_NX])
{
    int i;
    for (i = 0; i < TWDDR_KALMAN_NX; ++i) kf->x[i] = x0[i];
    kf->u[0] = kf->u[1] = 0;
}

void twddr_kalman_correct(twddr_kalman *kf, const twddr_real y[TWDDR_KALMAN_NY], twddr_real est[TWDDR_KALMAN_NX])
{
    twddr_real e[TWDDR_KALMAN_NY];
    int i;
    for (i = 0; i < TWDDR_KALMAN_NY; ++i)
        e[i] = y[i] - dot(kf->C + TWDDR_KALMAN_NX * i, kf->x, TWDDR_KALMAN_NX)
               - dot(kf->D + TWDDR_KALMAN_NU * i, kf->u, TWDDR_KALMAN_NU);
    for (i = 0; i < TWDDR_KALMAN_NX; ++i) {
        kf->est[i] = kf->x[i] + dot(kf->L + TWDDR_KALMAN_NY * i, e, TWDDR_KALMAN_NY);
        est[i] = kf->est[i];
    }
}

void twddr_kalman_predict(twddr_kalman *kf, const twddr_real u[TWDDR_KALMAN_NU])
{
    int i;
    kf->u[0] = u[0];
    kf->u[1] = u[1];
    for (i = 0; i < TWDDR_KALMAN_NX; ++i)
        kf->x[i] = dot(kf->A + TWDDR_KALMAN_NX * i, kf->est, TWDDR_KALMAN_NX)
                   + dot(kf->B + TWDDR_KALMAN_NU * i, kf->u, TWDDR_KALMAN_NU);
}

void twddr_kalman_update(twddr_kalman *kf, const twddr_real gyro[3], const twddr_real accel[3],
                         const int64_t counts[2], const twddr_real u_before[2], twddr_real out[6])
{
    twddr_real c = kf->count_rad, wl, wr, y[TWDDR_KALMAN_NY], est[TWDDR_KALMAN_NX];
    encoder_rates(kf->prev_counts, counts, !kf->started, c, kf->ts, &wl, &wr);
    if (!kf->started) { /* start from the accelerometer's tilt where it reads about g */
        twddr_real g_read = R_HYPOT(accel[0], accel[2]), x0[TWDDR_KALMAN_NX];
        x0[0] = ((twddr_real)0.8 * kf->g0 < g_read && g_read < (twddr_real)1.2 * kf->g0)
                    ? R_ATAN2(-accel[0], accel[2]) : 0;
        x0[1] = gyro[1];
        x0[2] = kf->r * ((twddr_real)0.5 * (wl + wr) + gyro[1]);
        x0[3] = kf->r * (wr - wl) / kf->d;
        x0[4] = 0;
        twddr_kalman_start(kf, x0);
        kf->started = 1;
    } else {
        twddr_kalman_predict(kf, u_before);
    }
    y[0] = gyro[1];
    y[1] = accel[0];
    y[2] = wl;
    y[3] = wr;
    twddr_kalman_correct(kf, y, est);
    out[0] = est[0];
    out[1] = est[2];
    out[2] = est[3];
    out[3] = wl;
    out[4] = wr;
    out[5] = est[1];
}
