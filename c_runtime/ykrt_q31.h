/*
 * ykrt_q31.h: the fixed-point runtime of ykgen regulators (C99, no heap, no recursion, no libm,
 * no floating point).
 *
 * Words are int32_t, each signal and coefficient array with its own binary point (the
 * generated NAME.c says which). Products and sums are int64_t and exact: the generator
 * chooses every coefficient's format with guard bits so that no sum can overflow 64 bits,
 * so their order is free. The only roundings are the right shifts that store a sum in a word,
 * ykq_rnd (round half up), and every such store saturates at +/-(2^31 - 1) and counts the
 * saturation. The Python reference (generator/codegen/fixed.py) performs the same integer
 * operations, so the bits agree on every core whatever the compiler flags.
 *
 * The one thing C99 leaves to the implementation here is the right shift of a negative
 * value: every compiler ykgen supports (gcc, clang, and the cross compilers of its targets)
 * shifts arithmetically; the check below refuses one that does not.
 */
#ifndef YKRT_Q31_H
#define YKRT_Q31_H

#include <stdint.h>

typedef char ykq_arithmetic_shift_check[((-1 >> 1) == -1 && ((int64_t)-3 >> 1) == -2) ? 1 : -1];

#define YKQ_WMAX ((int64_t)2147483647)

/* The generated NAME.c defines the fraction bits of the linear parts' poles (YKQ_FA) and of
   the basis bank's constants (YKQ_FK): one constant shift each. */
#if !defined(YKQ_FA) || !defined(YKQ_FK) || !defined(YKQ_F_U)
#error "define YKQ_FA, YKQ_FK and the U-D formats (YKQ_F_U ...) before including ykrt_q31.h"
#endif

#if defined(__clang__)
#define YKQ_UNROLL _Pragma("clang loop unroll(full)")
#elif defined(__GNUC__) && __GNUC__ >= 8
#define YKQ_UNROLL _Pragma("GCC unroll 64")
#else
#define YKQ_UNROLL
#endif

/* a 2^k for k >= 0, without the undefined left shift of a negative value. */
#define YKQ_SHL(a, k) ((int64_t)((uint64_t)(int64_t)(a) << (k)))

/* The exact product of two values that fit in 32 bits. ARMv6-M (Cortex-M0/M0+) has only a
   32 x 32 -> 32 multiply, and the compiler's 64 x 64 multiply (__aeabi_lmul) costs about
   40 cycles: four 16 x 16 partial products take a third of that. YKQ_MUL_16X16 selects the
   same on any core (the tests check it against exact products on the host). */
#if defined(__ARM_ARCH_6M__) || defined(__ARM_ARCH_8M_BASE__) || defined(YKQ_MUL_16X16)
static inline int64_t ykq_mul32(int32_t a, int32_t b)
{
    /* signed halves: a = ah 2^16 + al with al in [-2^15, 2^15) and ah in [-2^15, 2^15], so
       that every partial product and their middle sum fit in 32 bits (the sum reaches -2^31
       at the most); ah is a's upper half, sign-extended without a right shift of a negative
       value, plus the bit 15 that al borrowed */
    const int32_t al = (int32_t)(((uint32_t)a & 0xFFFFu) ^ 0x8000u) - 0x8000;
    const int32_t bl = (int32_t)(((uint32_t)b & 0xFFFFu) ^ 0x8000u) - 0x8000;
    const int32_t ah = ((int32_t)(((uint32_t)a >> 16) ^ 0x8000u) - 0x8000) + (int32_t)(((uint32_t)a >> 15) & 1u);
    const int32_t bh = ((int32_t)(((uint32_t)b >> 16) ^ 0x8000u) - 0x8000) + (int32_t)(((uint32_t)b >> 15) & 1u);
    const int32_t mid = (int32_t)((uint32_t)(ah * bl) + (uint32_t)(al * bh));
    const int32_t p = al * bl;
    const uint32_t ms = (uint32_t)mid << 16;
    const uint32_t lo = ms + (uint32_t)p;
    const uint32_t hi = (uint32_t)(ah * bh) + (uint32_t)(mid >> 16) - (uint32_t)(p < 0) + (uint32_t)(lo < ms);
    return (int64_t)(((uint64_t)hi << 32) | lo);
}
#define YKQ_MUL(a, b) ykq_mul32((int32_t)(a), (int32_t)(b))
#else
#define YKQ_MUL(a, b) ((int64_t)(int32_t)(a) * (int32_t)(b))
#endif

