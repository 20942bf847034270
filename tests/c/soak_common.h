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

/* The measurement into the regulator and the command out of it: volts in float, the words of
   a q31 regulator (a NaN or an infinity is the no-measurement word, as a failed conversion). */
#ifdef YKGEN_Q31
static soak_real_t soak_in(double y)
{
    double w;
    if (!((y - y) == 0)) return SOAK_Y_NONE;
    w = floor(y * (double)(1LL << SOAK_Y_FRAC_BITS) + 0.5);
    if (w > 2147483647.0) w = 2147483647.0;
    if (w < -2147483647.0) w = -2147483647.0;
    return (soak_real_t)w;
}
#define SOAK_IN(y) soak_in(y)
#define SOAK_OUT(u) ((double)(u) / (double)(1LL << SOAK_U_FRAC_BITS))
#define SOAK_QSAT(s) ((unsigned long)(s).n_qsat)
#else
#define SOAK_IN(y) ((soak_real_t)(y))
#define SOAK_OUT(u) ((double)(u))
#define SOAK_QSAT(s) 0ul
#endif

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
