/*
 * stewart_hil.c - hardware-in-the-loop harness: runs the real firmware ELF
 * (firmware/adxl335_stream) on simavr's emulated ATmega2560 and connects it
 * to the host the way a real Arduino Mega would be:
 *
 *   UART0 (TX and RX)  <->  a pseudo-terminal; the host opens its slave side
 *                           with pyserial like /dev/ttyACM0
 *   ADC0..ADC2         <-   millivolts given on the control channel (stdin)
 *   emulated time      ->   cycle-stamped replies on stdout
 *
 * Control channel (text lines on stdin; docs/protocol.md "HIL harness"):
 *
 *   V <cycle> <mv0> <mv1> <mv2>   from emulated cycle <cycle> on, drive
 *                                 ADC0..2 with these millivolts (integers,
 *                                 0..AREF); cycles must not decrease
 *   RUN <cycle>                   emulate up to <cycle>, then reply AT
 *   QUIT                          exit (EOF on stdin does the same)
 *
 * Replies (stdout, one per line):
 *
 *   READY <pty-path> <frequency-hz>   once, after start-up
 *   AT <cycle>                        the emulation reached RUN's cycle
 *   T <cycle> <byte>                  with --trace-uart: each byte the AVR
 *                                     sent on UART0, stamped with the cycle
 *   ERR <message>                     a bad command (the line is ignored)
 *
 * The emulation never runs past the last RUN cycle, so a driver that sends
 * voltages ahead of each RUN feeds the ADC as a function of *emulated* time,
 * independent of how fast the host is.  Without --realtime it runs as fast as
 * it can (tests timestamp frames with the T lines); with --realtime a 1 ms
 * cycle timer also paces emulated time to the wall clock (live use).
 *
 * simavr converts millivolts as  count = mv * 1023 / vref  (truncating); the
 * real chip computes  count = V * 1024 / VREF.  The host model knows both.
 */
#define _GNU_SOURCE
#include <errno.h>
#include <fcntl.h>
#include <getopt.h>
#include <poll.h>
#include <pty.h>
#include <signal.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <termios.h>
#include <time.h>
#include <unistd.h>

#include "avr_adc.h"
#include "avr_uart.h"
#include "sim_avr.h"
#include "sim_cycle_timers.h"
#include "sim_elf.h"
#include "sim_irq.h"

#define VQ_CAP (1u << 16)
#define OUT_CAP (1u << 16)
#define IN_CAP 4096
#define LINE_CAP 256

typedef struct {
    avr_cycle_count_t cycle;
    uint32_t mv[3];
} vevent_t;

static avr_t *avr;
static int verbose;
static int realtime;
static int trace_uart;
static uint32_t aref_mv = 3300;

static avr_irq_t *adc_irq[3];
static avr_irq_t *uart_in_irq;
static int uart_xon = 1;

static vevent_t vq[VQ_CAP];
static size_t vq_head, vq_count;
static avr_cycle_count_t vq_last_cycle;

static avr_cycle_count_t run_until;
static int at_pending; /* a RUN is outstanding */

static int pty_master = -1;
static int pty_slave = -1;
static uint8_t out_buf[OUT_CAP]; /* AVR -> pty, not yet written */
static size_t out_len;
static unsigned long long out_dropped;
static uint8_t in_buf[IN_CAP]; /* pty -> AVR, not yet delivered */
static size_t in_head, in_len;

static struct timespec wall_anchor;
static avr_cycle_count_t cycle_anchor;

static void die(const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    fprintf(stderr, "stewart_hil: ");
    vfprintf(stderr, fmt, ap);
    fprintf(stderr, "\n");
    va_end(ap);
    exit(2);
}

static void logger(avr_t *a, const int level, const char *fmt, va_list ap)
{
    (void)a;
    if (level <= LOG_WARNING || verbose) {
        fprintf(stderr, "simavr: ");
        vfprintf(stderr, fmt, ap);
    }
}

