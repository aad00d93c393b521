/* The AVR SHA-256 against FIPS 180-4, in simavr (tests/test_avr_sha256.py).
 *
 * Hashes messages of every length from 0 to 200 bytes and a few longer ones, made by a
 * xorshift32 generator that the test repeats in Python, and prints each full digest as
 * "D <len> <64 hex digits>" on UART0; the test compares them with hashlib. Then the cycles of
 * one block and of a 62-byte message (a signed MANUAL_CONTROL's signature input), timed with
 * Timer1 at clk/1: "C block=<cycles> msg62=<cycles>". Ends with "END" and sleeps with
 * interrupts off, which ends simavr.
 *
 * Built twice by the Makefile: with the assembly block function (the flight firmware's) and
 * with -DRC_SHA256_PORTABLE_C (the C one on the AVR), so the test reports their ratio from the
 * same run. */
#include <avr/interrupt.h>
#include <avr/io.h>
#include <avr/sleep.h>
#include <stdint.h>
#include <stdio.h>

#include "rc_link_sha256.h"

static volatile uint16_t overflows;
ISR(TIMER1_OVF_vect) { overflows++; }

static uint32_t now_cycles(void) {
    const uint8_t sreg = SREG;
    cli();
    const uint16_t lo = TCNT1;
    uint16_t hi = overflows;
    if ((TIFR1 & _BV(TOV1)) && lo < 0x8000u) hi++;
    SREG = sreg;
    return ((uint32_t)hi << 16) | lo;
}

static void put(char c) {
    while (!(UCSR0A & _BV(UDRE0))) {
    }
    UDR0 = c;
}

static void put_str(const char *s) {
    while (*s) put(*s++);
}

static uint32_t rng = 0x2545f491u;
static uint8_t next_byte(void) { /* xorshift32, low byte */
    rng ^= rng << 13;
    rng ^= rng >> 17;
    rng ^= rng << 5;
    return (uint8_t)rng;
}

static uint8_t msg[320];

static void hash(uint16_t n, rc_sha256 *s) {
    uint8_t out6[6];
    rc_sha256_init(s);
    rc_sha256_update(s, msg, n);
    rc_sha256_final48(s, out6);
}

int main(void) {
    UBRR0 = 8; /* 115200 baud at 16 MHz (the value does not matter in simavr) */
    UCSR0B = _BV(TXEN0);
    TCCR1A = 0;
    TCCR1B = _BV(CS10);
    TIMSK1 = _BV(TOIE1);
    sei();
    static const uint16_t LONG[] = {255, 256, 257, 319, 320};
    char line[96];
    rc_sha256 s;
    for (uint16_t k = 0; k < 201u + sizeof LONG / sizeof LONG[0]; ++k) {
        const uint16_t n = k <= 200u ? k : LONG[k - 201u];
        for (uint16_t i = 0; i < n; ++i) msg[i] = next_byte();
        hash(n, &s);
        int at = snprintf(line, sizeof line, "D %u ", n);
        for (uint8_t w = 0; w < 8; ++w) at += snprintf(line + at, sizeof line - (size_t)at, "%08lx", (unsigned long)s.h[w]);
        line[at++] = '\n';
        line[at] = 0;
        put_str(line);
    }
    rc_sha256_init(&s);
    uint32_t t0 = now_cycles();
    rc_sha256_block(&s);
    const uint32_t block = now_cycles() - t0;
    t0 = now_cycles();
    hash(62, &s);
    const uint32_t msg62 = now_cycles() - t0;
    snprintf(line, sizeof line, "C block=%lu msg62=%lu\nEND\n", (unsigned long)block, (unsigned long)msg62);
    put_str(line);
    while (!(UCSR0A & _BV(TXC0))) {
    }
    cli();
    set_sleep_mode(SLEEP_MODE_PWR_DOWN);
    sleep_enable();
    sleep_cpu();
    return 0;
}
