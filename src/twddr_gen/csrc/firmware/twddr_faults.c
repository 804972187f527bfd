/* twddr_faults.c: injected faults in the software-in-the-loop run (make firmware; tests/test_firmware_faults.py).
 *
 * Usage: twddr_faults [CASE]
 * The cascade of twddr_config.h balances the generated torque-driven plant in place (from a 0.02 rad lean,
 * set points 0) on the complementary estimator TWDDR_ESTIMATOR, which reads simulated sensors: the model's
 * IMU readings with a deterministic noise of a few LSB, quantized and clipped at full scale as the real
 * MPU-6050 does, and two 32-bit encoder counters. After 0.5 s a fault is injected:
 *   gyro_x..accel_z nan / inf   that channel reads NaN or +inf for one sample
 *   gyro stuck                  the three gyro readings freeze from then on (latched after persist_samples)
 *   accel saturated             accel_x reads its full scale from then on (latched after persist_samples)
 *   dt 0                        the estimator's T_s is 0 for one sample (a corrupted configuration)
 *   delay 20                    twddr_delay_reset(20): out of range, refused
 *   encoder wrap 16             16-bit counters that wrap through 0 (counter_bits = 16): the run must be
 *                               the one with 32-bit counters, to the bit
 * A supervisor, as firmware would run one, resets the estimator and the cascade once a latched fault's
 * inputs read good for 5 samples (the documented recovery). One line per case and the summary
 * `faults: N of N handled`; exit status 0 if every case is handled: no command ever non-finite or past the
 * torque limit, the fault state set where the input was bad (and only there), zero torque while it is
 * latched, and the robot upright at 1.5 s where the fault was transient (still latched and commanding zero
 * where it persists). With CASE (its index or its name) only that case runs.
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "twddr_config.h"
#include "twddr_control.h"
#include "twddr_model.h"

#define N_STEPS 1500     /* 1.5 s at 1 kHz */
#define T_FAULT 500      /* the sample the fault is injected at */
#define GOOD_BEFORE_RESET 5

enum kind { K_NAN, K_INF, K_STUCK, K_SATURATED, K_DT0, K_DELAY, K_WRAP };
typedef struct {
    const char *name;
    enum kind kind;
    int channel;         /* 0-2 gyro, 3-5 accel */
    uint32_t expect;     /* the estimator's fault flag expected (0: none) */
    int persists;        /* 1: the fault stays (the robot is not expected to recover) */
} fault_case;

static const fault_case CASES[] = {
    {"gyro_x nan", K_NAN, 0, TWDDR_FAULT_GYRO, 0},    {"gyro_y nan", K_NAN, 1, TWDDR_FAULT_GYRO, 0},
    {"gyro_z nan", K_NAN, 2, TWDDR_FAULT_GYRO, 0},    {"accel_x nan", K_NAN, 3, TWDDR_FAULT_ACCEL, 0},
    {"accel_y nan", K_NAN, 4, TWDDR_FAULT_ACCEL, 0},  {"accel_z nan", K_NAN, 5, TWDDR_FAULT_ACCEL, 0},
    {"gyro_x inf", K_INF, 0, TWDDR_FAULT_GYRO, 0},    {"gyro_y inf", K_INF, 1, TWDDR_FAULT_GYRO, 0},
    {"gyro_z inf", K_INF, 2, TWDDR_FAULT_GYRO, 0},    {"accel_x inf", K_INF, 3, TWDDR_FAULT_ACCEL, 0},
    {"accel_y inf", K_INF, 4, TWDDR_FAULT_ACCEL, 0},  {"accel_z inf", K_INF, 5, TWDDR_FAULT_ACCEL, 0},
    {"gyro stuck", K_STUCK, 0, TWDDR_FAULT_GYRO, 1},  {"accel saturated", K_SATURATED, 3, TWDDR_FAULT_ACCEL, 1},
    {"dt 0", K_DT0, 0, TWDDR_FAULT_CONFIG, 0},        {"delay 20", K_DELAY, 0, 0, 0},
    {"encoder wrap 16", K_WRAP, 0, 0, 0},
};
#define N_CASES ((int)(sizeof CASES / sizeof CASES[0]))

