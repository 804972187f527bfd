/* twddr_replay.c: replay test vectors through the C controller and compare (make firmware).
 *
 * Usage: twddr_replay VECTORS RTOL
 * VECTORS: the file `python -m twddr_gen.firmware` writes (vectors.txt): one control step a line,
 *   target_x target_y x y theta alpha v theta_dot | v_sp theta_dot_sp tau_L tau_R,
 *   the inputs of the controller and the outputs the Python controller gave.
 * Each line goes through twddr_planner_step and twddr_cascade_update (the configuration of
 * twddr_config.h); the outputs are compared per column, relative to the column's largest
 * magnitude (floored at 1e-6). Prints the largest error of each column; exit status 0 if every
 * one is within RTOL, 1 if not, 2 on bad input. Build it for your target and precision
 * (-DTWDDR_FLOAT) to check your own build.
 */
#include <stdio.h>
#include <stdlib.h>
#include <math.h>

#include "twddr_control.h"
#include "twddr_config.h"

#define MAX_STEPS 200000
#define NCOL 12

static double rows[MAX_STEPS][NCOL];
static double got[MAX_STEPS][4];

int main(int argc, char **argv)
{
    static const char *names[4] = {"v_sp", "theta_dot_sp", "tau_L", "tau_R"};
    twddr_cascade c = TWDDR_CASCADE;
    twddr_planner pl = TWDDR_PLANNER;
    FILE *f;
    char line[4096];
    int n = 0, k, j, bad = 0;
    double rtol;
    if (argc != 3) {
        fprintf(stderr, "usage: twddr_replay VECTORS RTOL\n");
        return 2;
    }
    rtol = atof(argv[2]);
    f = fopen(argv[1], "r");
    if (!f) {
        fprintf(stderr, "twddr_replay: cannot open %s; run `python -m twddr_gen.firmware` first\n", argv[1]);
        return 2;
    }
    while (n < MAX_STEPS && fgets(line, sizeof line, f)) {
        double *r = rows[n];
        if (line[0] == '#') continue;
        if (sscanf(line, "%lf %lf %lf %lf %lf %lf %lf %lf %lf %lf %lf %lf", r, r + 1, r + 2, r + 3, r + 4, r + 5,
                   r + 6, r + 7, r + 8, r + 9, r + 10, r + 11) != NCOL) {
            fprintf(stderr, "twddr_replay: %s: line %d does not have %d numbers\n", argv[1], n + 1, NCOL);
            fclose(f);
            return 2;
        }
        ++n;
    }
    fclose(f);
    if (n == 0) {
        fprintf(stderr, "twddr_replay: %s has no vectors\n", argv[1]);
        return 2;
    }
    twddr_cascade_reset(&c, (twddr_real)rows[0][5], (twddr_real)rows[0][6], (twddr_real)rows[0][7]);
    twddr_planner_reset(&pl, (twddr_real)rows[0][4]);
    for (k = 0; k < n; ++k) {
        const double *r = rows[k];
        twddr_real sp[2], tau[2];
        twddr_planner_step(&pl, (twddr_real)r[0], (twddr_real)r[1], (twddr_real)r[2], (twddr_real)r[3],
                           (twddr_real)r[4], (twddr_real)r[6], sp);
        twddr_cascade_update(&c, sp[0], sp[1], (twddr_real)r[5], (twddr_real)r[6], (twddr_real)r[7], 0, tau);
        got[k][0] = sp[0];
        got[k][1] = sp[1];
        got[k][2] = tau[0];
        got[k][3] = tau[1];
    }
    printf("twddr_replay: %d steps, twddr_real of %d bytes\n", n, twddr_control_real_size());
    for (j = 0; j < 4; ++j) {
        double scale = 1e-6, err = 0.0;
        int worst = 0;
        for (k = 0; k < n; ++k) scale = fabs(rows[k][8 + j]) > scale ? fabs(rows[k][8 + j]) : scale;
        for (k = 0; k < n; ++k) {
            double e = fabs(got[k][j] - rows[k][8 + j]) / scale;
            if (e > err) {
                err = e;
                worst = k;
            }
        }
        printf("  %-13s largest error %.3g of its largest value %.6g (step %d)%s\n", names[j], err, scale, worst,
               err <= rtol ? "" : "  ABOVE THE TOLERANCE");
        bad |= !(err <= rtol);
    }
    printf("twddr_replay: %s (tolerance %g)\n", bad ? "FAILED" : "passed", rtol);
    return bad ? 1 : 0;
}
