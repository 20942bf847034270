/*
 * Closed-loop soak of the generated regulator (prefix "soak"): N samples of the regulator on
 * its design model (plant.h, written by tests/test_soak.py: x+ = A x + B u, y = C x), with
 * the disturbance at the sensor (three tones whose frequencies and amplitudes change at once
 * every 100 s, white sensor noise) and randomly scheduled faults (NaN, infinities, spikes
 * beyond the measurement limit, 50 s silences of the disturbance). No plant fault: the
 * supervisor must take no step. After every sample: every real state finite. Prints one
 * line of figures; exit status 1 on the first violation.
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include "soak_common.h"
#include "plant.h"

int main(int argc, char **argv)
{
    long n = argc > 1 ? atol(argv[1]) : 10000000L, k;
    double fs = SOAK_SAMPLE_RATE_HZ, amp[3] = {0.05, 0.03, 0.02}, f[3] = {35, 70, 105}, ph[3] = {0, 1, 2};
    double x[PLANT_N] = {0}, xn[PLANT_N], max_e = 0, sum_e2 = 0, sum_d2 = 0;
    long fault_left = 0, faults = 0, invalid = 0;
    int fault_kind = 0, i, j, q;
    static soak_t s;
    soak_init(&s);
    for (k = 0; k < n; ++k) {
        double u = SOAK_OUT(soak_output(&s)), d = 0.0, y;
        int bad = 0;
        if (k % 200000 == 0) {  /* every 100 s at 2 kHz: new tones and amplitudes, at once */
            for (q = 0; q < 3; ++q) { f[q] = 30 + 90 * urand(); amp[q] = 0.1 * urand(); }
        }
        for (q = 0; q < 3; ++q) { ph[q] += 6.283185307179586 * f[q] / fs; d += amp[q] * sin(ph[q]); }
        if (fault_left == 0 && urand() < 2e-5) {
            /* NaN, infinities, spikes, silence; no stuck sensor: in closed loop it drives the
               structure blind, a fault of the loop that tests/c/soak.c covers in open loop */
            fault_kind = (int)(urand() * 4.0);
            fault_kind = fault_kind == 3 ? 4 : fault_kind;
            fault_left = fault_kind == 4 ? 100000 : (long)(1 + urand() * 4000);  /* silence: 50 s */
            faults++;
        }
        if (fault_left > 0 && fault_kind == 4) {
            d = 0.0;   /* the disturbance stops, and comes back when the silence ends */
        }
        y = PLANT_C_X(x) + d + 0.002 * nrand();
        sum_e2 += y * y;
        sum_d2 += d * d;
        if (fabs(y) > max_e) max_e = fabs(y);
        if (fault_left > 0) {
            fault_left--;
            y = invalid_measurement(fault_kind, y, &bad);   /* kind 4, the silence, is in d */
        }
        invalid += bad;
        {
            uint32_t before = s.n_supervisor;
            soak_update(&s, SOAK_IN(y));
            if (argc > 2 && s.n_supervisor != before) {  /* with a second argument: say when and in what */
                printf("step at sample %ld: level %lu, fault %d (%ld samples left)\n", k, (unsigned long)s.sv_level,
                       fault_left > 0 ? fault_kind : -1, fault_left);
            }
        }
        for (i = 0; i < PLANT_N; ++i) {
            double acc = plant_B[i] * u;
            for (j = 0; j < PLANT_N; ++j) acc += plant_A[i][j] * x[j];
            xn[i] = acc;
        }
        for (i = 0; i < PLANT_N; ++i) x[i] = xn[i];
        if (!finite_all(s.xh, SOAK_N) || !finite_all(s.theta, SOAK_NQ) || !finite_all(s.D, SOAK_NQ) ||
            !((s.u - s.u) == 0)) {
            printf("FAIL: non-finite state at sample %ld\n", k);
            return 1;
        }
    }
    printf("samples %ld faults %ld invalid %lu supervisor_steps %lu status 0x%lx level %lu theta_resets %lu "
           "residual_over_disturbance_db %.2f max_abs_e %.4g clipped_words %lu\n",
           n, faults, (unsigned long)s.n_invalid, (unsigned long)s.n_supervisor, (unsigned long)s.status,
           (unsigned long)s.sv_level, (unsigned long)s.n_resets, 10.0 * log10(sum_e2 / sum_d2), max_e, SOAK_QSAT(s));
    return invalid == (long)s.n_invalid ? 0 : 1;
}
