/*
 * ykrt.h: the hand-written runtime of ykgen regulators (C99, no heap, no recursion, no libm).
 *
 * Every function is static: a generated NAME.c defines YKRT_REAL (float or double) and
 * YKRT_LAGUERRE, YKRT_KAUTZ, YKRT_KAUTZ_SECTIONS or YKRT_DELAY (the basis bank it uses) and
 * YKRT_DENSE for the dense realization, and includes this file once, so two regulators of
 * different precision or prefix link into one program without clashes, and the compiler sees
 * each call with its constant dimensions.
 *
 * The order of every floating-point operation is part of the contract with the Python
 * reference model (generator/reference.py and generator/rls.py), which performs the same
 * IEEE-754 operations in the same order. Compile with -ffp-contract=off (and never with
 * fast-math); the pragma below says the same to compilers that honour it.
 */
#ifndef YKRT_H
#define YKRT_H

#ifndef YKRT_REAL
#error "define YKRT_REAL (float or double) before including ykrt.h"
#endif

/* Bit-exactness needs IEEE arithmetic: fast-math reorders and drops operations. */
#if defined(__FAST_MATH__)
#error "ykgen regulators need IEEE arithmetic: compile without -ffast-math (docs/verify.md)"
#endif

/* No fused multiply-add, whatever the command line says where the compiler allows it: gcc
   ignores the STDC pragma (and warns) but takes its optimize pragma for every function after
   it, -ffp-contract=fast included; clang takes its own pragma, except under
   -ffp-contract=fast, which disregards pragmas (docs/verify.md lists the flags). */
#if defined(__clang__)
#pragma clang fp contract(off)
#elif defined(__GNUC__)
#pragma GCC optimize ("fp-contract=off")
#else
#pragma STDC FP_CONTRACT OFF
#endif

typedef YKRT_REAL ykrt_real;

/* a[0]*x[0] + a[1]*x[1] + ..., left to right, starting from the first product (n >= 1). */
static ykrt_real ykrt_dot(int n, const ykrt_real *a, const ykrt_real *x)
{
    ykrt_real acc = a[0] * x[0];
    int i;
    for (i = 1; i < n; ++i) {
        acc = acc + a[i] * x[i];
    }
    return acc;
}

/* out = A x for a dense row-major n x n block, each row as ykrt_dot. */
static void ykrt_dense(int n, const ykrt_real *A, const ykrt_real *x, ykrt_real *out)
{
    int i;
    for (i = 0; i < n; ++i) {
        out[i] = ykrt_dot(n, A + i * n, x);
    }
}

/*
 * The real modal form: np pairs [[s, w], [-w, s]] (pair rows: s*x_e + w*x_o and
 * s*x_o - w*x_e), then nr real poles, then one dense nd x nd block.
 */
/*
 * In place: x <- A x + b1*s1 (+ b2*s2 when b2 is not null), element by element in that
 * order, A in the modal form of ykrt_modal. One pass over x: no copy. tmp (nd elements)
 * holds the dense block's products until the whole block is read.
 */
static void ykrt_modal_step(int np, int nr, int nd, const ykrt_real *re, const ykrt_real *im,
                            const ykrt_real *real, const ykrt_real *dense, ykrt_real *x,
                            const ykrt_real *b1, ykrt_real s1, const ykrt_real *b2, ykrt_real s2,
                            ykrt_real *tmp)
{
    int i;
    for (i = 0; i < np; ++i) {
        const ykrt_real xe = x[2 * i];
        const ykrt_real xo = x[2 * i + 1];
        /* x_o's row as an addition of -w x_e (the same bits as subtracting w x_e): gcc's
           vectorizer fuses the add/subtract pair of the rows into vfmaddsub even under
           -ffp-contract=off (gcc 12, -O3 with FMA); two additions it leaves alone */
        const ykrt_real nim = -im[i];
        ykrt_real ne = re[i] * xe + im[i] * xo;
        ykrt_real no = re[i] * xo + nim * xe;
        ne = ne + b1[2 * i] * s1;
        no = no + b1[2 * i + 1] * s1;
        if (b2) {
            ne = ne + b2[2 * i] * s2;
            no = no + b2[2 * i + 1] * s2;
        }
        x[2 * i] = ne;
        x[2 * i + 1] = no;
    }
    for (i = 2 * np; i < 2 * np + nr; ++i) {
        ykrt_real v = real[i - 2 * np] * x[i];
        v = v + b1[i] * s1;
        if (b2) {
            v = v + b2[i] * s2;
        }
        x[i] = v;
    }
    if (nd > 0) {
        const int k = 2 * np + nr;
        ykrt_dense(nd, dense, x + k, tmp);
        for (i = 0; i < nd; ++i) {
            ykrt_real v = tmp[i] + b1[k + i] * s1;
            if (b2) {
                v = v + b2[k + i] * s2;
            }
            x[k + i] = v;
        }
    }
}