/* a / 2^s rounded half up for s > 0; a 2^-s for s <= 0 (s is a constant at every call). */
static inline int64_t ykq_rnd(int64_t a, int s)
{
    if (s > 0) {
        return (a + ((int64_t)1 << (s - 1))) >> s;
    }
    if (s < 0) {
        return YKQ_SHL(a, -s);
    }
    return a;
}

/* Saturate to +/-lim, counting each clip in *n. */
static inline int32_t ykq_sat_to(int64_t a, int64_t lim, uint32_t *n)
{
    if (a > lim) {
        ++*n;
        return (int32_t)lim;
    }
    if (a < -lim) {
        ++*n;
        return (int32_t)-lim;
    }
    return (int32_t)a;
}

/* Saturate to +/-(2^31 - 1): the common case, a value that fits, costs one comparison of the
   high word with the low word's sign on a 32-bit core. */
static inline int32_t ykq_sat(int64_t a, uint32_t *n)
{
    const int32_t lo = (int32_t)(uint32_t)(uint64_t)a;
    if ((int32_t)((uint64_t)a >> 32) == (lo < 0 ? -1 : 0) && lo != INT32_MIN) {
        return lo;
    }
    ++*n;
    return (a > 0) ? (int32_t)YKQ_WMAX : (int32_t)-YKQ_WMAX;
}

/* a[0] x[0] + ... + a[n-1] x[n-1], exact in 64 bits. */
static inline int64_t ykq_dot(int n, const int32_t *a, const int32_t *x)
{
    int64_t acc = 0;
    int i;
    for (i = 0; i < n; ++i) {
        acc += YKQ_MUL(a[i], x[i]);
    }
    return acc;
}

/*
 * In place: x <- A x + b1 s1 + b2 s2 (b2 may be null), A in the modal form (np pairs
 * [[s, w], [-w, s]], nr real poles, one dense nd x nd block), every row one exact sum rounded
 * once by fa bits to x's format. tmp: nd sums.
 */
static void ykq_modal_step(int np, int nr, int nd, const int32_t *re, const int32_t *im,
                           const int32_t *real, const int32_t *dense, int32_t *x,
                           const int32_t *b1, int32_t s1, const int32_t *b2, int32_t s2,
                           int64_t *tmp, uint32_t *nsat)
{
    int i;
    for (i = 0; i < np; ++i) {
        const int32_t xe = x[2 * i];
        const int32_t xo = x[2 * i + 1];
        int64_t ne = YKQ_MUL(re[i], xe) + YKQ_MUL(im[i], xo) + YKQ_MUL(b1[2 * i], s1);
        int64_t no = YKQ_MUL(re[i], xo) - YKQ_MUL(im[i], xe) + YKQ_MUL(b1[2 * i + 1], s1);
        if (b2) {
            ne += YKQ_MUL(b2[2 * i], s2);
            no += YKQ_MUL(b2[2 * i + 1], s2);
        }
        x[2 * i] = ykq_sat(ykq_rnd(ne, YKQ_FA), nsat);
        x[2 * i + 1] = ykq_sat(ykq_rnd(no, YKQ_FA), nsat);
    }
    for (i = 2 * np; i < 2 * np + nr; ++i) {
        int64_t v = YKQ_MUL(real[i - 2 * np], x[i]) + YKQ_MUL(b1[i], s1);
        if (b2) {
            v += YKQ_MUL(b2[i], s2);
        }
        x[i] = ykq_sat(ykq_rnd(v, YKQ_FA), nsat);
    }
    if (nd > 0) {
        const int k = 2 * np + nr;
        for (i = 0; i < nd; ++i) {
            int64_t v = YKQ_MUL(b1[k + i], s1);
            int j;
            for (j = 0; j < nd; ++j) {
                v += YKQ_MUL(dense[i * nd + j], x[k + j]);
            }
            if (b2) {
                v += YKQ_MUL(b2[k + i], s2);
            }
            tmp[i] = v;
        }
        for (i = 0; i < nd; ++i) {
            x[k + i] = ykq_sat(ykq_rnd(tmp[i], YKQ_FA), nsat);
        }
    }
}

