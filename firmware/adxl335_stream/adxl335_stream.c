/*
 * adxl335_stream.c - stream an ADXL335 accelerometer from an ATmega2560
 * (Arduino Mega 2560) to the host at a fixed, host-settable rate.
 *
 * Written against avr-libc only (no Arduino core), see the Makefile; the
 * sketch file adxl335_stream.ino lets the Arduino IDE open and upload it.
 *
 * Wiring (docs/protocol.md): ADXL335 X/Y/Z -> A0/A1/A2, ADXL335 VCC -> 3.3 V,
 * AREF -> the same 3.3 V rail.  The ADC therefore measures ratiometrically
 * (the ADXL335's zero-g level and sensitivity scale with its supply, and so
 * does the reference): 1 count = 3.3 V / 1024 = 3.22 mV = 9.8 mg.  Because
 * AREF is driven externally the firmware must NEVER select AVcc or the
 * internal 1.1/2.56 V references (REFS1:0 != 00): the datasheet warns that
 * the selected reference is then shorted to the voltage on AREF.  Every write
 * of ADMUX below goes through ADMUX_AREF(), which keeps REFS1:0 = 00.
 *
 * Timing: Timer1 in CTC mode raises TIMER1_COMPA at the sample rate; that
 * interrupt starts a burst of 3 * N conversions, interleaved X, Y, Z, X, ...
 * so that the three axes' mean sampling instants coincide to within one
 * conversion (104 us).  The ADC interrupt accumulates and starts the next
 * conversion; the burst's end hands the sums to the main loop, which builds
 * the frame and queues it.  UART0 transmits from a ring buffer in the UDRE
 * interrupt, so sending never blocks sampling.  No delay loops anywhere.
 */
#include <avr/interrupt.h>
#include <avr/io.h>
#include <avr/sleep.h>
#include <avr/wdt.h>
#include <stdint.h>
#include <util/crc16.h>

#include "protocol.h"

#ifndef F_CPU
#error "F_CPU must be defined (16000000UL on the Arduino Mega 2560)"
#endif

/* External AREF (REFS1:0 = 00), right-adjusted result, channel 0..7. */
#define ADMUX_AREF(ch) ((uint8_t)((ch) & 0x07))

/* ADC clock = F_CPU / 128 = 125 kHz (within the 50-200 kHz of full 10-bit
 * resolution); one conversion = 13 ADC clocks = 1664 CPU cycles. */
#define ADC_PRESCALER_BITS ((1 << ADPS2) | (1 << ADPS1) | (1 << ADPS0))
#define CYCLES_PER_CONVERSION (13UL * 128UL)

/* 115200 baud with U2X: UBRR = F_CPU / (8 * 115200) - 1 = 16 (-> 117647 baud,
 * +2.1 %, the value the Arduino bootloader and core use). */
#define UART_UBRR 16

#define TX_BUF_SIZE 256 /* power of two; uint8_t indices wrap by themselves */
#define RX_BUF_SIZE 32  /* power of two */
#define CMD_MAX_LEN 8

/* ---- transmit ring buffer (main loop produces, UDRE interrupt consumes) ---- */
static volatile uint8_t tx_buf[TX_BUF_SIZE];
static volatile uint8_t tx_head; /* written by main only */
static volatile uint8_t tx_tail; /* written by the ISR only */

/* ---- receive ring buffer (RX interrupt produces, main loop consumes) ---- */
static volatile uint8_t rx_buf[RX_BUF_SIZE];
static volatile uint8_t rx_head;
static volatile uint8_t rx_tail;

/* ---- sampling state ---- */
static volatile uint8_t burst_active;
static volatile uint8_t burst_channel;
static volatile uint8_t burst_round;
static volatile uint8_t burst_n;      /* oversamples of the running burst */
static volatile uint8_t next_n = 16;  /* applied at the next burst start */
static volatile uint8_t next_log2n = 4;
static volatile uint8_t burst_log2n;
static volatile uint16_t burst_sum[3];

static volatile uint8_t sample_ready;
static volatile uint16_t ready_sum[3];
static volatile uint8_t ready_log2n;
static volatile uint8_t pending_flags; /* overrun flags for the next frame */

/* ---- rate configuration (main loop only) ---- */
static uint16_t rate_hz = RATE_DEFAULT_HZ;
static uint16_t rate_centi_hz;
static uint16_t seq;

ISR(USART0_UDRE_vect)
{
    uint8_t tail = tx_tail;
    if (tail == tx_head) {
        UCSR0B &= (uint8_t)~(1 << UDRIE0); /* nothing left: stop the interrupt */
        return;
    }
    UDR0 = tx_buf[tail];
    tx_tail = (uint8_t)(tail + 1);
}

ISR(USART0_RX_vect)
{
    uint8_t status = UCSR0A;
    uint8_t byte = UDR0;
    if (status & ((1 << FE0) | (1 << DOR0))) {
        return; /* framing error / overrun: drop the byte, the parser resyncs on '\n' */
    }
    uint8_t next = (uint8_t)((rx_head + 1) & (RX_BUF_SIZE - 1));
    if (next != rx_tail) {
        rx_buf[rx_head] = byte;
        rx_head = next;
    }
}