#ifdef YKRT_DENSE
/* In place: x <- A x + b1*s1 (+ b2*s2) for a dense row-major n x n A (tmp: n elements). */
static void ykrt_dense_step(int n, const ykrt_real *A, ykrt_real *x, const ykrt_real *b1,
                            ykrt_real s1, const ykrt_real *b2, ykrt_real s2, ykrt_real *tmp)
{
    int i;
    ykrt_dense(n, A, x, tmp);
    for (i = 0; i < n; ++i) {
        ykrt_real v = tmp[i] + b1[i] * s1;
        if (b2) {
            v = v + b2[i] * s2;
        }
        x[i] = v;
    }
}
#endif /* YKRT_DENSE */

#ifdef YKRT_LAGUERRE
/*
 * Laguerre bank, output: p = a*p_prev + r; psi_0 = g*p; psi_q+1 = s_q - a*psi_q.
 * state = [p_prev, s_0 .. s_nq-2]. Returns p (kept until the advance).
 */
static ykrt_real ykrt_laguerre_out(int nq, ykrt_real a, ykrt_real g, const ykrt_real *state,
                                   ykrt_real r, ykrt_real *psi)
{
    const ykrt_real p = a * state[0] + r;
    int q;
    psi[0] = g * p;
    for (q = 0; q + 1 < nq; ++q) {
        psi[q + 1] = state[1 + q] - a * psi[q];
    }
    return p;
}

/* Laguerre bank, advance: p_prev = p; s_q = a*s_q + c*psi_q. */
static void ykrt_laguerre_adv(int nq, ykrt_real a, ykrt_real c, ykrt_real p,
                              const ykrt_real *psi, ykrt_real *state)
{
    int q;
    state[0] = p;
    for (q = 0; q + 1 < nq; ++q) {
        state[1 + q] = a * state[1 + q] + c * psi[q];
    }
}

#endif /* YKRT_LAGUERRE */

#if defined(YKRT_KAUTZ) || defined(YKRT_KAUTZ_SECTIONS)
/*
 * Two-parameter Kautz bank, output: nq/2 second-order sections in cascade. Section k, with
 * w1 = w(k-1), w2 = w(k-2) of that section and s its input (r for the first):
 *   aw = a1*w1                         a1 = b(c - 1), shared by the next two lines
 *   w = (s - aw) + c*w2                the pole pair
 *   psi_2k = g0*(w - b*w1),  psi_2k+1 = g1*w1
 *   s = (mc*w + aw) + w2               the all-pass output, mc = -c, into section k + 1.
 * state = [w1_0, w2_0, .., w1_K-1, w2_K-1, w_0 .. w_K-1]: the newest w of each section is kept
 * there until the advance.
 */
/* Section k of the bank, for both kernels below: B .. G1 are the section's constants. */
#define YKRT_KAUTZ_SECTION(B, C, A1, MC, G0, G1)                  \
    do {                                                          \
        const ykrt_real w1 = state[2 * k];                        \
        const ykrt_real w2 = state[2 * k + 1];                    \
        const ykrt_real aw = (A1) * w1;                           \
        ykrt_real w = s - aw;                                     \
        w = w + (C) * w2;                                         \
        state[2 * nk + k] = w;                                    \
        psi[2 * k] = (G0) * (w - (B) * w1);                       \
        psi[2 * k + 1] = (G1) * w1;                               \
        s = (MC) * w + aw;                                        \
        s = s + w2;                                               \
    } while (0)

#ifdef YKRT_KAUTZ
static void ykrt_kautz_out(int nq, ykrt_real b, ykrt_real c, ykrt_real a1, ykrt_real mc,
                           ykrt_real g0, ykrt_real g1, ykrt_real *state, ykrt_real r, ykrt_real *psi)
{
    const int nk = nq / 2;
    ykrt_real s = r;
    int k;
    for (k = 0; k < nk; ++k) {
        YKRT_KAUTZ_SECTION(b, c, a1, mc, g0, g1);
    }
}
#endif

#ifdef YKRT_KAUTZ_SECTIONS
/* The same bank with a pole pair of its own in each section (youla.kautz_frequency_hz =
   "tones"): section k's constants are b[k], c[k], a1[k], mc[k], g0[k] and g1[k]. */
static void ykrt_kautz_out_k(int nq, const ykrt_real *b, const ykrt_real *c, const ykrt_real *a1,
                             const ykrt_real *mc, const ykrt_real *g0, const ykrt_real *g1,
                             ykrt_real *state, ykrt_real r, ykrt_real *psi)
{
    const int nk = nq / 2;
    ykrt_real s = r;
    int k;
    for (k = 0; k < nk; ++k) {
        YKRT_KAUTZ_SECTION(b[k], c[k], a1[k], mc[k], g0[k], g1[k]);
    }
}
#endif /* YKRT_KAUTZ_SECTIONS */

