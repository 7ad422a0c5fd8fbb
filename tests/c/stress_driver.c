/*
 * Stress driver for a generated controller (tests/test_c_safety.py).
 *
 * Built together with the generated name.c and a small "ctl_shim.h" that the test writes:
 * it includes name.h and maps the name-prefixed API and sizes to ctl_* / CTL_*, and gives
 * the command limits (CTL_LO, CTL_HI, CTL_HAS_LIMIT). Drives ctl_step with seeded random
 * and extreme inputs (NaN, +/-Inf, +/-huge, subnormal, signed zero, alternating signs,
 * saturating runs) and calls ctl_reset now and then. After every call it checks that every
 * command and every state value is finite and every limited command within its limits.
 *
 * A supervisor's shim (tests/test_supervisor_c.py) also defines CTL_NMODES and
 * CTL_STATE_FINITE(s) (every mode's controller state finite): the driver then corrupts the
 * mode value now and then and checks that every step leaves a valid mode.
 *
 * Usage: stress_driver SEED STEPS   (prints "ok STEPS" and exits 0, or the first failure)
 */
#include <float.h>
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "ctl_shim.h"

static uint64_t rng_state;

static uint64_t rnd(void)
{
    /* xorshift64* */
    rng_state ^= rng_state >> 12;
    rng_state ^= rng_state << 25;
    rng_state ^= rng_state >> 27;
    return rng_state * UINT64_C(2685821657736338717);
}

static double uniform(void) /* [0, 1) */
{
    return (double)(rnd() >> 11) * (1.0 / 9007199254740992.0);
}

static ctl_real_t real_max(void)
{
    return sizeof(ctl_real_t) == sizeof(float) ? (ctl_real_t)FLT_MAX : (ctl_real_t)DBL_MAX;
}

static ctl_real_t real_true_min(void)
{
    /* the smallest subnormal of the type, built without libm */
    ctl_real_t m = sizeof(ctl_real_t) == sizeof(float) ? (ctl_real_t)FLT_MIN
                                                        : (ctl_real_t)DBL_MIN;
    int k;
    int bits = sizeof(ctl_real_t) == sizeof(float) ? FLT_MANT_DIG - 1 : DBL_MANT_DIG - 1;
    for (k = 0; k < bits; ++k) {
        m = m / (ctl_real_t)2;
    }
    return m;
}

/* one input value of class c */
static ctl_real_t value(int c, long step)
{
    const double sign = (rnd() & 1u) ? 1.0 : -1.0;
    switch (c) {
    case 0: /* ordinary, over many scales */
        return (ctl_real_t)(sign * uniform() * pow(10.0, (double)(int)(rnd() % 9u) - 4.0));
    case 1:
        return (ctl_real_t)NAN;
    case 2:
        return (ctl_real_t)INFINITY;
    case 3:
        return (ctl_real_t)-INFINITY;
    case 4: /* the largest finite values */
        return (ctl_real_t)sign * real_max();
    case 5: /* huge but not extreme */
        return (ctl_real_t)(sign * 1e30 * (1.0 + uniform()));
    case 6: /* subnormal */
        return (ctl_real_t)sign * real_true_min() * (ctl_real_t)(1 + (int)(rnd() % 1000u));
    case 7: /* signed zero */
        return sign > 0 ? (ctl_real_t)0.0 : -(ctl_real_t)0.0;
    case 8: /* alternating sign, large */
        return (ctl_real_t)((step & 1) ? 1e6 : -1e6);
    default: /* alternating sign, the largest finite */
        return (step & 1) ? real_max() : -real_max();
    }
}

static int finite_real(ctl_real_t v)
{
    return (v >= -real_max()) && (v <= real_max());
}