#ifdef YKRT_DENSE
/* In place: x <- A x + b1 s1 (+ b2 s2) for a dense row-major n x n A; tmp: n sums. */
static void ykq_dense_step(int n, const int32_t *A, int32_t *x, const int32_t *b1, int32_t s1,
                           const int32_t *b2, int32_t s2, int64_t *tmp, uint32_t *nsat)
{
    int i;
    for (i = 0; i < n; ++i) {
        int64_t v = ykq_dot(n, A + i * n, x) + YKQ_MUL(b1[i], s1);
        if (b2) {
            v += YKQ_MUL(b2[i], s2);
        }
        tmp[i] = v;
    }
    for (i = 0; i < n; ++i) {
        x[i] = ykq_sat(ykq_rnd(tmp[i], YKQ_FA), nsat);
    }
}
#endif /* YKRT_DENSE */

#ifdef YKRT_LAGUERRE
/*
 * Laguerre bank, output (states and outputs in one format, constants with fk fraction bits):
 * p = a p_prev + r; psi_0 = g p; psi_q+1 = s_q - a psi_q. r comes in with `in_shift` more
 * fraction bits than the bank's constants-times-states sum. Returns p.
 */
static int32_t ykq_laguerre_out(int nq, int32_t a, int32_t g, const int32_t *state,
                                int32_t r, int in_shift, int32_t *psi, uint32_t *nsat)
{
    const int32_t p = ykq_sat(ykq_rnd(YKQ_MUL(a, state[0]) + ykq_rnd(r, in_shift), YKQ_FK), nsat);
    int q;
    psi[0] = ykq_sat(ykq_rnd(YKQ_MUL(g, p), YKQ_FK), nsat);
    for (q = 0; q + 1 < nq; ++q) {
        psi[q + 1] = ykq_sat(ykq_rnd(YKQ_SHL(state[1 + q], YKQ_FK) - YKQ_MUL(a, psi[q]), YKQ_FK), nsat);
    }
    return p;
}

/* Laguerre bank, advance: p_prev = p; s_q = a s_q + c psi_q. */
static void ykq_laguerre_adv(int nq, int32_t a, int32_t c, int32_t p, const int32_t *psi,
                             int32_t *state, uint32_t *nsat)
{
    int q;
    state[0] = p;
    for (q = 0; q + 1 < nq; ++q) {
        state[1 + q] = ykq_sat(ykq_rnd(YKQ_MUL(a, state[1 + q]) + YKQ_MUL(c, psi[q]), YKQ_FK), nsat);
    }
}
#endif /* YKRT_LAGUERRE */

#if defined(YKRT_KAUTZ) || defined(YKRT_KAUTZ_SECTIONS)
/*
 * Kautz bank, output: the float runtime's sections (ykrt.h) on words, each sum exact and
 * rounded once by fk bits:
 *   aw = a1 w1;  w = s - aw + c w2;  t = w - b w1;  psi_2k = g0 t, psi_2k+1 = g1 w1;
 *   s = mc w + aw + w2.
 * r comes in with `in_shift` more fraction bits than the bank's format.
 */
/* Section k of the bank, for both kernels below: B .. G1 are the section's constants. */
#define YKQ_KAUTZ_SECTION(B, C, A1, MC, G0, G1)                                                        \
    do {                                                                                               \
        const int32_t w1 = state[2 * k];                                                               \
        const int32_t w2 = state[2 * k + 1];                                                           \
        const int64_t aw = YKQ_MUL(A1, w1);                                                            \
        const int32_t w = ykq_sat(ykq_rnd(YKQ_SHL(s, YKQ_FK) - aw + YKQ_MUL(C, w2), YKQ_FK), nsat);    \
        const int32_t t = ykq_sat(ykq_rnd(YKQ_SHL(w, YKQ_FK) - YKQ_MUL(B, w1), YKQ_FK), nsat);         \
        state[2 * nk + k] = w;                                                                         \
        psi[2 * k] = ykq_sat(ykq_rnd(YKQ_MUL(G0, t), YKQ_FK), nsat);                                   \
        psi[2 * k + 1] = ykq_sat(ykq_rnd(YKQ_MUL(G1, w1), YKQ_FK), nsat);                              \
        s = ykq_sat(ykq_rnd(YKQ_MUL(MC, w) + aw + YKQ_SHL(w2, YKQ_FK), YKQ_FK), nsat);                 \
    } while (0)

