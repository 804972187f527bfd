/* twddr_loop.c: see twddr_loop.h. The loop body of twddr_gen.closedloop.engine.simulate, step by step. */
#include "twddr_loop.h"

#include <math.h>

#define HALF_PI 1.57079632679489661923
/* state and input columns (model.STATES, model.INPUTS) */
enum { IX = 0, IY = 1, ITH = 2, IAL = 3, IV = 4, IW = 5, IAD = 6 };
enum { ITL = 0, ITR = 1, IFD = 2, ITD = 3 };

int twddr_loop_size(void) { return (int)sizeof(twddr_loop); }

int twddr_loop_constants_size(void) { return TWDDR_NK > TWDDR_MOTOR_NK ? TWDDR_NK : TWDDR_MOTOR_NK; }

/* Reset the controller the loop runs (Cascade.reset or LQR.reset). */
static void controller_reset(twddr_loop *L, twddr_real alpha, twddr_real v, twddr_real theta_dot)
{
    if (L->controller == TWDDR_CONTROLLER_LQR) twddr_lqr_reset(&L->lqr, alpha, v, theta_dot);
    else twddr_cascade_reset(&L->cascade, alpha, v, theta_dot);
}

void twddr_loop_start(twddr_loop *L)
{
    const double *z0 = L->states;
    int refused;
    if (L->plant == TWDDR_PLANT_MOTOR) twddr_motor_constants(L->p, L->motor, L->constants);
    else twddr_constants(L->p, L->constants);
    twddr_trig(z0, L->trig);
    controller_reset(L, (twddr_real)z0[IAL], (twddr_real)z0[IV], (twddr_real)z0[IW]);
    if (L->has_planner) twddr_planner_reset(&L->planner, (twddr_real)z0[ITH]);
    refused = twddr_delay_reset(&L->delay, L->delay.samples) != 0;
    if (L->sensed) {
        if (L->estimator_kind == TWDDR_ESTIMATOR_KALMAN) twddr_kalman_reset(&L->kalman);
        else twddr_estimator_reset(&L->estimator);
    }
    if (L->t) L->t[0] = 0.0;
    L->k = 0;
    L->end = 0;
    L->reason = refused ? TWDDR_REFUSED : TWDDR_RUNNING;
    L->phi[0] = L->phi[1] = 0.0;
    L->phid[0] = L->phid[1] = 0.0;
}

/* sensors.py _quantize1 */
static double quantize1(double x, double lsb, double full_scale)
{
    double y = x < -full_scale ? -full_scale : (x > full_scale ? full_scale : x);
    return lsb == 0.0 ? y : nearbyint(y / lsb) * lsb;
}

/* SensedLoop.read: the sensors at sample k (row z, the inputs held before it), then the estimator:
 * est = {alpha_hat, v_hat, theta_dot_hat, w_L, w_R, alpha_dot_hat}. */
static void sense(twddr_loop *L, int k, const double *z, const double *u_before, twddr_real est[6])
{
    static const double no_input[TWDDR_NU] = {0.0, 0.0, 0.0, 0.0};
    double zd[TWDDR_NX], truth[6], speeds[2], rates[2], phid[2];
    twddr_real gyro[3], accel[3];
    int64_t counts[2];
    int i;
    const double *u = k ? u_before : no_input;
    if (L->plant == TWDDR_PLANT_MOTOR) twddr_motor_rhs(z, u, L->p, L->motor, zd);
    else twddr_rhs(z, u, L->p, zd);
    twddr_imu_readings(z, zd, L->p, &L->imu_height, truth);
    speeds[0] = z[IV];
    speeds[1] = z[IW];
    twddr_wheel_rates(speeds, L->p, rates);
    phid[0] = rates[0] - z[IAD];
    phid[1] = rates[1] - z[IAD];
    if (k) {
        double hh = 0.5 * L->ts;
        L->phi[0] += hh * (L->phid[0] + phid[0]);
        L->phi[1] += hh * (L->phid[1] + phid[1]);
    }
    L->phid[0] = phid[0];
    L->phid[1] = phid[1];
    for (i = 0; i < 3; ++i) {
        double g = quantize1(truth[i] + L->gyro_bias[3 * k + i] + L->gyro_noise[3 * k + i], L->gyro_lsb,
                             L->gyro_full_scale);
        double a = quantize1(truth[3 + i] + L->accel_bias[i] + L->accel_noise[3 * k + i], L->accel_lsb,
                             L->accel_full_scale);
        if (L->imu) {
            L->imu[6 * k + i] = g;
            L->imu[6 * k + 3 + i] = a;
        }
        gyro[i] = (twddr_real)g;
        accel[i] = (twddr_real)a;
    }
    counts[0] = (int64_t)floor(L->phi[0] / L->count_rad);
    counts[1] = (int64_t)floor(L->phi[1] / L->count_rad);
    if (L->counts) {
        L->counts[2 * k] = counts[0];
        L->counts[2 * k + 1] = counts[1];
    }
    if (L->estimator_kind == TWDDR_ESTIMATOR_KALMAN) {
        /* the wheel commands held over the sample before: what the firmware applied, after its delay */
        twddr_real held[2];
        held[0] = (twddr_real)u[ITL];
        held[1] = (twddr_real)u[ITR];
        twddr_kalman_update(&L->kalman, gyro, accel, counts, held, est);
    } else {
        twddr_estimator_update(&L->estimator, gyro, accel, counts, est);
        est[TWDDR_EST_ALPHA_DOT] = gyro[1]; /* the complementary estimator's pitch rate is the gyro's */
    }
    if (L->alpha_dot_hat) L->alpha_dot_hat[k] = (double)est[5];
    if (L->alpha_hat) L->alpha_hat[k] = (double)est[0];
    if (L->v_hat) L->v_hat[k] = (double)est[1];
    if (L->theta_dot_hat) L->theta_dot_hat[k] = (double)est[2];
}

