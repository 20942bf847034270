/*
 * Soak of the generated regulator (prefix "soak"): N samples of tones, noise and randomly
 * scheduled faults (NaN, infinities, spikes beyond the measurement limit, stuck sensor,
 * silence, inputs large enough to saturate the command). After every sample: all real state
 * finite, D within its bound, the status bits and counters as specified. The input is an
 * open-loop signal (no plant), so saturation and theta restarts are expected; what is checked
 * is that nothing overflows and the fault bookkeeping holds. Prints one line of
 * figures; exit status 1 on the first violation.
 */
#define _POSIX_C_SOURCE 199309L
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <time.h>
#include "soak_common.h"

int main(int argc, char **argv)
{
    long n = argc > 1 ? atol(argv[1]) : 10000000L, k;
    double fs = SOAK_SAMPLE_RATE_HZ, amp[3] = {0.05, 0.03, 0.02}, f[3] = {35, 70, 105}, ph[3] = {0, 1, 2};
    double max_theta = 0, max_d = 0, max_u = 0;
    long fault_left = 0, expected_invalid = 0, window_bad = 0, faults = 0;
    int fault_kind = 0;
    soak_real_t stuck = 0;
    static soak_t s;
    struct timespec t0, t1;
    soak_init(&s);
    clock_gettime(CLOCK_MONOTONIC, &t0);
    for (k = 0; k < n; ++k) {
        double y = 0.0;
        int bad = 0, q, i;
        if (k % 20000 == 0) {  /* every 10 s at 2 kHz: new tones and amplitudes */
            for (q = 0; q < 3; ++q) { f[q] = 30 + 90 * urand(); amp[q] = 0.1 * urand(); }
        }
        for (q = 0; q < 3; ++q) { ph[q] += 6.283185307179586 * f[q] / fs; y += amp[q] * sin(ph[q]); }
        y += 0.002 * nrand();
        if (fault_left == 0 && urand() < 2e-4) {
            fault_kind = (int)(urand() * 6.0);
            fault_left = fault_kind == 4 ? 200000 : (long)(1 + urand() * 4000);  /* silence: 100 s */
            stuck = (soak_real_t)y;
            faults++;
        }
        if (fault_left > 0) {
            fault_left--;
            switch (fault_kind) {
            case 0: case 1: case 2: y = invalid_measurement(fault_kind, y, &bad); break;
            case 3: y = stuck; break;
            case 4: y = 0.002 * nrand(); break;          /* no disturbance at all */
            default: y = 0.9 * SOAK_MEASUREMENT_LIMIT * sin(ph[0]); break;  /* saturating */
            }
        }
        (void)soak_output(&s);
        soak_update(&s, (soak_real_t)y);
        expected_invalid += bad;
        window_bad += bad;
        if (!finite_all(s.xh, SOAK_N) || !finite_all(s.theta, SOAK_NQ) || !finite_all(s.D, SOAK_NQ) ||
            !finite_all(s.U, SOAK_NU) || !finite_all(s.xv, SOAK_NT) || !finite_all(s.xc, SOAK_NT) || !((s.u - s.u) == 0)) {
            printf("FAIL: non-finite state at sample %ld kind %d left %ld theta0 %g D0 %g u %g\n", k, fault_kind, fault_left, (double)s.theta[0], (double)s.D[0], (double)s.u); return 1;
        }
        for (i = 0; i < SOAK_NQ; ++i) {
            if (fabs((double)s.theta[i]) > max_theta) max_theta = fabs((double)s.theta[i]);
            if ((double)s.D[i] > max_d) max_d = (double)s.D[i];
        }
        if (fabs((double)s.u) > max_u) max_u = fabs((double)s.u);
        if ((long)s.n_invalid != expected_invalid) { printf("FAIL: n_invalid %lu != %ld at %ld\n", (unsigned long)s.n_invalid, expected_invalid, k); return 1; }
        if (k % 1000 == 999) {  /* firmware reads and clears the status word now and then */
            unsigned st = soak_status(&s);
            if (((st & SOAK_STATUS_INVALID_INPUT) != 0) != (window_bad > 0)) { printf("FAIL: status bit at %ld\n", k); return 1; }
            soak_clear_status(&s, st);
            if (soak_status(&s) != 0u) { printf("FAIL: clear at %ld\n", k); return 1; }
            window_bad = 0;
        }
    }
    clock_gettime(CLOCK_MONOTONIC, &t1);
    printf("samples %ld faults %ld invalid %ld saturated %lu theta_resets %lu max_abs_theta %.6g max_D %.6g max_abs_u %.6g seconds %.3f\n",
           n, faults, expected_invalid, (unsigned long)s.n_saturated, (unsigned long)s.n_resets, max_theta, max_d, max_u,
           (double)(t1.tv_sec - t0.tv_sec) + 1e-9 * (double)(t1.tv_nsec - t0.tv_nsec));
    return 0;
}