#ifdef YKRT_KAUTZ
static void ykq_kautz_out(int nq, int32_t b, int32_t c, int32_t a1, int32_t mc, int32_t g0,
                          int32_t g1, int32_t *state, int32_t r, int in_shift,
                          int32_t *psi, uint32_t *nsat)
{
    const int nk = nq / 2;
    int32_t s = ykq_sat(ykq_rnd(r, in_shift), nsat);
    int k;
    for (k = 0; k < nk; ++k) {
        YKQ_KAUTZ_SECTION(b, c, a1, mc, g0, g1);
    }
}
#endif

#ifdef YKRT_KAUTZ_SECTIONS
/* The same bank with a pole pair of its own in each section: section k's constants are b[k],
   c[k], a1[k], mc[k], g0[k] and g1[k]. */
static void ykq_kautz_out_k(int nq, const int32_t *b, const int32_t *c, const int32_t *a1,
                            const int32_t *mc, const int32_t *g0, const int32_t *g1, int32_t *state,
                            int32_t r, int in_shift, int32_t *psi, uint32_t *nsat)
{
    const int nk = nq / 2;
    int32_t s = ykq_sat(ykq_rnd(r, in_shift), nsat);
    int k;
    for (k = 0; k < nk; ++k) {
        YKQ_KAUTZ_SECTION(b[k], c[k], a1[k], mc[k], g0[k], g1[k]);
    }
}
#endif /* YKRT_KAUTZ_SECTIONS */

/* Kautz bank, advance: w2 = w1, w1 = w in every section. */
static void ykq_kautz_adv(int nq, int32_t *state)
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
/* Delay bank on a circular buffer (as ykrt.h): psi_0 = r, psi_q = logical[q spacing - 1]. */
static void ykq_delay_out(int nq, int spacing, int len, const int32_t *buf, int head, int32_t r,
                          int32_t *psi)
{
    int q;
    psi[0] = r;
    for (q = 1; q < nq; ++q) {
        psi[q] = buf[(head + q * spacing - 1) % len];
    }
}

static int ykq_delay_adv(int len, int32_t r, int32_t *buf, int head)
{
    if (len == 0) {
        return 0;
    }
    head = (head + len - 1) % len;
    buf[head] = r;
    return head;
}
#endif /* YKRT_DELAY */

/* Leading zeros of a positive word: the instruction where the core has one (Armv7-M and
   later), else a binary search, so that no core needs a library routine for it. */
static inline int ykq_clz(uint32_t v)
{
#if (defined(__GNUC__) || defined(__clang__)) && (defined(__ARM_FEATURE_CLZ) || defined(__riscv_zbb) || \
    defined(__x86_64__) || defined(__aarch64__))
    return __builtin_clz(v);
#else
    int n = 0;
    if (!(v & 0xFFFF0000u)) { n += 16; v <<= 16; }
    if (!(v & 0xFF000000u)) { n += 8; v <<= 8; }
    if (!(v & 0xF0000000u)) { n += 4; v <<= 4; }
    if (!(v & 0xC0000000u)) { n += 2; v <<= 2; }
    if (!(v & 0x80000000u)) { n += 1; }
    return n;
#endif
}

/*
 * 1/b in Q1.30 for a word b >= 2^fb (b >= 1 in its format fb). YKQ_NEWTON: normalize b to
 * m in [0.5, 1) (Q0.31), x0 = 48/17 - 32/17 m, three Newton steps x <- x (2 - m x) in Q2.29;
 * else one 64-by-32-bit division, rounded to nearest.
 */