/* A deterministic noise in [-2, 2] LSB (xorshift32): enough that a healthy gyro never repeats. */
static double noise(uint32_t *s)
{
    uint32_t x = *s;
    x ^= x << 13;
    x ^= x >> 17;
    x ^= x << 5;
    *s = x;
    return 4.0 * ((double)x / 4294967296.0) - 2.0;
}

static double quantize(double x, double lsb, double full_scale)
{
    double y = x < -full_scale ? -full_scale : (x > full_scale ? full_scale : x);
    return nearbyint(y / lsb) * lsb;
}

typedef struct {
    int handled;
    char why[160];
} result;

static int wraps; /* the wrap case's count of counter wraps */

static result run_case(const fault_case *fc, double *alpha_end)
{
    twddr_cascade c = TWDDR_CASCADE;
    twddr_estimator e = TWDDR_ESTIMATOR;
    twddr_delay dl;
    result res = {1, ""};
    double z[TWDDR_NX] = {0, 0, 0, 0.02, 0, 0, 0}, u[TWDDR_NU] = {0, 0, 0, 0}, zd[TWDDR_NX], truth[6];
    double phi[2] = {0, 0}, phid_prev[2] = {0, 0}, h = TWDDR_IMU_HEIGHT_M, gyro_frozen[3] = {0, 0, 0};
    const double ts = (double)TWDDR_SAMPLE_TIME_S, lim = c.has_torque_limit ? (double)c.torque_limit : HUGE_VAL;
    const double gfs = (double)e.gyro_max, afs = (double)e.accel_max;
    uint32_t seed = 12345u, est_flags = 0, ctl_flags = 0;
    int k, good = 0, latched_at = -1, recovered = 0;
    int64_t wrap_prev[2] = {0, 0};
    if (fc->kind == K_WRAP) e.counter_bits = 16;
    twddr_estimator_reset(&e);
    if (fc->kind == K_DELAY) {
        dl.samples = 7; /* whatever was there */
        if (twddr_delay_reset(&dl, 20) != -1 || dl.samples != 0) {
            res.handled = 0;
            snprintf(res.why, sizeof res.why, "twddr_delay_reset(20) did not refuse");
        }
    } else {
        (void)twddr_delay_reset(&dl, 0);
    }
    for (k = 0; k < N_STEPS; ++k) {
        double speeds[2], rates[2], phid[2];
        twddr_real gyro[3], accel[3], est[5], tau[2], cmd[TWDDR_DELAY_WIDTH];
        int64_t counts[2];
        int i, injected = 0;
        twddr_rhs(z, u, TWDDR_PARAMS, zd);
        twddr_imu_readings(z, zd, TWDDR_PARAMS, &h, truth);
        speeds[0] = z[4];
        speeds[1] = z[5];
        twddr_wheel_rates(speeds, TWDDR_PARAMS, rates);
        phid[0] = rates[0] - z[6];
        phid[1] = rates[1] - z[6];
        if (k) {
            phi[0] += 0.5 * ts * (phid_prev[0] + phid[0]);
            phi[1] += 0.5 * ts * (phid_prev[1] + phid[1]);
        }
        phid_prev[0] = phid[0];
        phid_prev[1] = phid[1];
        for (i = 0; i < 3; ++i) {
            gyro[i] = (twddr_real)quantize(truth[i] + noise(&seed) * TWDDR_GYRO_LSB, TWDDR_GYRO_LSB, gfs);
            accel[i] = (twddr_real)quantize(truth[3 + i] + noise(&seed) * TWDDR_ACCEL_LSB, TWDDR_ACCEL_LSB, afs);
        }
        counts[0] = (int64_t)floor(phi[0] / TWDDR_COUNT_RAD);
        counts[1] = (int64_t)floor(phi[1] / TWDDR_COUNT_RAD);
        if (fc->kind == K_WRAP) { /* 16-bit counters, the left one started 6 counts below its top, the right
                                   * one 5 above 0: one of them wraps whichever way the wheels turn */
            counts[0] = (counts[0] + 65530) & 0xFFFF;
            counts[1] = (counts[1] + 5) & 0xFFFF;
            if (k && (counts[0] < 32768) != (wrap_prev[0] < 32768)) ++wraps;
            if (k && (counts[1] < 32768) != (wrap_prev[1] < 32768)) ++wraps;
            wrap_prev[0] = counts[0];
            wrap_prev[1] = counts[1];
        }
        if (k == T_FAULT - 1)
            for (i = 0; i < 3; ++i) gyro_frozen[i] = (double)gyro[i];
        if (k == T_FAULT && (fc->kind == K_NAN || fc->kind == K_INF)) {
            twddr_real bad = fc->kind == K_NAN ? (twddr_real)NAN : (twddr_real)INFINITY;
            if (fc->channel < 3) gyro[fc->channel] = bad;
            else accel[fc->channel - 3] = bad;
            injected = 1;
        }
        if (k >= T_FAULT && fc->kind == K_STUCK) {
            for (i = 0; i < 3; ++i) gyro[i] = (twddr_real)gyro_frozen[i];
            injected = 1;
        }
        if (k >= T_FAULT && fc->kind == K_SATURATED) {
            accel[0] = (twddr_real)afs;
            injected = 1;
        }
        if (fc->kind == K_DT0) {
            e.ts = k == T_FAULT ? 0 : (twddr_real)ts;
            injected = k == T_FAULT;
        }
        /* the supervisor: reset a latched estimator and cascade once the inputs read good again */
        if (e.fault.flags || c.fault.flags) {
            int ok = 1;
            for (i = 0; i < 3; ++i) ok &= isfinite(gyro[i]) && isfinite(accel[i]) && fabs((double)accel[i]) < afs;
            ok &= !injected && e.ts > 0;
            good = ok ? good + 1 : 0;
            if (good >= GOOD_BEFORE_RESET) {
                twddr_estimator_reset(&e);
                good = 0;
                recovered = 1;
            }
        }
        twddr_estimator_update(&e, gyro, accel, counts, est);
        if (k == 0 || (recovered && !e.fault.flags && c.fault.flags)) {
            twddr_cascade_reset(&c, est[TWDDR_EST_ALPHA], est[TWDDR_EST_V], est[TWDDR_EST_THETA_DOT]);
        }
        twddr_cascade_update(&c, 0, 0, est[TWDDR_EST_ALPHA], est[TWDDR_EST_V], est[TWDDR_EST_THETA_DOT], 0, tau);
        est_flags |= e.fault.flags;
        ctl_flags |= c.fault.flags;
        if (latched_at < 0 && e.fault.flags) latched_at = k;
        cmd[0] = tau[0];
        cmd[1] = tau[1];
        cmd[2] = cmd[3] = 0;
        twddr_delay_step(&dl, cmd);
        if (!(isfinite(cmd[0]) && isfinite(cmd[1]) && fabs((double)cmd[0]) <= lim && fabs((double)cmd[1]) <= lim)) {
            res.handled = 0;
            snprintf(res.why, sizeof res.why, "command (%g, %g) at sample %d", (double)cmd[0], (double)cmd[1], k);
            break;
        }
        if (c.fault.flags && (cmd[0] != 0 || cmd[1] != 0)) {
            res.handled = 0;
            snprintf(res.why, sizeof res.why, "a torque while the cascade's fault is latched, sample %d", k);
            break;
        }
        u[0] = (double)cmd[0];
        u[1] = (double)cmd[1];
        twddr_rk4_step(z, u, TWDDR_PARAMS, ts / TWDDR_N_SUB, TWDDR_N_SUB, z);
    }
    *alpha_end = z[3];
    if (res.handled) {
        if (fc->expect && (!(est_flags & fc->expect) || latched_at != T_FAULT + ((fc->kind == K_STUCK || fc->kind == K_SATURATED) ? e.persist_samples - 1 : 0))) {
            res.handled = 0;
            snprintf(res.why, sizeof res.why, "estimator fault 0x%x at sample %d, expected 0x%x at %d", (unsigned)est_flags,
                     latched_at, (unsigned)fc->expect, T_FAULT);
        } else if (!fc->expect && (est_flags || ctl_flags)) {
            res.handled = 0;
            snprintf(res.why, sizeof res.why, "a fault (0x%x, 0x%x) where the input was good", (unsigned)est_flags,
                     (unsigned)ctl_flags);
        } else if (fc->expect && !(ctl_flags & TWDDR_FAULT_ALPHA)) {
            res.handled = 0;
            snprintf(res.why, sizeof res.why, "the cascade did not latch on the estimator's NaN");
        } else if (fc->persists && !(e.fault.flags && c.fault.flags)) {
            res.handled = 0;
            snprintf(res.why, sizeof res.why, "a persisting fault not latched at the end");
        } else if (!fc->persists && !(fabs(z[3]) < 0.2 && !c.fault.flags)) {
            res.handled = 0;
            snprintf(res.why, sizeof res.why, "not upright and running at the end (alpha %.3f rad)", z[3]);
        }
    }
    if (res.handled) {
        if (fc->persists)
            snprintf(res.why, sizeof res.why, "latched 0x%03x at sample %d, zero torque since", (unsigned)est_flags,
                     latched_at);
        else if (fc->expect)
            snprintf(res.why, sizeof res.why, "latched 0x%03x at sample %d, reset after %d good samples, upright",
                     (unsigned)est_flags, latched_at, GOOD_BEFORE_RESET);
        else
            snprintf(res.why, sizeof res.why, "%s", fc->kind == K_DELAY ? "refused (-1), no delay, upright"
                                                                       : "no fault, upright");
    }
    return res;
}

