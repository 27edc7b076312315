/* ISO 2631-1 frequency weighting of several signals in one pass (scenarios/comfort.py).
 *
 * Each signal runs through its own cascade of second-order sections in direct form II transposed,
 * zero initial state. The signals are independent, so stepping all of them sample by sample in one
 * loop lets the processor overlap their dependency chains: a cabin run's five comfort channels cost
 * about what one did through scipy.signal.sosfilt, which filters them one after the other.
 *
 * Per signal the arithmetic is the textbook recurrence, evaluated in this fixed order and without
 * fused multiply-add (built with -ffp-contract=off):
 *     y     = b0 x + z0
 *     z0'   = (b1 x - a1 y) + z1
 *     z1'   = b2 x - a2 y
 * which is the order scipy.signal.sosfilt evaluates it in, so both give the same floats
 * (tests/test_comfort.py checks it bit for bit).
 */
#include <stddef.h>

/* sos: the sections of all signals, 6 numbers each (b0 b1 b2 a0 a1 a2, a0 = 1), signal after signal;
 * n_sections[i]: how many belong to signal i; x[i], y[i]: its n_samples input and output values;
 * state: 2 numbers per section of all signals, zeroed by the caller. */
void weight_signals(size_t n_signals, size_t n_samples, const double *sos, const size_t *n_sections,
                    const double *const *x, double *const *y, double *state)
{
    for (size_t n = 0; n < n_samples; ++n) {
        const double *c = sos;
        double *z = state;
        for (size_t i = 0; i < n_signals; ++i) {
            double cur = x[i][n];
            for (size_t s = 0; s < n_sections[i]; ++s, c += 6, z += 2) {
                const double out = c[0] * cur + z[0];
                z[0] = c[1] * cur - c[4] * out + z[1];
                z[1] = c[2] * cur - c[5] * out;
                cur = out;
            }
            y[i][n] = cur;
        }
    }
}
