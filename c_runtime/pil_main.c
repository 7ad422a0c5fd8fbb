/* pil_main.c: the processor-in-the-loop program of `cdmgen pil` (one controller, one board).
 *
 * Built by cdmgen.pil with the controller, cortex_m4f_startup.c and the board's link
 * script: -DCDMGEN_NAME=<name> -DCDMGEN_HEADER='"<name>.h"' -DCDMGEN_NR=<NAME>_NR
 * -DCDMGEN_NY=<NAME>_NY -DCDMGEN_IR_HASH=<NAME>_IR_HASH, and for the UART transport
 * -DCDMGEN_PIL_UART=1 -DCDMGEN_UART_IRQ=<n> with the board file (board_<board>.c).
 *
 * The host (cdmgen/pil) closes the loop one step at a time: it sends one request, the
 * board runs it and sends one reply, and only then does the host advance its plant.
 * Every word is little-endian; real_t is the controller's type (float or double).
 *
 *   hello   board -> host, once after boot: 16 uint32 words
 *           magic 0x504D4443 ("CDMP"), protocol version 1, NX (length of x[]), NR, NY, NU,
 *           sizeof(real_t), name_selftest() (int32), CPUID, MVFR0, FPSCR at boot (before
 *           the self-test), the IR hash (first 32 bits of the IR's sha256), request size,
 *           reply size, FPDSCR (the FP modes an interrupt handler starts with), 0
 *   request host -> board: uint32 op, uint32 seq, real_t hold[NU], ref[NR], meas[NY]
 *           op 'I' name_init, 'S' name_step, 'R' name_reset(hold, ref, meas), 'Q' exit 0
 *   reply   board -> host, one per request but 'Q': int32 code (name_reset's result, else
 *           0), uint32 seq (echoed), uint32 fault_count, uint32 status, real_t cmd[NU]
 *           (the step's output), x[NX], state cmd[NU] (the state after the request), and
 *           with a reference shaper (-DCDMGEN_NS=<NAME>_NS) its sy[NS], sd[NS]
 *
 * Transports: Arm semihosting (default): SYS_OPEN of the FIFOs "pil.req" (read) and
 * "pil.rsp" (write) in QEMU's working directory, SYS_READ and SYS_WRITE on them, all in
 * thread mode. UART (-DCDMGEN_PIL_UART=1): the board's UART, received under interrupt;
 * a request is served inside the UART interrupt as soon as its last byte arrives (the
 * control step runs in handler mode, as a flight computer's frame interrupt would run it),
 * and main sleeps in WFI in between.
 *
 * -DCDMGEN_PIL_SUPERVISOR=1 (a supervisor module, cdmgen.pil.supervisor): the reply carries
 * uint32 mode in place of fault_count, and the whole state struct (every mode's controller,
 * cmd, counters, mode, status: its bytes as the AAPCS lays them out) in place of x[] and
 * the state's cmd[]; NX in the hello is sizeof(state_t).
 *
 * -DCDMGEN_PIL_FPSCR=<bits> (fault injection for the tests) ORs bits into FPSCR and
 * FPDSCR at boot, before the self-test: 0x00C00000 selects round-toward-zero, 0x01000000
 * flush-to-zero. A board in a wrong FP mode must fail the self-test or the comparison.
 */
#include <stdint.h>

#define CDMGEN_CAT2(a, b) a##b
#define CDMGEN_CAT(a, b) CDMGEN_CAT2(a, b)
#define CDMGEN_FN(suffix) CDMGEN_CAT(CDMGEN_NAME, suffix)

#include CDMGEN_HEADER

typedef CDMGEN_CAT(CDMGEN_NAME, _real_t) real_t;
typedef CDMGEN_CAT(CDMGEN_NAME, _state_t) state_t;

#if defined(CDMGEN_PIL_SUPERVISOR) && CDMGEN_PIL_SUPERVISOR
#define PIL_NX (sizeof(state_t))
#else
#define PIL_NX (sizeof(((state_t *)0)->x) / sizeof(real_t))
#endif
#define PIL_NU (sizeof(((state_t *)0)->cmd) / sizeof(real_t))
#define PIL_NR (CDMGEN_NR)
#define PIL_NY (CDMGEN_NY)
#define PIL_NR_A ((PIL_NR) > 0 ? (PIL_NR) : 1)
#define PIL_NY_A ((PIL_NY) > 0 ? (PIL_NY) : 1)

#define PIL_MAGIC 0x504D4443u
#define PIL_VERSION 1u