int main(int argc, char **argv)
{
    int i, handled = 0, ran = 0;
    double clean_alpha;
    const fault_case clean = {"none", K_DELAY, 0, 0, 0};
    (void)run_case(&clean, &clean_alpha); /* the run without a wrapping counter, for the wrap case */
    for (i = 0; i < N_CASES; ++i) {
        result r;
        double alpha;
        if (argc > 1 && strcmp(argv[1], CASES[i].name) != 0 && atoi(argv[1]) != i + 1) continue;
        r = run_case(&CASES[i], &alpha);
        if (CASES[i].kind == K_WRAP && r.handled) {
            if (alpha != clean_alpha) {
                r.handled = 0;
                snprintf(r.why, sizeof r.why, "the run differs from the one with 32-bit counters");
            } else {
                snprintf(r.why, sizeof r.why, "no fault in %d wraps, the same run as with 32-bit counters, upright", wraps);
                if (!wraps) {
                    r.handled = 0;
                    snprintf(r.why, sizeof r.why, "no counter wrapped");
                }
            }
        }
        ++ran;
        handled += r.handled;
        printf("fault %-16s %s: %s (alpha %+.4f rad at %.1f s)\n", CASES[i].name, r.handled ? "handled" : "NOT HANDLED",
               r.why, alpha, N_STEPS * (double)TWDDR_SAMPLE_TIME_S);
    }
    if (!ran) {
        fprintf(stderr, "twddr_faults: no case %s\n", argv[1]);
        return 2;
    }
    printf("faults: %d of %d handled (twddr_real of %d bytes)\n", handled, ran, twddr_control_real_size());
    return handled == ran ? 0 : 1;
}
