/* twddr_replay.c: replay test vectors through the C controller and compare (make firmware).
 *
 * Usage: twddr_replay VECTORS RTOL [cascade|lqr|kalman]
 * VECTORS: a file `python -m twddr_gen.firmware` writes, one control step a line, the inputs and then
 *   the outputs the Python controller gave:
 *   cascade (vectors.txt): target_x target_y x y theta alpha v theta_dot | v_sp theta_dot_sp tau_L tau_R,
 *     through twddr_planner_step and twddr_cascade_update;
 *   lqr (vectors_lqr.txt): target_x target_y x y theta alpha v theta_dot alpha_dot | v_sp theta_dot_sp
 *     tau_L tau_R, through twddr_planner_step and twddr_lqr_update (needs TWDDR_HAS_LQR);
 *   kalman (vectors_kalman.txt): gyro_x gyro_y gyro_z accel_x accel_y accel_z count_L count_R u_L_before
 *     u_R_before | alpha_hat v_hat theta_dot_hat alpha_dot_hat, through twddr_kalman_update (needs
 *     TWDDR_HAS_KALMAN);
 * with the configuration of twddr_config.h. The outputs are compared per column, relative to the
 * column's largest magnitude (floored at 1e-6). Prints the largest error of each column; exit status
 * 0 if every one is within RTOL, 1 if not, 2 on bad input. Build it for your target and precision
 * (-DTWDDR_FLOAT) to check your own build.
 */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <math.h>

#include "twddr_control.h"
#include "twddr_config.h"

#define MAX_STEPS 200000
#define MAX_COL 14
#define NOUT 4

static double rows[MAX_STEPS][MAX_COL];
static double got[MAX_STEPS][NOUT];

/* Read up to MAX_STEPS lines of ncol numbers; returns the count, or -1 (message printed). */
static int read_vectors(const char *path, int ncol)
{
    FILE *f = fopen(path, "r");
    char line[4096];
    int n = 0;
    if (!f) {
        fprintf(stderr, "twddr_replay: cannot open %s; run `python -m twddr_gen.firmware` first\n", path);
        return -1;
    }
    while (n < MAX_STEPS && fgets(line, sizeof line, f)) {
        char *p = line, *end;
        int j;
        if (line[0] == '#') continue;
        for (j = 0; j < ncol; ++j) {
            rows[n][j] = strtod(p, &end);
            if (end == p) {
                fprintf(stderr, "twddr_replay: %s: line %d does not have %d numbers\n", path, n + 1, ncol);
                fclose(f);
                return -1;
            }
            p = end;
        }
        ++n;
    }
    fclose(f);
    return n;
}

