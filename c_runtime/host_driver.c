/* host_driver.c: replay a recorded input sequence through a generated controller (host).
 *
 * Built by cdmgen.wcet.host with the controller: -DCDMGEN_NAME=<name>
 * -DCDMGEN_HEADER='"<name>.h"' -DCDMGEN_NR=<NR> -DCDMGEN_NY=<NY>. Usage: host_driver IN OUT [TSC]
 *
 * IN is a sequence of records, each a one-byte opcode followed by its operands in the
 * controller's real type (little-endian, as the host stores them):
 *   'I'                                 name_init
 *   'S' x[max(NX,1)] cmd[NU] u32 u8     write the whole state (x, cmd, fault_count, status;
 *                                       with -DCDMGEN_NS=<NS>, a reference shaper's state:
 *                                       then sy[NS] sd[NS])
 *   'R' hold[NU] ref[NR] meas[NY]       name_reset; writes its int32 return code to OUT
 *   'T' ref[NR] meas[NY]                name_step; writes cmd[NU], then x, cmd, u32, u8
 *                                       (and sy, sd)
 * TSC, when given, receives one uint64 per step: rdtsc ticks around the call (x86 only,
 * colour only: a VM's maxima are preemption). Under callgrind, --toggle-collect=<name>_step
 * restricts the counts to the step itself, whatever this file does around it.
 */
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#if defined(__x86_64__) || defined(__i386__)
#include <x86intrin.h>
#define CDMGEN_HAVE_TSC 1
#endif

#define CDMGEN_CAT2(a, b) a##b
#define CDMGEN_CAT(a, b) CDMGEN_CAT2(a, b)
#define CDMGEN_FN(suffix) CDMGEN_CAT(CDMGEN_NAME, suffix)
#ifndef CDMGEN_STEP
#define CDMGEN_STEP CDMGEN_FN(_step)  /* -DCDMGEN_STEP=other_step: same signature */
#endif

#include CDMGEN_HEADER

#ifdef CDMGEN_STEP_DECL
CDMGEN_STEP_DECL;  /* the prototype of an alternative step */
#endif

typedef CDMGEN_CAT(CDMGEN_NAME, _real_t) real_t;
typedef CDMGEN_CAT(CDMGEN_NAME, _state_t) state_t;

#define NXA ((int)(sizeof(((state_t *)0)->x) / sizeof(real_t)))
#define NU ((int)(sizeof(((state_t *)0)->cmd) / sizeof(real_t)))
#define NMAX 64

static void get(void *dst, size_t n, FILE *f)
{
    if (fread(dst, 1, n, f) != n) {
        fprintf(stderr, "host_driver: truncated input\n");
        exit(2);
    }
}

static void put(const void *src, size_t n, FILE *f)
{
    if (fwrite(src, 1, n, f) != n) {
        fprintf(stderr, "host_driver: write failed\n");
        exit(2);
    }
}

static void put_state(const state_t *s, FILE *f)
{
    put(s->x, sizeof s->x, f);
    put(s->cmd, sizeof s->cmd, f);
    put(&s->fault_count, sizeof s->fault_count, f);
    put(&s->status, sizeof s->status, f);
#ifdef CDMGEN_NS
    put(s->sy, sizeof s->sy, f);
    put(s->sd, sizeof s->sd, f);
#endif
}

int main(int argc, char **argv)
{
    static state_t s;
    static real_t ref[NMAX], meas[NMAX], cmd[NMAX], hold[NMAX];
    const size_t nr = sizeof(real_t) * (size_t)CDMGEN_NR;
    const size_t ny = sizeof(real_t) * (size_t)CDMGEN_NY;
    FILE *in, *out, *tsc = NULL;
    int op;
    if (CDMGEN_NR > NMAX || CDMGEN_NY > NMAX || NU > NMAX) {
        fprintf(stderr, "host_driver: controller too large\n");
        return 2;
    }
    if (argc < 3) {
        fprintf(stderr, "usage: host_driver IN OUT [TSC]\n");
        return 2;
    }
    in = fopen(argv[1], "rb");
    out = fopen(argv[2], "wb");
    if (argc > 3) {
        tsc = fopen(argv[3], "wb");
    }
    if (in == NULL || out == NULL || (argc > 3 && tsc == NULL)) {
        fprintf(stderr, "host_driver: cannot open files\n");
        return 2;
    }
    CDMGEN_FN(_init)(&s);
    while ((op = fgetc(in)) != EOF) {
        if (op == 'I') {
            CDMGEN_FN(_init)(&s);
        } else if (op == 'S') {
            get(s.x, sizeof s.x, in);
            get(s.cmd, sizeof s.cmd, in);
            get(&s.fault_count, sizeof s.fault_count, in);
            get(&s.status, sizeof s.status, in);
#ifdef CDMGEN_NS
            get(s.sy, sizeof s.sy, in);
            get(s.sd, sizeof s.sd, in);
#endif
        } else if (op == 'R') {
            int32_t code;
            get(hold, sizeof(real_t) * (size_t)NU, in);
            get(ref, nr, in);
            get(meas, ny, in);
            code = (int32_t)CDMGEN_FN(_reset)(&s, hold, ref, meas);
            put(&code, sizeof code, out);
        } else if (op == 'T') {
            get(ref, nr, in);
            get(meas, ny, in);
            if (tsc != NULL) {
#ifdef CDMGEN_HAVE_TSC
                uint64_t t0, t1;
                _mm_lfence();
                t0 = __rdtsc();
                _mm_lfence();
                CDMGEN_STEP(&s, ref, meas, cmd);
                _mm_lfence();
                t1 = __rdtsc();
                t1 -= t0;
                put(&t1, sizeof t1, tsc);
#else
                CDMGEN_STEP(&s, ref, meas, cmd);
#endif
            } else {
                CDMGEN_STEP(&s, ref, meas, cmd);
            }
            put(cmd, sizeof(real_t) * (size_t)NU, out);
            put_state(&s, out);
        } else {
            fprintf(stderr, "host_driver: bad opcode %d\n", op);
            return 2;
        }
    }
    fclose(in);
    fclose(out);
    if (tsc != NULL) {
        fclose(tsc);
    }
    return 0;
}