static int check(const ctl_state_t *s, const ctl_real_t cmd[CTL_NU], long step,
                 const char *what)
{
    static const double lo[CTL_NU] = CTL_LO;
    static const double hi[CTL_NU] = CTL_HI;
    static const int has_limit[CTL_NU] = CTL_HAS_LIMIT;
    int i;
    for (i = 0; i < CTL_NU; ++i) {
        if (!finite_real(cmd[i]) || !finite_real(s->cmd[i])) {
            printf("FAIL step %ld (%s): command %d not finite (%g)\n", step, what, i,
                   (double)cmd[i]);
            return 1;
        }
        if (has_limit[i] && ((double)cmd[i] < lo[i] || (double)cmd[i] > hi[i])) {
            printf("FAIL step %ld (%s): command %d = %.9g outside [%g, %g]\n", step, what, i,
                   (double)cmd[i], lo[i], hi[i]);
            return 1;
        }
    }
#ifdef CTL_NMODES
    if (!CTL_STATE_FINITE(s)) {
        printf("FAIL step %ld (%s): a controller state is not finite\n", step, what);
        return 1;
    }
    if (s->mode >= CTL_NMODES) {
        printf("FAIL step %ld (%s): mode %u invalid after the call\n", step, what,
               (unsigned)s->mode);
        return 1;
    }
#else
    for (i = 0; i < CTL_NX; ++i) {
        if (!finite_real(s->x[i])) {
            printf("FAIL step %ld (%s): state %d not finite (%g)\n", step, what, i,
                   (double)s->x[i]);
            return 1;
        }
    }
#endif
    return 0;
}

int main(int argc, char **argv)
{
    ctl_state_t s;
    ctl_real_t ref[CTL_NR > 0 ? CTL_NR : 1];
    ctl_real_t meas[CTL_NY > 0 ? CTL_NY : 1];
    ctl_real_t cmd[CTL_NU];
    ctl_real_t hold[CTL_NU];
    long steps;
    long k;
    long held = 0;
    long resets = 0;
    int regime = 0;
    int i;
    if (argc != 3) {
        fprintf(stderr, "usage: %s SEED STEPS\n", argv[0]);
        return 2;
    }
    rng_state = (uint64_t)strtoull(argv[1], NULL, 10) * UINT64_C(0x9E3779B97F4A7C15) + 1u;
    steps = strtol(argv[2], NULL, 10);
    ctl_init(&s);
    memset(cmd, 0, sizeof cmd);
    for (k = 0; k < steps; ++k) {
        if (k % 500 == 0) {
            regime = (int)(rnd() % 5u);
            if (rnd() % 4u == 0) {
                ctl_init(&s);
            }
        }
        for (i = 0; i < CTL_NR + CTL_NY; ++i) {
            int c;
            switch (regime) {
            case 0: /* any class, uniformly */
                c = (int)(rnd() % 10u);
                break;
            case 1: /* mostly ordinary, sparse extremes */
                c = (rnd() % 50u == 0) ? 1 + (int)(rnd() % 9u) : 0;
                break;
            case 2: /* alternating signs */
                c = (rnd() % 2u) ? 8 : 9;
                break;
            case 3: /* a saturating run: constant large input (windup) */
                c = 5;
                break;
            default: /* subnormals and zeros with ordinary values */
                c = (int)(rnd() % 3u) == 0 ? 0 : 6 + (int)(rnd() % 2u);
                break;
            }
            if (regime == 3) {
                const ctl_real_t v = (ctl_real_t)((i % 2) ? 1e3 : -1e3);
                if (i < CTL_NR) {
                    ref[i] = v;
                } else {
                    meas[i - CTL_NR] = v;
                }
                continue;
            }
            if (i < CTL_NR) {
                ref[i] = value(c, k);
            } else {
                meas[i - CTL_NR] = value(c, k);
            }
        }
#ifdef CTL_NMODES
        if (rnd() % 499u == 0) { /* a corrupted mode value: the safe mode must be taken */
            s.mode = (uint8_t)(rnd() & 0xffu);
        }
#endif
        ctl_step(&s, ref, meas, cmd);
        if (s.status & 3u) {
            ++held;
        }
        if (check(&s, cmd, k, "step")) {
            return 1;
        }
        if (rnd() % 997u == 0) { /* a bumpless switch with a random (maybe hostile) hold */
            for (i = 0; i < CTL_NU; ++i) {
                hold[i] = value((int)(rnd() % 10u), k);
            }
            if (ctl_reset(&s, hold, ref, meas) == 0) {
                ++resets;
            }
            if (check(&s, s.cmd, k, "reset")) {
                return 1;
            }
        }
    }
    printf("ok %ld steps, %ld held, %ld resets\n", steps, held, resets);
    return 0;
}