/* exit statuses of the program besides 0 (the host said 'Q') */
#define PIL_EXIT_BAD_OP 65  /* a request with an unknown op: the host and board disagree */
#define PIL_EXIT_OPEN 66    /* semihosting: the FIFOs could not be opened */
#define PIL_EXIT_WRITE 67   /* semihosting: a reply could not be written */
#define PIL_EXIT_EOF 68     /* semihosting: the host closed its end of the request FIFO */

void cdmgen_exit(int code);
int cdmgen_semihost(int op, void *arg);

typedef struct {
    uint32_t op;
    uint32_t seq;
    real_t hold[PIL_NU];
    real_t ref[PIL_NR_A];
    real_t meas[PIL_NY_A];
} pil_request_t;

#if defined(CDMGEN_PIL_SUPERVISOR) && CDMGEN_PIL_SUPERVISOR
typedef struct {
    int32_t code;
    uint32_t seq;
    uint32_t mode;
    uint32_t status;
    real_t cmd[PIL_NU];
    state_t state;
} pil_reply_t;
#else
typedef struct {
    int32_t code;
    uint32_t seq;
    uint32_t fault_count;
    uint32_t status;
    real_t cmd[PIL_NU];
    real_t x[PIL_NX];
    real_t scmd[PIL_NU];
#ifdef CDMGEN_NS
    real_t sy[CDMGEN_NS];
    real_t sd[CDMGEN_NS];
#endif
} pil_reply_t;
#endif

static state_t pil_state;
static pil_request_t pil_rq;
static pil_reply_t pil_rp;
static uint32_t pil_hello[16];

static void pil_send(const uint8_t *p, uint32_t n);

/* Serve the request in pil_rq: run it, send the reply. Returns 1 for 'Q', 2 for an
 * unknown op, 0 otherwise. */
static int pil_serve(void)
{
    uint32_t i;
    pil_rp.code = 0;
    pil_rp.seq = pil_rq.seq;
    switch (pil_rq.op) {
    case 'I':
        CDMGEN_FN(_init)(&pil_state);
        break;
    case 'S':
        CDMGEN_FN(_step)(&pil_state, pil_rq.ref, pil_rq.meas, pil_rp.cmd);
        break;
    case 'R':
        pil_rp.code = (int32_t)CDMGEN_FN(_reset)(&pil_state, pil_rq.hold, pil_rq.ref,
                                                 pil_rq.meas);
        break;
    case 'Q':
        return 1;
    default:
        return 2;
    }
#if defined(CDMGEN_PIL_SUPERVISOR) && CDMGEN_PIL_SUPERVISOR
    (void)i;
    pil_rp.state = pil_state;
    pil_rp.mode = (uint32_t)pil_state.mode;
#else
    for (i = 0u; i < PIL_NX; ++i) {
        pil_rp.x[i] = pil_state.x[i];
    }
    for (i = 0u; i < PIL_NU; ++i) {
        pil_rp.scmd[i] = pil_state.cmd[i];
    }
#ifdef CDMGEN_NS
    for (i = 0u; i < (uint32_t)CDMGEN_NS; ++i) {
        pil_rp.sy[i] = pil_state.sy[i];
        pil_rp.sd[i] = pil_state.sd[i];
    }
#endif
    pil_rp.fault_count = (uint32_t)pil_state.fault_count;
#endif
    pil_rp.status = (uint32_t)pil_state.status;
    pil_send((const uint8_t *)&pil_rp, (uint32_t)sizeof pil_rp);
    return 0;
}

#if defined(CDMGEN_PIL_UART) && CDMGEN_PIL_UART
/* ---- UART: the board file supplies the driver ------------------------------------- */
void cdmgen_board_uart_init(void);
void cdmgen_board_uart_write(const uint8_t *p, uint32_t n);
void cdmgen_uart_rx(uint8_t c);

static uint32_t pil_rx_count;

static void pil_send(const uint8_t *p, uint32_t n)
{
    cdmgen_board_uart_write(p, n);
}

/* Called by the board's UART interrupt for every received byte. */
void cdmgen_uart_rx(uint8_t c)
{
    ((uint8_t *)&pil_rq)[pil_rx_count] = c;
    pil_rx_count++;
    if (pil_rx_count == (uint32_t)sizeof pil_rq) {
        int r;
        pil_rx_count = 0u;
        r = pil_serve();
        if (r == 1) {
            cdmgen_exit(0);
        } else if (r != 0) {
            cdmgen_exit(PIL_EXIT_BAD_OP);
        }
    }
}