static inline int32_t ykq_recip(int32_t b, int fb)
{
#ifdef YKQ_NEWTON
    const int n = ykq_clz((uint32_t)b);
    const int32_t m = (int32_t)((uint32_t)b << (n - 1));
    int64_t x = (int64_t)YKQ_NEWTON_C1 - ykq_rnd(YKQ_MUL(YKQ_NEWTON_C2, m), 31);
    int it;
    for (it = 0; it < 3; ++it) {
        const int64_t t = ykq_rnd(YKQ_MUL(m, x), 31);
        x = ykq_rnd(YKQ_MUL(x, ((int64_t)2 << 29) - t), 29);
    }
    return (int32_t)ykq_rnd(x, 29 + (32 - n - fb) - 30);
#else
    const int64_t num = (int64_t)1 << (fb + 30);
    return (int32_t)((num + (b >> 1)) / b);
#endif
}

#define YKQ_UIDX(i, j) ((j) * ((j) - 1) / 2 + (i))

/*
 * Bierman's U-D update on words (generator/codegen/fixed.py, QRegulator._ud, is the
 * specification): per j, f_j = phi_j + sum U_ij phi_i, g_j = D_j f_j, beta' = beta + f_j g_j,
 * inv' = 1/beta', D_j = min(D_j (beta inv') il, d_max), mu = -f_j inv, U_ij += k_i mu,
 * k_i += U_ij(old) g_j, k_j = g_j; K = k inv_n. The formats' fraction bits are YKQ_F_*;
 * u_lim keeps U's words within the guard of the f sums.
 */
static void ykq_ud_update(int n, int32_t *U, int32_t *D, const int32_t *phi, int32_t il,
                          int32_t d_max, int32_t u_lim, int32_t *k, uint32_t *nsat)
{
    /* the formats' fraction bits, constants of the design (a 32-bit core then shifts the
       64-bit sums without a library call) */
    const int fu = YKQ_F_U, fphi = YKQ_F_PHI, ff = YKQ_F_F, fd = YKQ_F_D, fg = YKQ_F_G, fb = YKQ_F_BETA;
    int32_t beta = (int32_t)1 << fb;
    int32_t inv = (int32_t)1 << 30;
    int i, j;
    for (j = 0; j < n; ++j) {
        int64_t acc = YKQ_SHL(phi[j], fu);
        int32_t fj, gj, beta_new, inv_new, mu;
        int64_t ratio, d;
        for (i = 0; i < j; ++i) {
            acc += YKQ_MUL(U[YKQ_UIDX(i, j)], phi[i]);
        }
        fj = ykq_sat(ykq_rnd(acc, fu + fphi - ff), nsat);
        gj = ykq_sat(ykq_rnd(YKQ_MUL(D[j], fj), fd + ff - fg), nsat);
        beta_new = ykq_sat((int64_t)beta + ykq_rnd(YKQ_MUL(fj, gj), ff + fg - fb), nsat);
        if (beta_new < ((int32_t)1 << fb)) {
            beta_new = (int32_t)1 << fb;
        }
        inv_new = ykq_recip(beta_new, fb);
        ratio = ykq_rnd(YKQ_MUL(beta, inv_new), fb);
        d = ykq_sat(ykq_rnd(YKQ_MUL(D[j], ratio), 30), nsat);
        d = ykq_sat(ykq_rnd(YKQ_MUL(d, il), 30), nsat);
        D[j] = (d <= d_max) ? (int32_t)d : d_max;
        mu = -ykq_sat(ykq_rnd(YKQ_MUL(fj, inv), 30), nsat);
        for (i = 0; i < j; ++i) {
            const int32_t uij = U[YKQ_UIDX(i, j)];
            U[YKQ_UIDX(i, j)] = ykq_sat_to((int64_t)uij + ykq_rnd(YKQ_MUL(k[i], mu), fg + ff - fu), u_lim, nsat);
            k[i] = ykq_sat((int64_t)k[i] + ykq_rnd(YKQ_MUL(uij, gj), fu), nsat);
        }
        k[j] = gj;
        beta = beta_new;
        inv = inv_new;
    }
    for (j = 0; j < n; ++j) {
        k[j] = ykq_sat(ykq_rnd(YKQ_MUL(k[j], inv), 30), nsat);
    }
}

#endif /* YKRT_Q31_H */