ISR(TIMER1_COMPA_vect)
{
    if (burst_active) {
        /* the previous burst is still converting: skip this tick, say so */
        pending_flags |= FLAG_TIMER_OVERRUN;
        return;
    }
    burst_active = 1;
    burst_channel = 0;
    burst_round = 0;
    burst_n = next_n;
    burst_log2n = next_log2n;
    burst_sum[0] = 0;
    burst_sum[1] = 0;
    burst_sum[2] = 0;
    ADMUX = ADMUX_AREF(0);
    ADCSRA |= (1 << ADSC);
}

ISR(ADC_vect)
{
    uint16_t value = ADC; /* reads ADCL then ADCH */
    uint8_t ch = burst_channel;
    burst_sum[ch] += value;
    ch++;
    if (ch == 3) {
        ch = 0;
        burst_round++;
        if (burst_round == burst_n) {
            if (sample_ready) {
                pending_flags |= FLAG_TIMER_OVERRUN; /* main loop fell behind */
            }
            ready_sum[0] = burst_sum[0];
            ready_sum[1] = burst_sum[1];
            ready_sum[2] = burst_sum[2];
            ready_log2n = burst_log2n;
            sample_ready = 1;
            burst_active = 0;
            return;
        }
    }
    burst_channel = ch;
    ADMUX = ADMUX_AREF(ch);
    ADCSRA |= (1 << ADSC);
}

static uint16_t crc16_ccitt_false(const uint8_t *data, uint8_t len)
{
    /* poly 0x1021, init 0xFFFF, no reflection, no final xor */
    uint16_t crc = 0xFFFF;
    for (uint8_t i = 0; i < len; i++) {
        crc = _crc_xmodem_update(crc, data[i]);
    }
    return crc;
}

static uint8_t tx_free(void)
{
    return (uint8_t)(TX_BUF_SIZE - 1 - (uint8_t)(tx_head - tx_tail));
}

/* Queue a whole frame or nothing (a partial frame would cost the host a
 * resync); returns 0 if the buffer had no room. */
static uint8_t queue_frame(uint8_t frame[FRAME_LEN])
{
    uint16_t crc = crc16_ccitt_false(&frame[2], FRAME_LEN - 4);
    frame[0] = FRAME_SYNC0;
    frame[1] = FRAME_SYNC1;
    frame[FRAME_LEN - 2] = (uint8_t)(crc & 0xFF);
    frame[FRAME_LEN - 1] = (uint8_t)(crc >> 8);
    if (tx_free() < FRAME_LEN) {
        return 0;
    }
    uint8_t head = tx_head;
    for (uint8_t i = 0; i < FRAME_LEN; i++) {
        tx_buf[head] = frame[i];
        head = (uint8_t)(head + 1);
    }
    tx_head = head;
    UCSR0B |= (1 << UDRIE0);
    return 1;
}

static void put_u16(uint8_t *p, uint16_t v)
{
    p[0] = (uint8_t)(v & 0xFF);
    p[1] = (uint8_t)(v >> 8);
}

static void send_status(uint8_t reason)
{
    uint8_t frame[FRAME_LEN];
    frame[2] = FRAME_TYPE_STATUS;
    frame[3] = reason;
    put_u16(&frame[4], seq);
    put_u16(&frame[6], rate_hz);
    put_u16(&frame[8], rate_centi_hz);
    put_u16(&frame[10], (uint16_t)(((uint16_t)PROTOCOL_VERSION << 8) | next_n));
    (void)queue_frame(frame); /* status frames are rare; if the buffer is full, drop */
}

static void send_sample(void)
{
    uint8_t frame[FRAME_LEN];
    uint16_t sums[3];
    uint8_t log2n;
    uint8_t flags;

    cli();
    sums[0] = ready_sum[0];
    sums[1] = ready_sum[1];
    sums[2] = ready_sum[2];
    log2n = ready_log2n;
    sample_ready = 0;
    flags = pending_flags;
    pending_flags = 0;
    sei();

    uint8_t shift = (uint8_t)(COUNT_FRACTION_BITS - log2n); /* sum * 16 / N */
    frame[2] = FRAME_TYPE_SAMPLE;
    frame[3] = (uint8_t)((log2n & FLAG_LOG2N_MASK) | flags);
    put_u16(&frame[4], seq);
    for (uint8_t a = 0; a < 3; a++) {
        put_u16(&frame[6 + 2 * a], (uint16_t)(sums[a] << shift));
    }
    seq++; /* also on a dropped frame, so the host sees the gap */
    if (!queue_frame(frame)) {
        cli();
        pending_flags |= FLAG_TX_OVERFLOW;
        sei();
    }
}