static void sample_outputs(twddr_loop *L, int k);

int twddr_loop_advance(twddr_loop *L, int k_stop)
{
    int k;
    if (k_stop > L->n) k_stop = L->n;
    for (k = L->k; k < k_stop && L->reason == TWDDR_RUNNING; ++k) {
        double *z = L->states + TWDDR_NX * k, *nxt = z + TWDDR_NX, *u = L->inputs + TWDDR_NU * k;
        twddr_real al, v, w, ad, wl_enc = 0, wr_enc = 0, vsp, wsp, cmd[4];
        int lqr = L->controller == TWDDR_CONTROLLER_LQR;
        double a, rate0[TWDDR_NX], trig0[4], reactions[5] = {0.0, 0.0, 0.0, 0.0, 0.0};
        int i;
        /* the state's sines, carried by the RK4 steps and refreshed from libm every TWDDR_TRIG_REFRESH
         * samples (engine.py's Python loop the same) */
        if (k % TWDDR_TRIG_REFRESH == 0 && k > 0) twddr_trig(z, L->trig);
        for (i = 0; i < 4; ++i) trig0[i] = L->trig[i]; /* (L->trig moves on to the next) */
        if (!L->sensed) {
            al = (twddr_real)z[IAL];
            v = (twddr_real)z[IV];
            w = (twddr_real)z[IW];
            ad = (twddr_real)z[IAD];
        } else {
            twddr_real est[6];
            sense(L, k, z, k ? u - TWDDR_NU : 0, est);
            al = est[0];
            v = est[1];
            w = est[2];
            wl_enc = est[3];
            wr_enc = est[4];
            ad = est[5];
            if (k == 0) controller_reset(L, al, v, w); /* from what it reads */
        }
        if (L->has_planner) {
            twddr_real sp[2];
            twddr_planner_step(&L->planner, (twddr_real)L->target[2 * k], (twddr_real)L->target[2 * k + 1],
                               (twddr_real)z[IX], (twddr_real)z[IY], (twddr_real)z[ITH], v, sp);
            vsp = sp[0];
            wsp = sp[1];
            L->theta_des[k] = (double)L->planner.theta_des;
        } else {
            vsp = (twddr_real)L->v_ref;
            wsp = (twddr_real)L->theta_dot_ref;
            L->theta_des[k] = NAN;
        }
        L->v_sp[k] = (double)vsp;
        L->theta_dot_sp[k] = (double)wsp;
        u[IFD] = L->f_d[k];
        u[ITD] = L->tau_d[k];
        if (L->plant == TWDDR_PLANT_TORQUE) {
            twddr_real tau[2];
            if (lqr) twddr_lqr_update(&L->lqr, vsp, wsp, al, v, w, ad, 0, tau);
            else twddr_cascade_update(&L->cascade, vsp, wsp, al, v, w, 0, tau);
            cmd[0] = tau[0];
            cmd[1] = tau[1];
            cmd[2] = 0;
            cmd[3] = 0;
            twddr_delay_step(&L->delay, cmd);
            u[ITL] = (double)cmd[0];
            u[ITR] = (double)cmd[1];
            twddr_rk4_step_k(z, u, L->constants, L->h, L->n_sub, nxt, L->trig, rate0);
            if (L->forces || L->loads) twddr_reactions_k(z, trig0, rate0 + 4, u, L->constants, reactions);
        } else {
            if (!L->sensed) {
                double speeds[2], rates[2];
                speeds[0] = z[IV];
                speeds[1] = z[IW];
                twddr_wheel_rates(speeds, L->p, rates);
                wl_enc = (twddr_real)(rates[0] - z[IAD]);
                wr_enc = (twddr_real)(rates[1] - z[IAD]);
            }
            if (lqr) twddr_motor_command_lqr(&L->driver, &L->lqr, vsp, wsp, al, v, w, ad, wl_enc, wr_enc, cmd);
            else twddr_motor_command(&L->driver, &L->cascade, vsp, wsp, al, v, w, wl_enc, wr_enc, cmd);
            twddr_delay_step(&L->delay, cmd);
            u[ITL] = (double)cmd[2];
            u[ITR] = (double)cmd[3];
            if (L->torques) {
                L->torques[2 * k] = (double)cmd[0];
                L->torques[2 * k + 1] = (double)cmd[1];
            }
            twddr_motor_rk4_step_k(z, u, L->constants, L->h, L->n_sub, nxt, L->trig, rate0);
            if (L->forces || L->loads) twddr_motor_reactions_k(z, trig0, rate0 + 4, u, L->constants, reactions);
        }
        L->alpha_ref[k] = lqr ? 0.0 : (double)L->cascade.alpha_ref; /* the LQR has no lean set point */
        if (L->t) L->t[k + 1] = (double)(k + 1) * L->ts;
        if (L->forces) {
            L->forces[3 * k] = reactions[0];
            L->forces[3 * k + 1] = reactions[1];
            L->forces[3 * k + 2] = reactions[2];
        }
        if (L->loads) {
            L->loads[2 * k] = reactions[3];
            L->loads[2 * k + 1] = reactions[4];
        }
        sample_outputs(L, k);
        a = nxt[IAL];
        if (!(-HALF_PI <= a && a <= HALF_PI)) {
            /* engine.py: fell at k + 1; a non-finite record ends at its last finite row */
            if (isfinite(a)) {
                L->end = k + 1;
                L->reason = TWDDR_FELL;
            } else {
                L->end = k;
                L->reason = TWDDR_NON_FINITE;
            }
            break;
        }
        {
            /* any component non-finite: x - x is NaN for an infinity or a NaN and +0 otherwise, so
             * the sum is 0 exactly when every component is finite (one test, no branch each) */
            double zero = 0.0;
            for (i = 0; i < TWDDR_NX; ++i) zero += nxt[i] - nxt[i];
            if (!(zero == 0.0)) {
                L->end = k;
                L->reason = TWDDR_NON_FINITE;
                break;
            }
        }
        L->end = k + 1;
    }
    if (L->reason == TWDDR_RUNNING) L->k = k;
    else L->k = L->n;
    return L->reason;
}