static double now_s(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

/* ---- UART ---- */

static void on_uart_byte(struct avr_irq_t *irq, uint32_t value, void *param)
{
    (void)irq;
    (void)param;
    uint8_t byte = (uint8_t)value;
    if (trace_uart) {
        printf("T %llu %u\n", (unsigned long long)avr->cycle, byte);
    }
    if (out_len < OUT_CAP) {
        out_buf[out_len++] = byte;
    } else {
        out_dropped++; /* nobody reads the pty: drop like a USB CDC would */
    }
}

static void on_uart_xon(struct avr_irq_t *irq, uint32_t value, void *param)
{
    (void)irq;
    (void)value;
    (void)param;
    uart_xon = 1;
}

static void on_uart_xoff(struct avr_irq_t *irq, uint32_t value, void *param)
{
    (void)irq;
    (void)value;
    (void)param;
    uart_xon = 0;
}

static void flush_pty_output(void)
{
    size_t done = 0;
    while (done < out_len) {
        ssize_t n = write(pty_master, out_buf + done, out_len - done);
        if (n > 0) {
            done += (size_t)n;
            continue;
        }
        if (n < 0 && errno == EINTR) {
            continue;
        }
        /* EAGAIN: the reader is behind and the pty is full -> drop */
        out_dropped += out_len - done;
        done = out_len;
    }
    out_len = 0;
}

static void service_pty_input(void)
{
    for (;;) {
        if (in_len == IN_CAP) {
            break;
        }
        size_t tail = (in_head + in_len) % IN_CAP;
        size_t room = (tail >= in_head) ? IN_CAP - tail : in_head - tail;
        if (room > IN_CAP - in_len) {
            room = IN_CAP - in_len;
        }
        ssize_t n = read(pty_master, in_buf + tail, room);
        if (n > 0) {
            in_len += (size_t)n;
            continue;
        }
        break; /* EAGAIN, or EIO while no one holds the slave (we do hold it) */
    }
    while (in_len > 0 && uart_xon) {
        uint8_t byte = in_buf[in_head];
        in_head = (in_head + 1) % IN_CAP;
        in_len--;
        avr_raise_irq(uart_in_irq, byte);
    }
}

/* ---- ADC voltages on a cycle timer, so they change at exact cycles ---- */

static avr_cycle_count_t apply_voltages(avr_t *a, avr_cycle_count_t when, void *param)
{
    (void)a;
    (void)param;
    while (vq_count > 0 && vq[vq_head].cycle <= when) {
        for (int i = 0; i < 3; i++) {
            avr_raise_irq(adc_irq[i], vq[vq_head].mv[i]);
        }
        vq_head = (vq_head + 1) % VQ_CAP;
        vq_count--;
    }
    return vq_count > 0 ? vq[vq_head].cycle : 0;
}

static void schedule_voltages(void)
{
    if (vq_count == 0) {
        return;
    }
    avr_cycle_count_t first = vq[vq_head].cycle;
    avr_cycle_count_t delay = first > avr->cycle ? first - avr->cycle : 0;
    avr_cycle_timer_register(avr, delay, apply_voltages, NULL);
}

/* ---- the 1 ms tick: bounds sleep jumps, paces to the wall clock ---- */

static avr_cycle_count_t tick(avr_t *a, avr_cycle_count_t when, void *param)
{
    (void)param;
    if (realtime) {
        double emu = (double)(when - cycle_anchor) / (double)a->frequency;
        struct timespec ts;
        clock_gettime(CLOCK_MONOTONIC, &ts);
        double wall = (double)(ts.tv_sec - wall_anchor.tv_sec) +
                      1e-9 * (double)(ts.tv_nsec - wall_anchor.tv_nsec);
        double ahead = emu - wall;
        if (ahead > 0.0) {
            struct timespec req = {.tv_sec = (time_t)ahead,
                                   .tv_nsec = (long)((ahead - (double)(time_t)ahead) * 1e9)};
            nanosleep(&req, NULL);
        } else if (ahead < -0.05) {
            /* the driver stalled us: re-anchor instead of racing to catch up */
            wall_anchor = ts;
            cycle_anchor = when;
        }
    }
    return when + a->frequency / 1000;
}

static avr_cycle_count_t stop_at(avr_t *a, avr_cycle_count_t when, void *param)
{
    (void)a;
    (void)when;
    (void)param;
    return 0; /* only here so that a sleeping core wakes at run_until */
}

static void no_sleep(avr_t *a, avr_cycle_count_t how_long)
{
    (void)a;
    (void)how_long; /* pacing, if any, is done by tick() */
}

/* ---- control channel ---- */

static void reply_at(void)
{
    printf("AT %llu\n", (unsigned long long)avr->cycle);
    fflush(stdout);
    at_pending = 0;
}

static void handle_line(char *line)
{
    unsigned long long c;
    unsigned long a, b, d;
    if (sscanf(line, "V %llu %lu %lu %lu", &c, &a, &b, &d) == 4) {
        if (c < vq_last_cycle) {
            printf("ERR V cycle %llu precedes the previous V cycle %llu\n", c,
                   (unsigned long long)vq_last_cycle);
            return;
        }
        if (a > aref_mv || b > aref_mv || d > aref_mv) {
            printf("ERR V millivolts %lu %lu %lu outside 0..%u (AREF)\n", a, b, d, aref_mv);
            return;
        }
        if (vq_count == VQ_CAP) {
            printf("ERR V queue full (%u events); send RUN before more V lines\n", VQ_CAP);
            return;
        }
        size_t slot = (vq_head + vq_count) % VQ_CAP;
        vq[slot].cycle = (avr_cycle_count_t)c;
        vq[slot].mv[0] = (uint32_t)a;
        vq[slot].mv[1] = (uint32_t)b;
        vq[slot].mv[2] = (uint32_t)d;
        vq_count++;
        vq_last_cycle = (avr_cycle_count_t)c;
        if (vq_count == 1) {
            schedule_voltages();
        }
        return;
    }
    if (sscanf(line, "RUN %llu", &c) == 1) {
        if ((avr_cycle_count_t)c > run_until) {
            run_until = (avr_cycle_count_t)c;
            avr_cycle_timer_register(avr, run_until - avr->cycle, stop_at, NULL);
        }
        at_pending = 1;
        return;
    }
    if (strncmp(line, "QUIT", 4) == 0) {
        fflush(stdout);
        exit(0);
    }
    if (line[0] != '\0') {
        printf("ERR unknown command '%s' (expected V, RUN or QUIT)\n", line);
    }
}

static char line_buf[LINE_CAP];
static size_t line_len;

/* Read what stdin has; returns 0 on EOF. */
static int service_stdin(void)
{
    char chunk[4096];
    for (;;) {
        ssize_t n = read(STDIN_FILENO, chunk, sizeof chunk);
        if (n == 0) {
            return 0;
        }
        if (n < 0) {
            if (errno == EINTR) {
                continue;
            }
            return 1; /* EAGAIN */
        }
        for (ssize_t i = 0; i < n; i++) {
            char ch = chunk[i];
            if (ch == '\n') {
                line_buf[line_len] = '\0';
                handle_line(line_buf);
                line_len = 0;
            } else if (line_len < LINE_CAP - 1) {
                line_buf[line_len++] = ch;
            }
        }
    }
}

static void usage(void)
{
    fprintf(stderr,
            "usage: stewart_hil [--realtime] [--trace-uart] [--aref-mv MV] [--avcc-mv MV]\n"
            "                   [--mcu NAME] [--freq HZ] [--verbose] FIRMWARE.elf\n"
            "Runs FIRMWARE.elf on simavr; UART0 on a pty, ADC0..2 driven from stdin.\n");
    exit(2);
}

int main(int argc, char **argv)
{
    const char *mcu = "atmega2560";
    uint32_t freq = 16000000;
    uint32_t avcc_mv = 5000;
    static struct option opts[] = {
        {"realtime", no_argument, 0, 'r'},   {"trace-uart", no_argument, 0, 't'},
        {"aref-mv", required_argument, 0, 'a'}, {"avcc-mv", required_argument, 0, 'c'},
        {"mcu", required_argument, 0, 'm'},  {"freq", required_argument, 0, 'f'},
        {"verbose", no_argument, 0, 'v'},    {0, 0, 0, 0}};
    int opt;
    while ((opt = getopt_long(argc, argv, "", opts, NULL)) != -1) {
        switch (opt) {
        case 'r': realtime = 1; break;
        case 't': trace_uart = 1; break;
        case 'a': aref_mv = (uint32_t)strtoul(optarg, NULL, 10); break;
        case 'c': avcc_mv = (uint32_t)strtoul(optarg, NULL, 10); break;
        case 'm': mcu = optarg; break;
        case 'f': freq = (uint32_t)strtoul(optarg, NULL, 10); break;
        case 'v': verbose = 1; break;
        default: usage();
        }
    }
    if (optind != argc - 1) {
        usage();
    }
    if (aref_mv == 0 || aref_mv > avcc_mv) {
        die("--aref-mv %u must be in 1..AVCC (%u mV)", aref_mv, avcc_mv);
    }
    signal(SIGPIPE, SIG_IGN);
    avr_global_logger_set(logger);

    elf_firmware_t fw;
    memset(&fw, 0, sizeof fw);
    if (elf_read_firmware(argv[optind], &fw) != 0) {
        die("cannot read firmware ELF '%s'; build it with make -C firmware/adxl335_stream",
            argv[optind]);
    }
    avr = avr_make_mcu_by_name(mcu);
    if (!avr) {
        die("simavr does not know the MCU '%s'", mcu);
    }
    avr_init(avr);
    avr_load_firmware(avr, &fw);
    avr->frequency = freq;
    avr->vcc = avcc_mv;
    avr->avcc = avcc_mv;
    avr->aref = aref_mv; /* the board's AREF pin, wired to the 3.3 V rail */
    avr->sleep = no_sleep;
    avr->log = verbose ? LOG_TRACE : LOG_WARNING;

    uint32_t flags = 0;
    avr_ioctl(avr, AVR_IOCTL_UART_GET_FLAGS('0'), &flags);
    flags &= ~(uint32_t)(AVR_UART_FLAG_STDIO | AVR_UART_FLAG_POLL_SLEEP);
    avr_ioctl(avr, AVR_IOCTL_UART_SET_FLAGS('0'), &flags);

    for (int i = 0; i < 3; i++) {
        adc_irq[i] = avr_io_getirq(avr, AVR_IOCTL_ADC_GETIRQ, ADC_IRQ_ADC0 + i);
        if (!adc_irq[i]) {
            die("no ADC IRQ %d on %s", i, mcu);
        }
        avr_raise_irq(adc_irq[i], aref_mv / 2);
    }
    avr_irq_t *out = avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_OUTPUT);
    uart_in_irq = avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_INPUT);
    avr_irq_t *xon = avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_OUT_XON);
    avr_irq_t *xoff = avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_OUT_XOFF);
    if (!out || !uart_in_irq || !xon || !xoff) {
        die("no UART0 IRQs on %s", mcu);
    }
    avr_irq_register_notify(out, on_uart_byte, NULL);
    avr_irq_register_notify(xon, on_uart_xon, NULL);
    avr_irq_register_notify(xoff, on_uart_xoff, NULL);

    char pty_name[256];
    if (openpty(&pty_master, &pty_slave, pty_name, NULL, NULL) != 0) {
        die("openpty failed: %s", strerror(errno));
    }
    /* raw, no echo: otherwise the line discipline would echo the AVR's own
     * bytes back to it and mangle binary frames */
    struct termios tio;
    tcgetattr(pty_slave, &tio);
    cfmakeraw(&tio);
    tcsetattr(pty_slave, TCSANOW, &tio);
    fcntl(pty_master, F_SETFL, fcntl(pty_master, F_GETFL) | O_NONBLOCK);
    fcntl(STDIN_FILENO, F_SETFL, fcntl(STDIN_FILENO, F_GETFL) | O_NONBLOCK);

    clock_gettime(CLOCK_MONOTONIC, &wall_anchor);
    cycle_anchor = avr->cycle;
    avr_cycle_timer_register(avr, freq / 1000, tick, NULL);

    printf("READY %s %u\n", pty_name, freq);
    fflush(stdout);

    double t_start = now_s();
    for (;;) {
        if (!service_stdin()) {
            break;
        }
        if (avr->cycle < run_until) {
            avr_cycle_count_t slice_end = avr->cycle + freq / 1000;
            if (slice_end > run_until) {
                slice_end = run_until;
            }
            while (avr->cycle < slice_end) {
                int state = avr_run(avr);
                if (state == cpu_Done || state == cpu_Crashed) {
                    fflush(stdout);
                    die("the AVR core stopped (state %d) at cycle %llu", state,
                        (unsigned long long)avr->cycle);
                }
            }
            flush_pty_output();
            service_pty_input();
            continue;
        }
        flush_pty_output();
        if (at_pending) {
            reply_at();
        }
        fflush(stdout);
        service_pty_input();
        struct pollfd fds[2] = {{.fd = STDIN_FILENO, .events = POLLIN},
                                {.fd = pty_master, .events = POLLIN}};
        poll(fds, 2, 5);
    }
    fflush(stdout);
    if (verbose || out_dropped) {
        fprintf(stderr, "stewart_hil: %.3f s emulated in %.3f s wall, %llu UART bytes dropped\n",
                (double)avr->cycle / freq, now_s() - t_start, out_dropped);
    }
    return 0;
}