/* Program Timer1 for rate_hz and pick the oversample count that fits. */
static void configure_rate(uint16_t hz)
{
    static const uint16_t prescalers[] = {1, 8, 64, 256, 1024};
    static const uint8_t cs_bits[] = {1, 2, 3, 4, 5};
    uint32_t ticks = 0;
    uint8_t k;
    for (k = 0; k < 5; k++) {
        uint32_t tick_hz = F_CPU / prescalers[k];
        ticks = (tick_hz + hz / 2) / hz;
        if (ticks <= 65536UL) {
            break;
        }
    }
    uint32_t period_cycles = ticks * prescalers[k];
    /* oversamples: the largest power of two <= 16 whose 3*N conversions fit
     * in 3/4 of the period (leaves margin for interrupt latency) */
    uint8_t n = MAX_OVERSAMPLE;
    uint8_t log2n = 4;
    while (n > 1 && 3UL * n * CYCLES_PER_CONVERSION > period_cycles / 4 * 3) {
        n >>= 1;
        log2n--;
    }

    cli();
    /* A running burst belongs to the old rate and lasts up to 3/4 of the old
     * period (<= 5 ms); the new timer's first tick could come before it ends
     * and be reported as a spurious overrun.  Sleep until it completes (the
     * ADC interrupt ends it; the sample it makes is sent by the main loop
     * as usual), then reprogram the timer with interrupts off. */
    while (burst_active) {
        sleep_enable();
        sei(); /* the instruction after SEI runs before any interrupt */
        sleep_cpu();
        sleep_disable();
        cli();
    }
    /* CTC mode, TOP = OCR1A.  The clock is selected before OCR1A is written
     * because simavr only honours an OCR write once the timer has a mode; a
     * compare match during these few cycles is cleared by the TIFR1 write. */
    TCCR1A = 0;
    TCCR1B = (uint8_t)((1 << WGM12) | cs_bits[k]);
    OCR1A = (uint16_t)(ticks - 1);
    TCNT1 = 0;
    TIFR1 = (1 << OCF1A);
    next_n = n;
    next_log2n = log2n;
    sei();

    rate_hz = hz;
    rate_centi_hz = (uint16_t)((F_CPU * 100UL + period_cycles / 2) / period_cycles);
}

static void handle_command(const char *cmd, uint8_t len)
{
    if (len == 1 && cmd[0] == 'Q') {
        send_status(STATUS_QUERY);
        return;
    }
    if (len >= 2 && len <= 4 && cmd[0] == 'R') {
        uint16_t value = 0;
        for (uint8_t i = 1; i < len; i++) {
            if (cmd[i] < '0' || cmd[i] > '9') {
                send_status(STATUS_BAD_COMMAND);
                return;
            }
            value = (uint16_t)(value * 10 + (uint16_t)(cmd[i] - '0'));
        }
        if (value < RATE_MIN_HZ || value > RATE_MAX_HZ) {
            send_status(STATUS_RATE_REJECTED);
            return;
        }
        configure_rate(value);
        send_status(STATUS_RATE_SET);
        return;
    }
    send_status(STATUS_BAD_COMMAND);
}

static void poll_commands(void)
{
    static char line[CMD_MAX_LEN];
    static uint8_t len;
    static uint8_t overlong;
    while (rx_tail != rx_head) {
        uint8_t byte = rx_buf[rx_tail];
        rx_tail = (uint8_t)((rx_tail + 1) & (RX_BUF_SIZE - 1));
        if (byte == '\n' || byte == '\r') {
            if (overlong) {
                send_status(STATUS_BAD_COMMAND);
            } else if (len > 0) {
                handle_command(line, len);
            }
            len = 0;
            overlong = 0;
        } else if (len < CMD_MAX_LEN) {
            line[len++] = (char)byte;
        } else {
            overlong = 1;
        }
    }
}

static void init_hardware(void)
{
    MCUSR = 0;
    wdt_disable();

    /* UART0: 115200 8N1, RX interrupt on; UDRE interrupt enabled on demand */
    UCSR0A = (1 << U2X0); /* before UBRR: simavr derives the baud rate on the UBRR write */
    UBRR0H = (uint8_t)(UART_UBRR >> 8);
    UBRR0L = (uint8_t)(UART_UBRR & 0xFF);
    UCSR0C = (1 << UCSZ01) | (1 << UCSZ00);
    UCSR0B = (1 << RXEN0) | (1 << TXEN0) | (1 << RXCIE0);

    /* ADC: external AREF, ADC0..2 without digital input buffers */
    DIDR0 = (1 << ADC0D) | (1 << ADC1D) | (1 << ADC2D);
    ADCSRB = 0; /* MUX5 = 0 (channels 0..7), no auto trigger */
    ADMUX = ADMUX_AREF(0);
    ADCSRA = (1 << ADEN) | (1 << ADIE) | ADC_PRESCALER_BITS;

    configure_rate(RATE_DEFAULT_HZ);
    TIMSK1 = (1 << OCIE1A);
    set_sleep_mode(SLEEP_MODE_IDLE);
}

int main(void)
{
    init_hardware();
    sei();
    send_status(STATUS_BOOT);
    for (;;) {
        if (sample_ready) {
            send_sample();
        }
        poll_commands();
        cli();
        if (!sample_ready && rx_tail == rx_head) {
            sleep_enable();
            sei(); /* the instruction after SEI runs before any interrupt */
            sleep_cpu();
            sleep_disable();
        }
        sei();
    }
}