/* engine.py wheel_slip_ratio at one sample: the lateral force shared in proportion to the loads */
static void slip_ratio(const double f[3], const double N[2], double mu, double out[2])
{
    double total = N[0] + N[1];
    int i;
    for (i = 0; i < 2; ++i) {
        double share = total > 0 ? (N[i] > 0.0 ? N[i] : 0.0) / total : 0.5;
        double a = f[i], b = f[2] * share;
        /* NumPy's hypot to an ulp at a third of its cost; hypot itself where the squares over- or
         * underflowed (a diverging run's forces), which the root shows: outside (1e-150, 1e150) */
        double horizontal = sqrt(a * a + b * b);
        if (!(horizontal > 1e-150 && horizontal < 1e150)) horizontal = hypot(a, b);
        out[i] = N[i] > 0 ? horizontal / (mu * N[i]) : (horizontal > 0 ? HUGE_VAL : 0.0);
    }
}

/* The per-sample outputs at sample k once its forces and loads are in (engine.py's post-processing):
 * a motor run's currents, the slip ratios, the saturated / slipped / lifted flags. Computed as the
 * loop runs, where they overlap the next step's dependency chain instead of costing a pass of
 * their own afterwards. */
static void sample_outputs(twddr_loop *L, int k)
{
    const double *z = L->states + TWDDR_NX * k, *u = L->inputs + TWDDR_NU * k;
    if (L->plant == TWDDR_PLANT_MOTOR && L->currents) {
        double out[4];
        twddr_motor_outputs(z, u, L->p, L->motor, out);
        L->currents[2 * k] = out[0];
        L->currents[2 * k + 1] = out[1];
    }
    if (L->ratio && L->forces && L->loads) slip_ratio(L->forces + 3 * k, L->loads + 2 * k, L->mu, L->ratio + 2 * k);
    if (L->flags) {
        /* engine.py: saturated, slipped, lifted */
        const double *tq = L->plant == TWDDR_PLANT_MOTOR ? L->torques + 2 * k : u;
        double lim = L->torque_limit;
        uint8_t f = 0;
        if (lim > 0.0 && (fabs(tq[0]) >= lim || fabs(tq[1]) >= lim)) f |= 1;
        if (L->plant == TWDDR_PLANT_MOTOR) {
            double vm = L->v_max * (1.0 - 1e-9);
            if (fabs(u[ITL]) >= vm || fabs(u[ITR]) >= vm) f |= 1;
        }
        if (L->ratio && (L->ratio[2 * k] > 1.0 || L->ratio[2 * k + 1] > 1.0)) f |= 2;
        if (L->loads && (L->loads[2 * k] < 0.0 || L->loads[2 * k + 1] < 0.0)) f |= 4;
        L->flags[k] = f;
    }
}

int twddr_loop_batch(twddr_loop *runs, int count)
{
    int i, stopped = 0;
    for (i = 0; i < count; ++i) {
        twddr_loop_start(&runs[i]);
        if (twddr_loop_advance(&runs[i], runs[i].n) != TWDDR_RUNNING) ++stopped;
    }
    return stopped;
}
