/* twddr_sil.c: software in the loop: the C controller against the generated plant (make firmware).
 *
 * Usage: twddr_sil [STEPS [MODE]]
 * Runs stationary target 7.3a (target at (10, 10) m, from rest at the origin) for STEPS control
 * periods (default 20 s): the planner and the cascade of twddr_config.h, their torques held over
 * each period on the generated torque-driven model (twddr_rk4_step, TWDDR_N_SUB steps), and
 * prints where the robot is every 5 s and at the end. MODE "controller" runs the controller
 * alone on a synthetic pose (no plant), for the instruction counts of the controller
 * (valgrind --tool=callgrind); MODE "loop" (default) the whole simulated step. "lqr" and
 * "lqr-loop" the same with the LQR of twddr_config.h (TWDDR_HAS_LQR) instead of the cascade (it
 * reads the pitch rate too); "kalman" the Kalman filter's sample alone (twddr_kalman_update on
 * synthetic readings; TWDDR_HAS_KALMAN).
 */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <math.h>

#include "twddr_control.h"
#include "twddr_config.h"
#include "twddr_model.h"

int main(int argc, char **argv)
{
    twddr_cascade c = TWDDR_CASCADE;
    twddr_planner pl = TWDDR_PLANNER;
#if TWDDR_HAS_LQR
    twddr_lqr lq = TWDDR_LQR;
#endif
#if TWDDR_HAS_KALMAN
    twddr_kalman kf = TWDDR_KALMAN;
#endif
    double z[TWDDR_NX] = {0, 0, 0, 0, 0, 0, 0}, u[TWDDR_NU] = {0, 0, 0, 0};
    const double ts = (double)TWDDR_SAMPLE_TIME_S, tx = 10.0, ty = 10.0;
    long steps = argc > 1 ? atol(argv[1]) : (long)(20.0 / ts + 0.5), k;
    const char *mode = argc > 2 ? argv[2] : "loop";
    int lqr = strcmp(mode, "lqr") == 0 || strcmp(mode, "lqr-loop") == 0, kalman = strcmp(mode, "kalman") == 0;
    int controller_only = strcmp(mode, "controller") == 0 || strcmp(mode, "lqr") == 0;
    double max_alpha = 0.0, acc = 0.0;
    long every = (long)(5.0 / ts + 0.5);
    if (!lqr && !kalman && strcmp(mode, "loop") != 0 && !controller_only) {
        fprintf(stderr, "usage: twddr_sil [STEPS [controller|loop|lqr|lqr-loop|kalman]]\n");
        return 2;
    }
    if ((lqr && !TWDDR_HAS_LQR) || (kalman && !TWDDR_HAS_KALMAN)) {
        fprintf(stderr, "twddr_sil: twddr_config.h has no %s\n", lqr ? "LQR" : "Kalman filter");
        return 2;
    }
    twddr_cascade_reset(&c, 0, 0, 0);
    twddr_planner_reset(&pl, 0);
#if TWDDR_HAS_LQR
    twddr_lqr_reset(&lq, 0, 0, 0);
#endif
#if TWDDR_HAS_KALMAN
    twddr_kalman_reset(&kf);
    if (kalman) { /* the filter alone on synthetic readings: its cost per sample */
        for (k = 0; k < steps; ++k) {
            double s = 1e-4 * (double)(k % 1000);
            twddr_real gyro[3], accel[3], held[2], out[6];
            int64_t counts[2];
            gyro[0] = (twddr_real)(0.01 * s);
            gyro[1] = (twddr_real)s;
            gyro[2] = (twddr_real)(0.5 * s);
            accel[0] = (twddr_real)(-0.1 * s);
            accel[1] = 0;
            accel[2] = (twddr_real)9.8;
            counts[0] = (int64_t)(k / 3);
            counts[1] = (int64_t)(k / 4);
            held[0] = (twddr_real)s;
            held[1] = (twddr_real)(-s);
            twddr_kalman_update(&kf, gyro, accel, counts, held, out);
            acc += (double)out[0];
        }
        printf("twddr_sil: %ld Kalman filter steps (checksum %.6g)\n", steps, acc);
        return 0;
    }
#endif
    for (k = 0; k < steps; ++k) {
        twddr_real sp[2], tau[2];
        if (controller_only) { /* a synthetic pose: the controller's cost alone */
            double s = 1e-4 * (double)(k % 1000);
            twddr_planner_step(&pl, (twddr_real)tx, (twddr_real)ty, (twddr_real)s, (twddr_real)(2 * s),
                               (twddr_real)(0.1 * s), (twddr_real)s, sp);
#if TWDDR_HAS_LQR
            if (lqr)
                twddr_lqr_update(&lq, sp[0], sp[1], (twddr_real)(0.01 * s), (twddr_real)s, (twddr_real)(0.5 * s),
                                 (twddr_real)(0.2 * s), 0, tau);
            else
#endif
                twddr_cascade_update(&c, sp[0], sp[1], (twddr_real)(0.01 * s), (twddr_real)s, (twddr_real)(0.5 * s),
                                     0, tau);
            acc += (double)tau[0];
            continue;
        }
        twddr_planner_step(&pl, (twddr_real)tx, (twddr_real)ty, (twddr_real)z[0], (twddr_real)z[1],
                           (twddr_real)z[2], (twddr_real)z[4], sp);
#if TWDDR_HAS_LQR
        if (lqr)
            twddr_lqr_update(&lq, sp[0], sp[1], (twddr_real)z[3], (twddr_real)z[4], (twddr_real)z[5],
                             (twddr_real)z[6], 0, tau);
        else
#endif
            twddr_cascade_update(&c, sp[0], sp[1], (twddr_real)z[3], (twddr_real)z[4], (twddr_real)z[5], 0, tau);
        u[0] = (double)tau[0];
        u[1] = (double)tau[1];
        twddr_rk4_step(z, u, TWDDR_PARAMS, ts / TWDDR_N_SUB, TWDDR_N_SUB, z);
        if (fabs(z[3]) > max_alpha) max_alpha = fabs(z[3]);
        if (!(fabs(z[3]) <= 1.5707963267948966)) {
            printf("twddr_sil: fell at t = %.3f s\n", (double)(k + 1) * ts);
            return 1;
        }
        if ((k + 1) % every == 0 || k + 1 == steps)
            printf("twddr_sil: t = %5.1f s  x = %8.4f m  y = %8.4f m  distance to target %.4f m  v = %+.4f m/s  "
                   "alpha = %+.5f rad\n", (double)(k + 1) * ts, z[0], z[1], hypot(tx - z[0], ty - z[1]), z[4], z[3]);
    }
    if (controller_only) printf("twddr_sil: %ld controller steps (checksum %.6g)\n", steps, acc);
    else printf("twddr_sil: %s: largest |alpha| %.4f rad; twddr_real of %d bytes\n", lqr ? "LQR" : "cascade",
                max_alpha, twddr_control_real_size());
    return 0;
}
