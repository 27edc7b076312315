/* ISO 2631-1 frequency weighting of several signals in one call (scenarios/comfort.py).
 *
 * Each signal runs through its own cascade of second-order sections in direct form II transposed,
 * zero initial state. Per signal the arithmetic is the textbook recurrence, evaluated in this fixed
 * order and without fused multiply-add (built with -ffp-contract=off):
 *     y     = b0 x + z0
 *     z0'   = (b1 x - a1 y) + z1
 *     z1'   = b2 x - a2 y
 * which is the order scipy.signal.sosfilt evaluates it in, so both give the same floats
 * (tests/test_comfort.py checks it bit for bit; on x86-64, where scipy's wheels use no fused
 * multiply-add either; a scipy built with FMA contraction would differ in the last bits).
 *
 * Why not sosfilt: it keeps the section states in memory, so every sample waits for the previous
 * sample's stores. Here a cascade of up to MAX_UNROLLED sections is unrolled with its states in
 * local variables: the next sample's first sections then run while this sample's last ones finish.
 *
 * Two neighbouring signals with the same sections (x and y through Wd, roll and pitch through We) go
 * through the cascade together, one in each lane of a two-double vector: each lane gets exactly the
 * scalar operations above (vector multiply, add and subtract round as the scalar ones do), and the
 * two recurrences share the time the one would take alone.
 */
#include <stddef.h>
#include <string.h>

#define MAX_UNROLLED 8

/* one section of sample value `cur` (coefficients c, states z0 z1, all of type T), in the order above */
#define SECTION_OF(T, c, z0, z1, cur)                         \
    do {                                                      \
        const T out_ = (c)[0] * (cur) + (z0);                 \
        (z0) = (c)[1] * (cur) - (c)[4] * out_ + (z1);         \
        (z1) = (c)[2] * (cur) - (c)[5] * out_;                \
        (cur) = out_;                                         \
    } while (0)
/* the state variables of an unrolled cascade, two per section, of type T, zeroed */
#define STATES(T, zero)                                                                       \
    T a0 = zero, a1 = zero, b0 = zero, b1 = zero, c0 = zero, c1 = zero, d0 = zero, d1 = zero; \
    T e0 = zero, e1 = zero, f0 = zero, f1 = zero, g0 = zero, g1 = zero, h0 = zero, h1 = zero

/* the first N sections (coefficients c, 6 each) on `cur`, in those states; the guards are resolved per N */
#define SECTIONS(T, N, c, cur)                                \
    do {                                                      \
        if ((N) > 0) SECTION_OF(T, c, a0, a1, cur);           \
        if ((N) > 1) SECTION_OF(T, (c) + 6, b0, b1, cur);     \
        if ((N) > 2) SECTION_OF(T, (c) + 12, c0, c1, cur);    \
        if ((N) > 3) SECTION_OF(T, (c) + 18, d0, d1, cur);    \
        if ((N) > 4) SECTION_OF(T, (c) + 24, e0, e1, cur);    \
        if ((N) > 5) SECTION_OF(T, (c) + 30, f0, f1, cur);    \
        if ((N) > 6) SECTION_OF(T, (c) + 36, g0, g1, cur);    \
        if ((N) > 7) SECTION_OF(T, (c) + 42, h0, h1, cur);    \
    } while (0)

/* LOOP(N) specialised for each cascade length n (1 .. MAX_UNROLLED) */
#define BY_LENGTH(n, LOOP)                                    \
    switch (n) {                                              \
    case 1: LOOP(1) break;                                    \
    case 2: LOOP(2) break;                                    \
    case 3: LOOP(3) break;                                    \
    case 4: LOOP(4) break;                                    \
    case 5: LOOP(5) break;                                    \
    case 6: LOOP(6) break;                                    \
    case 7: LOOP(7) break;                                    \
    default: LOOP(8) break;                                   \
    }

/* the cascade of n sections (n <= MAX_UNROLLED) with its states in local variables */
static void cascade(size_t n, const double *c, const double *x, double *y, size_t n_samples)
{
    STATES(double, 0.0);
#define LOOP(N)                                               \
    for (size_t k = 0; k < n_samples; ++k) {                  \
        double cur = x[k];                                    \
        SECTIONS(double, N, c, cur);                          \
        y[k] = cur;                                           \
    }
    BY_LENGTH(n, LOOP)
#undef LOOP
}

/* two doubles, one per signal (GCC / Clang vector extension: the operations work lane by lane) */
typedef double pair __attribute__((vector_size(2 * sizeof(double))));

/* the cascade of n sections (1 <= n <= MAX_UNROLLED) of two signals, in the lanes of `pair` */
static void cascade_pair(size_t n, const double *c, const double *xa, const double *xb, double *ya, double *yb,
                         size_t n_samples)
{
    pair k[6 * MAX_UNROLLED];   /* the coefficients, each in both lanes */
    for (size_t i = 0; i < 6 * n; ++i)
        k[i] = (pair){c[i], c[i]};
    const pair zero = {0.0, 0.0};
    STATES(pair, zero);
#define LOOP(N)                                               \
    for (size_t s = 0; s < n_samples; ++s) {                  \
        pair cur = {xa[s], xb[s]};                            \
        SECTIONS(pair, N, k, cur);                            \
        ya[s] = cur[0];                                       \
        yb[s] = cur[1];                                       \
    }
    BY_LENGTH(n, LOOP)
#undef LOOP
}

/* a cascade longer than MAX_UNROLLED: states in memory (state: 2 per section, zeroed) */
static void cascade_long(size_t n, const double *c, const double *x, double *y, size_t n_samples, double *state)
{
    for (size_t k = 0; k < n_samples; ++k) {
        double cur = x[k];
        for (size_t s = 0; s < n; ++s)
            SECTION_OF(double, c + 6 * s, state[2 * s], state[2 * s + 1], cur);
        y[k] = cur;
    }
}

/* sos: the sections of all signals, 6 numbers each (b0 b1 b2 a0 a1 a2, a0 = 1), signal after signal;
 * n_sections[i]: how many belong to signal i; x[i], y[i]: its n_samples input and output values;
 * state: 2 numbers per section of all signals, zeroed by the caller. */
void weight_signals(size_t n_signals, size_t n_samples, const double *sos, const size_t *n_sections,
                    const double *const *x, double *const *y, double *state)
{
    size_t i = 0;
    while (i < n_signals) {
        const size_t n = n_sections[i];
        if (n > 0 && n <= MAX_UNROLLED && i + 1 < n_signals && n_sections[i + 1] == n
                && memcmp(sos, sos + 6 * n, 6 * n * sizeof(double)) == 0) {
            cascade_pair(n, sos, x[i], x[i + 1], y[i], y[i + 1], n_samples);
            sos += 12 * n;
            state += 4 * n;
            i += 2;
            continue;
        }
        if (n == 0) {
            for (size_t k = 0; k < n_samples; ++k)
                y[i][k] = x[i][k];
        } else if (n <= MAX_UNROLLED) {
            cascade(n, sos, x[i], y[i], n_samples);
        } else {
            cascade_long(n, sos, x[i], y[i], n_samples, state);
        }
        sos += 6 * n;
        state += 2 * n;
        ++i;
    }
}