/* Kautz bank, advance: w2 = w1, w1 = w in every section. */
static void ykrt_kautz_adv(int nq, ykrt_real *state)
{
    const int nk = nq / 2;
    int k;
    for (k = 0; k < nk; ++k) {
        state[2 * k + 1] = state[2 * k];
        state[2 * k] = state[2 * nk + k];
    }
}
#endif /* YKRT_KAUTZ || YKRT_KAUTZ_SECTIONS */

#ifdef YKRT_DELAY
/*
 * Delay bank (taps every `spacing` samples) on a circular buffer of len = (nq-1)*spacing
 * inputs, so that no sample copies the whole buffer (and no compiler turns a shift loop into
 * memmove). Logical element j (j = 0 the newest, r(k-1)) is buf[(head + j) % len].
 * Output: psi_0 = r, psi_q = logical[q*spacing - 1].
 */
static void ykrt_delay_out(int nq, int spacing, int len, const ykrt_real *buf, int head,
                           ykrt_real r, ykrt_real *psi)
{
    int q;
    psi[0] = r;
    for (q = 1; q < nq; ++q) {
        psi[q] = buf[(head + q * spacing - 1) % len];
    }
}

/* Delay bank, advance: r becomes the newest element. Returns the new head. */
static int ykrt_delay_adv(int len, ykrt_real r, ykrt_real *buf, int head)
{
    if (len == 0) {
        return 0;
    }
    head = (head + len - 1) % len;
    buf[head] = r;
    return head;
}

#endif /* YKRT_DELAY */

/* Packed strictly-upper U: element (i, j), i < j, at j*(j-1)/2 + i (column by column). */
#define YKRT_UIDX(i, j) ((j) * ((j) - 1) / 2 + (i))

/*
 * Bierman's U-D update of P = U D U^T with forgetting (see generator/rls.py for the order):
 * beta_0 = 1; per j: f_j = phi_j + U_0j phi_0 + ... (column j before it changes), g_j = D_j f_j,
 * beta' = beta + f_j g_j, inv' = 1/beta', D_j = min(((D_j beta) inv') inv_lambda, d_max),
 * mu = -(f_j inv), U_ij += k_i mu, k_i += U_ij(old) g_j for i < j, k_j = g_j.
 * Gain K = k * inv_n, returned in k (n elements). n divisions.
 */
/* Every dimension is a compile-time constant once these static functions are inlined, so the
   loops can be unrolled in full: then k and phi live in registers instead of memory. */
#if defined(__clang__)
#define YKRT_UNROLL _Pragma("clang loop unroll(full)")
#elif defined(__GNUC__) && __GNUC__ >= 8
#define YKRT_UNROLL _Pragma("GCC unroll 64")
#else
#define YKRT_UNROLL
#endif

static void ykrt_ud_update(int n, ykrt_real *U, ykrt_real *D, const ykrt_real *phi,
                           ykrt_real inv_lambda, ykrt_real d_max, ykrt_real *k)
{
    ykrt_real beta = (ykrt_real)1;
    ykrt_real inv = (ykrt_real)1;
    int i, j;
    YKRT_UNROLL
    for (j = 0; j < n; ++j) {
        ykrt_real fj = phi[j];
        ykrt_real gj, beta_new, inv_new, d, mu;
        YKRT_UNROLL
        for (i = 0; i < j; ++i) {
            fj = fj + U[YKRT_UIDX(i, j)] * phi[i];
        }
        gj = D[j] * fj;
        beta_new = beta + fj * gj;
        inv_new = (ykrt_real)1 / beta_new;
        d = ((D[j] * beta) * inv_new) * inv_lambda;
        mu = -(fj * inv);
        D[j] = (d <= d_max) ? d : d_max;
        YKRT_UNROLL
        for (i = 0; i < j; ++i) {
            const ykrt_real uij = U[YKRT_UIDX(i, j)];
            U[YKRT_UIDX(i, j)] = uij + k[i] * mu;
            k[i] = k[i] + uij * gj;
        }
        k[j] = gj;
        beta = beta_new;
        inv = inv_new;
    }
    YKRT_UNROLL
    for (j = 0; j < n; ++j) {
        k[j] = k[j] * inv;
    }
}

/* Clip to [-umax, umax] by comparisons (NaN passes through, as in the reference). */
static ykrt_real ykrt_sat(ykrt_real u, ykrt_real umax)
{
    if (u > umax) {
        return umax;
    }
    if (u < -umax) {
        return -umax;
    }
    return u;
}

#endif /* YKRT_H */
