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
 */
#include <stddef.h>

#define MAX_UNROLLED 8

/* one section of sample value `cur` (coefficients c, states z0 z1), in the order above */
#define SECTION(c, z0, z1, cur)                               \
    do {                                                      \
        const double out_ = (c)[0] * (cur) + (z0);            \
        (z0) = (c)[1] * (cur) - (c)[4] * out_ + (z1);         \
        (z1) = (c)[2] * (cur) - (c)[5] * out_;                \
        (cur) = out_;                                         \
    } while (0)

/* the cascade of n sections (n <= MAX_UNROLLED, sections beyond n are skipped by the guards, which the
 * compiler resolves per call through the specialised loops below) */
static void cascade(size_t n, const double *c, const double *x, double *y, size_t n_samples)
{
    double a0 = 0, a1 = 0, b0 = 0, b1 = 0, c0 = 0, c1 = 0, d0 = 0, d1 = 0;
    double e0 = 0, e1 = 0, f0 = 0, f1 = 0, g0 = 0, g1 = 0, h0 = 0, h1 = 0;
#define LOOP(N)                                                                  \
    for (size_t k = 0; k < n_samples; ++k) {                                     \
        double cur = x[k];                                                       \
        if ((N) > 0) SECTION(c, a0, a1, cur);                                    \
        if ((N) > 1) SECTION(c + 6, b0, b1, cur);                                \
        if ((N) > 2) SECTION(c + 12, c0, c1, cur);                               \
        if ((N) > 3) SECTION(c + 18, d0, d1, cur);                               \
        if ((N) > 4) SECTION(c + 24, e0, e1, cur);                               \
        if ((N) > 5) SECTION(c + 30, f0, f1, cur);                               \
        if ((N) > 6) SECTION(c + 36, g0, g1, cur);                               \
        if ((N) > 7) SECTION(c + 42, h0, h1, cur);                               \
        y[k] = cur;                                                              \
    }
    switch (n) {
    case 1: LOOP(1) break;
    case 2: LOOP(2) break;
    case 3: LOOP(3) break;
    case 4: LOOP(4) break;
    case 5: LOOP(5) break;
    case 6: LOOP(6) break;
    case 7: LOOP(7) break;
    default: LOOP(8) break;
    }
#undef LOOP
}

/* a cascade longer than MAX_UNROLLED: states in memory (state: 2 per section, zeroed) */
static void cascade_long(size_t n, const double *c, const double *x, double *y, size_t n_samples, double *state)
{
    for (size_t k = 0; k < n_samples; ++k) {
        double cur = x[k];
        for (size_t s = 0; s < n; ++s)
            SECTION(c + 6 * s, state[2 * s], state[2 * s + 1], cur);
        y[k] = cur;
    }
}

/* sos: the sections of all signals, 6 numbers each (b0 b1 b2 a0 a1 a2, a0 = 1), signal after signal;
 * n_sections[i]: how many belong to signal i; x[i], y[i]: its n_samples input and output values;
 * state: 2 numbers per section of all signals, zeroed by the caller. */
void weight_signals(size_t n_signals, size_t n_samples, const double *sos, const size_t *n_sections,
                    const double *const *x, double *const *y, double *state)
{
    for (size_t i = 0; i < n_signals; ++i) {
        if (n_sections[i] == 0) {
            for (size_t k = 0; k < n_samples; ++k)
                y[i][k] = x[i][k];
        } else if (n_sections[i] <= MAX_UNROLLED) {
            cascade(n_sections[i], sos, x[i], y[i], n_samples);
        } else {
            cascade_long(n_sections[i], sos, x[i], y[i], n_samples, state);
        }
        sos += 6 * n_sections[i];
        state += 2 * n_sections[i];
    }
}