int main(int argc, char **argv)
{
    static const char *names[3][NOUT] = {{"v_sp", "theta_dot_sp", "tau_L", "tau_R"},
                                         {"v_sp", "theta_dot_sp", "tau_L", "tau_R"},
                                         {"alpha_hat", "v_hat", "theta_dot_hat", "alpha_dot_hat"}};
    const char *mode_name = argc > 3 ? argv[3] : "cascade";
    int mode = strcmp(mode_name, "cascade") == 0 ? 0 : strcmp(mode_name, "lqr") == 0 ? 1
             : strcmp(mode_name, "kalman") == 0 ? 2 : -1;
    int ncol, nin, n, k, j, bad = 0;
    double rtol;
    if ((argc != 3 && argc != 4) || mode < 0) {
        fprintf(stderr, "usage: twddr_replay VECTORS RTOL [cascade|lqr|kalman]\n");
        return 2;
    }
    if ((mode == 1 && !TWDDR_HAS_LQR) || (mode == 2 && !TWDDR_HAS_KALMAN)) {
        fprintf(stderr, "twddr_replay: twddr_config.h has no %s; design one for the profile first\n", mode_name);
        return 2;
    }
    nin = mode == 0 ? 8 : (mode == 1 ? 9 : 10);
    ncol = nin + NOUT;
    rtol = atof(argv[2]);
    n = read_vectors(argv[1], ncol);
    if (n < 0) return 2;
    if (n == 0) {
        fprintf(stderr, "twddr_replay: %s has no vectors\n", argv[1]);
        return 2;
    }
    if (mode == 0 || mode == 1) {
        twddr_cascade c = TWDDR_CASCADE;
        twddr_planner pl = TWDDR_PLANNER;
#if TWDDR_HAS_LQR
        twddr_lqr lq = TWDDR_LQR;
        twddr_lqr_reset(&lq, (twddr_real)rows[0][5], (twddr_real)rows[0][6], (twddr_real)rows[0][7]);
#endif
        twddr_cascade_reset(&c, (twddr_real)rows[0][5], (twddr_real)rows[0][6], (twddr_real)rows[0][7]);
        twddr_planner_reset(&pl, (twddr_real)rows[0][4]);
        for (k = 0; k < n; ++k) {
            const double *r = rows[k];
            twddr_real sp[2], tau[2];
            twddr_planner_step(&pl, (twddr_real)r[0], (twddr_real)r[1], (twddr_real)r[2], (twddr_real)r[3],
                               (twddr_real)r[4], (twddr_real)r[6], sp);
#if TWDDR_HAS_LQR
            if (mode == 1)
                twddr_lqr_update(&lq, sp[0], sp[1], (twddr_real)r[5], (twddr_real)r[6], (twddr_real)r[7],
                                 (twddr_real)r[8], 0, tau);
            else
#endif
                twddr_cascade_update(&c, sp[0], sp[1], (twddr_real)r[5], (twddr_real)r[6], (twddr_real)r[7], 0, tau);
            got[k][0] = sp[0];
            got[k][1] = sp[1];
            got[k][2] = tau[0];
            got[k][3] = tau[1];
        }
    }
#if TWDDR_HAS_KALMAN
    if (mode == 2) {
        twddr_kalman kf = TWDDR_KALMAN;
        twddr_kalman_reset(&kf);
        for (k = 0; k < n; ++k) {
            const double *r = rows[k];
            twddr_real gyro[3], accel[3], held[2], out[6];
            int64_t counts[2];
            for (j = 0; j < 3; ++j) {
                gyro[j] = (twddr_real)r[j];
                accel[j] = (twddr_real)r[3 + j];
            }
            counts[0] = (int64_t)r[6];
            counts[1] = (int64_t)r[7];
            held[0] = (twddr_real)r[8];
            held[1] = (twddr_real)r[9];
            twddr_kalman_update(&kf, gyro, accel, counts, held, out);
            got[k][0] = out[0];
            got[k][1] = out[1];
            got[k][2] = out[2];
            got[k][3] = out[5];
        }
    }
#endif
    printf("twddr_replay: %d steps of the %s, twddr_real of %d bytes\n", n, mode == 2 ? "Kalman filter" :
           (mode == 1 ? "planner and LQR" : "planner and cascade"), twddr_control_real_size());
    for (j = 0; j < NOUT; ++j) {
        double scale = 1e-6, err = 0.0;
        int worst = 0;
        for (k = 0; k < n; ++k) scale = fabs(rows[k][nin + j]) > scale ? fabs(rows[k][nin + j]) : scale;
        for (k = 0; k < n; ++k) {
            double e = fabs(got[k][j] - rows[k][nin + j]) / scale;
            if (e > err) {
                err = e;
                worst = k;
            }
        }
        printf("  %-13s largest error %.3g of its largest value %.6g (step %d)%s\n", names[mode][j], err, scale,
               worst, err <= rtol ? "" : "  ABOVE THE TOLERANCE");
        bad |= !(err <= rtol);
    }
    printf("twddr_replay: %s (tolerance %g)\n", bad ? "FAILED" : "passed", rtol);
    return bad ? 1 : 0;
}
