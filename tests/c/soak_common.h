/* What the soaks share: a xorshift generator (the same sequence on every host, unlike rand())
   and the finiteness check of the regulator's real-typed state (written so that NaN fails it). */
#ifndef SOAK_COMMON_H
#define SOAK_COMMON_H
#include <math.h>
#include "soak.h"

static unsigned long long rng = 88172645463325252ull;
static double urand(void) { rng ^= rng << 13; rng ^= rng >> 7; rng ^= rng << 17; return (double)(rng >> 11) / 9007199254740992.0; }
static double nrand(void) { double u = urand() + 1e-300, v = urand(); return sqrt(-2.0 * log(u)) * cos(6.283185307179586 * v); }

static int finite_all(const soak_real_t *x, int n) { int i; for (i = 0; i < n; ++i) { if (!((x[i] - x[i]) == 0)) return 0; } return 1; }

/* The invalid measurements both soaks schedule: kind 0 NaN, 1 an infinity, 2 a spike beyond the
   measurement limit on 1 % of the samples; y otherwise. *bad is set when the value is invalid. */
static double invalid_measurement(int kind, double y, int *bad)
{
    switch (kind) {
    case 0: *bad = 1; return NAN;
    case 1: *bad = 1; return (urand() < 0.5) ? INFINITY : -INFINITY;
    case 2: if (urand() < 0.01) { *bad = 1; return 100.0 * SOAK_MEASUREMENT_LIMIT; } return y;
    default: return y;
    }
}
#endif