static void pil_open(void)
{
    pil_rx_count = 0u;
    cdmgen_board_uart_init();  /* from here on, requests are served in the interrupt */
}

static int pil_run(void)
{
    for (;;) {
        __asm__ volatile("wfi" ::: "memory");
    }
}
#else
/* ---- semihosting: SYS_READ / SYS_WRITE on two FIFOs --------------------------------- */
#define SYS_OPEN 0x01
#define SYS_WRITE 0x05
#define SYS_READ 0x06
#define MODE_RB 1   /* "rb" */
#define MODE_WB 5   /* "wb" */

static int pil_fd_in = -1;
static int pil_fd_out = -1;

static int pil_sys_open(const char *path, uint32_t len, uint32_t mode)
{
    uint32_t args[3];
    args[0] = (uint32_t)(uintptr_t)path;
    args[1] = mode;
    args[2] = len;
    return cdmgen_semihost(SYS_OPEN, args);
}

static void pil_send(const uint8_t *p, uint32_t n)
{
    uint32_t args[3];
    args[0] = (uint32_t)pil_fd_out;
    args[1] = (uint32_t)(uintptr_t)p;
    args[2] = n;
    if (cdmgen_semihost(SYS_WRITE, args) != 0) {
        cdmgen_exit(PIL_EXIT_WRITE);
    }
}

static void pil_receive(uint8_t *p, uint32_t n)
{
    while (n > 0u) {
        uint32_t args[3];
        uint32_t left;
        args[0] = (uint32_t)pil_fd_in;
        args[1] = (uint32_t)(uintptr_t)p;
        args[2] = n;
        left = (uint32_t)cdmgen_semihost(SYS_READ, args);
        if (left >= n) {
            cdmgen_exit(PIL_EXIT_EOF);
        }
        p += n - left;
        n = left;
    }
}

static void pil_open(void)
{
    pil_fd_in = pil_sys_open("pil.req", 7u, MODE_RB);
    pil_fd_out = pil_sys_open("pil.rsp", 7u, MODE_WB);
    if (pil_fd_in < 0 || pil_fd_out < 0) {
        cdmgen_exit(PIL_EXIT_OPEN);
    }
}

static int pil_run(void)
{
    for (;;) {
        int r;
        pil_receive((uint8_t *)&pil_rq, (uint32_t)sizeof pil_rq);
        r = pil_serve();
        if (r == 1) {
            return 0;
        }
        if (r != 0) {
            return PIL_EXIT_BAD_OP;
        }
    }
}
#endif

#define PIL_CPUID (*(volatile const uint32_t *)0xE000ED00u)
#define PIL_MVFR0 (*(volatile const uint32_t *)0xE000EF40u)
#define PIL_FPDSCR (*(volatile uint32_t *)0xE000EF3Cu)

static uint32_t pil_get_fpscr(void)
{
    uint32_t v;
    __asm__ volatile("vmrs %0, fpscr" : "=r"(v));
    return v;
}

int main(void)
{
#ifdef CDMGEN_PIL_FPSCR
    {
        uint32_t v = pil_get_fpscr() | (uint32_t)(CDMGEN_PIL_FPSCR);
        __asm__ volatile("vmsr fpscr, %0" : : "r"(v) : "memory");
        PIL_FPDSCR |= (uint32_t)(CDMGEN_PIL_FPSCR);
    }
#endif
    pil_hello[0] = PIL_MAGIC;
    pil_hello[1] = PIL_VERSION;
    pil_hello[2] = (uint32_t)PIL_NX;
    pil_hello[3] = (uint32_t)PIL_NR;
    pil_hello[4] = (uint32_t)PIL_NY;
    pil_hello[5] = (uint32_t)PIL_NU;
    pil_hello[6] = (uint32_t)sizeof(real_t);
    pil_hello[8] = PIL_CPUID;
    pil_hello[9] = PIL_MVFR0;
    pil_hello[10] = pil_get_fpscr();
    pil_hello[7] = (uint32_t)CDMGEN_FN(_selftest)();
    pil_hello[11] = (uint32_t)(CDMGEN_IR_HASH);
    pil_hello[12] = (uint32_t)sizeof pil_rq;
    pil_hello[13] = (uint32_t)sizeof pil_rp;
    pil_hello[14] = PIL_FPDSCR;
    pil_hello[15] = 0u;
    pil_open();
    pil_send((const uint8_t *)pil_hello, (uint32_t)sizeof pil_hello);
    return pil_run();
}
