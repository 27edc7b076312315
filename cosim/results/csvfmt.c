/* csvfmt.c: blocks of doubles -> CSV text, byte for byte what Python's repr() writes.
 *
 * Why not Python: repr() of a float costs ~0.4 us (David Gay's dtoa with big integers), a
 * 72-column row at 1 kHz then costs more than stepping the whole system. Here the shortest
 * round-trip digits come from the Schubfach method (R. Giulietti, "The Schubfach way to render
 * doubles", 2020): the rounding interval of v is scaled by 10^-k with one 126-bit multiplication
 * per bound, rounded to odd so that every comparison below is exact. Unlike Java's toString it
 * looks for the truly shortest decimal (no two-digit minimum), which is what repr() prints, and
 * among equally short ones the closest to v (ties to an even last digit).
 *
 * The tables (powers of ten and the exponent steps) are computed exactly in Python with big
 * integers and handed over once by csvfmt_init. Thread-safe after that: no global state is
 * written, no Python object is touched, so the caller runs it with the GIL released.
 */
#include <stdint.h>
#include <string.h>

typedef unsigned __int128 u128;

#define Q_MIN (-1074)
#define Q_MAX 971
#define K_MIN (-324)
#define K_MAX 292
#define C_MIN ((uint64_t)1 << 52)
#define MASK63 (((uint64_t)1 << 63) - 1)

static uint64_t G_HI[K_MAX - K_MIN + 1], G_LO[K_MAX - K_MIN + 1];
static int16_t K_REG[Q_MAX - Q_MIN + 1], H_REG[Q_MAX - Q_MIN + 1];
static int16_t K_IRR[Q_MAX - Q_MIN + 1], H_IRR[Q_MAX - Q_MIN + 1];
static char DIGITS2[200];

/* g[2*i], g[2*i+1]: high and low 64 bits of g(k) for k = K_MIN + i; per q = Q_MIN + j: k and h
 * for regular (kh[4*j], kh[4*j+1]) and irregular spacing (kh[4*j+2], kh[4*j+3]). */
int csvfmt_init(const uint64_t *g, const int16_t *kh) {
    for (int i = 0; i <= K_MAX - K_MIN; i++) {
        G_HI[i] = g[2 * i];
        G_LO[i] = g[2 * i + 1];
    }
    for (int j = 0; j <= Q_MAX - Q_MIN; j++) {
        K_REG[j] = kh[4 * j];
        H_REG[j] = kh[4 * j + 1];
        K_IRR[j] = kh[4 * j + 2];
        H_IRR[j] = kh[4 * j + 3];
    }
    for (int i = 0; i < 100; i++) {
        DIGITS2[2 * i] = (char)('0' + i / 10);
        DIGITS2[2 * i + 1] = (char)('0' + i % 10);
    }
    return 1;
}

/* floor(g cp / 2^127) rounded to odd (lowest bit set when the quotient is inexact). g - the exact
 * power of ten is in (0, 1], so its error times cp < 2^64 stays below bit 64 of the product. */
static inline uint64_t rop(uint64_t gh, uint64_t gl, uint64_t cp) {
    u128 z = (u128)gh * cp + (((u128)gl * cp) >> 64);
    return (uint64_t)(z >> 63) | (((uint64_t)z & MASK63) != 0);
}

/* v = c 2^q > 0 -> the shortest decimal f 10^e in v's rounding interval (f may end in zeros). */
static void shortest(uint64_t c, int q, uint64_t *f, int *e) {
    if (q < 0 && q > -53 && c >= C_MIN) {   /* an integer below 2^53: its own digits */
        uint64_t n = c >> -q;
        if ((n << -q) == c) {
            *f = n;
            *e = 0;
            return;
        }
    }
    uint64_t out = c & 1;   /* odd significand: the interval's bounds round away from v */
    uint64_t cb = c << 2, cbr = cb + 2, cbl;
    int k, h;
    if (c != C_MIN || q == Q_MIN) {
        cbl = cb - 2;
        k = K_REG[q - Q_MIN];
        h = H_REG[q - Q_MIN];
    } else {   /* a power of two: the gap below is half the gap above */
        cbl = cb - 1;
        k = K_IRR[q - Q_MIN];
        h = H_IRR[q - Q_MIN];
    }
    uint64_t gh = G_HI[k - K_MIN], gl = G_LO[k - K_MIN];
    uint64_t vb = rop(gh, gl, cb << h), vbl = rop(gh, gl, cbl << h), vbr = rop(gh, gl, cbr << h);
    uint64_t s = vb >> 2;
    /* one digit less: the (at most one) multiple of ten in the interval, scaled */
    uint64_t sp10 = s / 10 * 10, tp10 = sp10 + 10;
    int upin = vbl + out <= sp10 << 2, wpin = (tp10 << 2) + out <= vbr;
    if (upin != wpin) {
        *f = upin ? sp10 : tp10;
        *e = k;
        return;
    }
    uint64_t t = s + 1;
    int uin = vbl + out <= s << 2, win = (t << 2) + out <= vbr;
    *e = k;
    if (uin != win) {
        *f = uin ? s : t;
        return;
    }
    int64_t cmp = (int64_t)(vb - ((s + t) << 1));   /* both in: the closer, ties to even */
    *f = (cmp < 0 || (cmp == 0 && (s & 1) == 0)) ? s : t;
}

static const uint64_t POW10[20] = {
    1ULL, 10ULL, 100ULL, 1000ULL, 10000ULL, 100000ULL, 1000000ULL, 10000000ULL, 100000000ULL, 1000000000ULL,
    10000000000ULL, 100000000000ULL, 1000000000000ULL, 10000000000000ULL, 100000000000000ULL,
    1000000000000000ULL, 10000000000000000ULL, 100000000000000000ULL, 1000000000000000000ULL,
    10000000000000000000ULL};

