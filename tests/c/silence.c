/*
 * An hour of silence, then a tone: the generated regulator (prefix "sil") in closed loop
 * with the design's secondary path (plant.h, written by the test), sensor noise only for
 * SILENCE seconds, then a tone at the sensor. A second, fresh regulator gets the same tone
 * from its start. Both residual traces of the tone part go to the file argv[2] (doubles), so
 * the test compares how fast each converges. Prints max D and max |theta| over the silence.
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include "sil.h"
#include "plant.h"

static unsigned long long rng = 0x9E3779B97F4A7C15ull;
static double urand(void) { rng ^= rng << 13; rng ^= rng >> 7; rng ^= rng << 17; return (double)(rng >> 11) / 9007199254740992.0; }
static double nrand(void) { double u = urand() + 1e-300, v = urand(); return sqrt(-2.0 * log(u)) * cos(6.283185307179586 * v); }

static double x[PLANT_N], xn[PLANT_N];

static double plant_step(double u)
{
    int i, j;
    double y = 0.0;
    for (i = 0; i < PLANT_N; ++i) { y += plant_C[i] * x[i]; }
    for (i = 0; i < PLANT_N; ++i) {
        double acc = plant_B[i] * u;
        for (j = 0; j < PLANT_N; ++j) { acc += plant_A[i * PLANT_N + j] * x[j]; }
        xn[i] = acc;
    }
    for (i = 0; i < PLANT_N; ++i) { x[i] = xn[i]; }
    return y;
}

static double adc(double y)
{
    double q = round(y / PLANT_LSB) * PLANT_LSB;
    return q > PLANT_FS - PLANT_LSB ? PLANT_FS - PLANT_LSB : (q < -PLANT_FS ? -PLANT_FS : q);
}

/* n samples of the closed loop; tone amplitude amp (0: silence); residual into e if given */
static void run(sil_t *s, long n, double amp, double *e, double *max_d, double *max_th)
{
    long k;
    int i;
    for (k = 0; k < n; ++k) {
        double u = (double)sil_output(s);
        double y = plant_step(u) + amp * sin(6.283185307179586 * PLANT_TONE_HZ * (double)k / SIL_SAMPLE_RATE_HZ) + PLANT_NOISE * nrand();
        if (e) { e[k] = y; }
        sil_update(s, (sil_real_t)adc(y));
        if (max_d) {
            for (i = 0; i < SIL_NQ; ++i) {
                if ((double)s->D[i] > *max_d) *max_d = (double)s->D[i];
                if (fabs((double)s->theta[i]) > *max_th) *max_th = fabs((double)s->theta[i]);
            }
        }
    }
}

int main(int argc, char **argv)
{
    static sil_t a, b;
    long n_sil, n_tone = (long)(PLANT_TONE_S * SIL_SAMPLE_RATE_HZ);
    double max_d = 0.0, max_th = 0.0;
    double *ea, *eb;
    FILE *fh;
    int i;
    if (argc < 3) { return 2; }
    n_sil = (long)(atof(argv[1]) * SIL_SAMPLE_RATE_HZ);
    ea = malloc(sizeof(double) * (size_t)n_tone);
    eb = malloc(sizeof(double) * (size_t)n_tone);
    if (!ea || !eb) { return 2; }
    sil_init(&a);
    run(&a, n_tone, PLANT_TONE_AMP, ea, NULL, NULL);
    for (i = 0; i < PLANT_N; ++i) { x[i] = 0.0; }
    sil_init(&b);
    run(&b, n_sil, 0.0, NULL, &max_d, &max_th);
    run(&b, n_tone, PLANT_TONE_AMP, eb, NULL, NULL);
    fh = fopen(argv[2], "wb");
    if (!fh) { return 2; }
    fwrite(ea, sizeof(double), (size_t)n_tone, fh);
    fwrite(eb, sizeof(double), (size_t)n_tone, fh);
    fclose(fh);
    printf("silence_samples %ld max_D %.9g max_abs_theta %.9g status %u resets %lu\n", n_sil, max_d, max_th,
           (unsigned)b.status, (unsigned long)b.n_resets);
    return 0;
}