/* Number of decimal digits of n (1 for 0): from the bit length (log10(2) ~ 1233/4096), then one check. */
static inline int count_digits(uint64_t n) {
    if (n < 10)
        return 1;
    int bits = 64 - __builtin_clzll(n);
    int len = (bits * 1233) >> 12;
    return len + (n >= POW10[len]);
}

/* The digits of n, right-aligned so that the last one is end[-1] (32-bit pieces of 8 digits). */
static inline void put_digits(char *end, uint64_t n) {
    while (n >= 100) {
        uint64_t q = n / 100;
        unsigned r = (unsigned)(n - q * 100);
        end -= 2;
        memcpy(end, DIGITS2 + 2 * r, 2);
        n = q;
    }
    if (n >= 10) {
        end -= 2;
        memcpy(end, DIGITS2 + 2 * n, 2);
    } else {
        *--end = (char)('0' + n);
    }
}

/* repr(v) into p; returns the number of characters written (at most 24). */
static int format_double(double v, char *p) {
    uint64_t bits;
    memcpy(&bits, &v, 8);
    char *p0 = p;
    uint64_t frac = bits & (C_MIN - 1);
    int bexp = (int)((bits >> 52) & 0x7ff);
    if (bexp == 0x7ff) {
        if (frac) {
            memcpy(p, "nan", 3);
            return 3;
        }
        if (bits >> 63)
            *p++ = '-';
        memcpy(p, "inf", 3);
        return (int)(p - p0) + 3;
    }
    if (bits >> 63)
        *p++ = '-';
    if (bexp == 0 && frac == 0) {
        memcpy(p, "0.0", 3);
        return (int)(p - p0) + 3;
    }
    uint64_t c = bexp ? (C_MIN | frac) : frac;
    int q = bexp ? bexp - 1075 : Q_MIN;
    uint64_t f;
    int e;
    shortest(c, q, &f, &e);
    while (f % 10 == 0) {
        f /= 10;
        e++;
    }
    int nd = count_digits(f);
    int decpt = nd + e;
    /* Fixed-size copies (faster than exact lengths); what lands past the end is overwritten by
     * the next value or the separator, and the caller's buffer has SLACK bytes at the end. */
    char digits[40];
    put_digits(digits + nd, f);
    if (decpt <= -4 || decpt > 16) {   /* exponent form, as repr: 1e-05, 1.5e+16 */
        p[0] = digits[0];
        p[1] = '.';
        memcpy(p + 2, digits + 1, 16);
        p += nd > 1 ? nd + 1 : 1;
        int x = decpt - 1;
        *p++ = 'e';
        *p++ = x < 0 ? '-' : '+';
        if (x < 0)
            x = -x;
        if (x >= 100) {
            *p++ = (char)('0' + x / 100);
            x %= 100;
        }
        memcpy(p, DIGITS2 + 2 * x, 2);
        p += 2;
    } else if (decpt <= 0) {   /* 0.000123 */
        memcpy(p, "0.000", 5);
        p += 2 - decpt;
        memcpy(p, digits, 17);
        p += nd;
    } else if (decpt < nd) {   /* 12.34 */
        memcpy(p, digits, 16);
        p[decpt] = '.';
        memcpy(p + decpt + 1, digits + decpt, 16);
        p += nd + 1;
    } else {   /* 1200.0 */
        memcpy(p, digits, 16);
        memcpy(p + nd, "0000000000000000", 16);
        p += decpt;
        memcpy(p, ".0", 2);
        p += 2;
    }
    return (int)(p - p0);
}

/* str(int(v)) for |v| < 9e15 (integer and boolean columns), else repr(v). */
static int format_integer(double v, char *p) {
    if (!(v < 9.0e15 && v > -9.0e15))
        return format_double(v, p);
    long long n = (long long)v;
    char *p0 = p;
    uint64_t u = (uint64_t)(n < 0 ? -n : n);
    if (n < 0)
        *p++ = '-';
    int nd = count_digits(u);
    put_digits(p + nd, u);
    return (int)(p - p0) + nd;
}

/* An integer column stored as the bits of an int64 (mode 2) or uint64 (mode 3): its exact decimal digits. */
static int format_bits(double v, int is_unsigned, char *p) {
    uint64_t bits;
    memcpy(&bits, &v, sizeof bits);
    char *p0 = p;
    if (!is_unsigned && (int64_t)bits < 0) {
        *p++ = '-';
        bits = 0 - bits;
    }
    int nd = count_digits(bits);
    put_digits(p + nd, bits);
    return (int)(p - p0) + nd;
}

#define SLACK 64

/* Room the output buffer needs for nrows rows of ncols values (at most 25 characters each). */
size_t csvfmt_bound(size_t nrows, size_t ncols) { return nrows * (ncols * 26 + 1) + SLACK; }

/* nrows x ncols doubles (row-major) -> CSV lines into out (room for csvfmt_bound bytes). is_int per
 * column: 0 a float, 1 an integer stored as a float, 2 / 3 an int64 / uint64 stored as its bits. */
size_t csvfmt_rows(const double *data, size_t nrows, size_t ncols, const uint8_t *is_int, char *out) {
    char *p = out;
    if (ncols == 0)
        return 0;
    for (size_t r = 0; r < nrows; r++) {
        const double *row = data + r * ncols;
        for (size_t j = 0; j < ncols; j++) {
            uint8_t mode = is_int[j];
            p += mode == 0 ? format_double(row[j], p) : mode == 1 ? format_integer(row[j], p)
                                                                  : format_bits(row[j], mode == 3, p);
            *p++ = ',';
        }
        p[-1] = '\n';
    }
    return (size_t)(p - out);
}
