/* The cost of MAVLink signing on the ATmega2560 (docs/signing.md, issue 7), run in simavr:
 * cycles of rc_link's signature check, and of whole armed ticks (rc_link_rx + rc_tick +
 * rc_link_tx) with signing off / on / on with sign_all / on under a flood. `make -C firmware
 * avr-signing-bench` builds and runs it (about a minute); results on UART0. */
#include <avr/interrupt.h>
#include <avr/io.h>
#include <avr/sleep.h>
#include <stdio.h>
#include <string.h>
#include "rc_link_internal.h"
#include "rover_link.h"
#include "signing_vectors.h"

static volatile uint16_t ovf;
ISR(TIMER1_OVF_vect) { ovf++; }
static uint32_t now_cycles(void) {
    uint8_t s = SREG; cli();
    uint16_t lo = TCNT1; uint16_t hi = ovf;
    if ((TIFR1 & _BV(TOV1)) && lo < 0x8000) hi++;
    SREG = s;
    return ((uint32_t)hi << 16) | lo;
}
static void put(char c) { while (!(UCSR0A & _BV(UDRE0))) {} UDR0 = c; }
static void puts_(const char *s) { while (*s) put(*s++); }
static rc_link link, gcs;
static rc_ctx core;
static rc_params p;
static rc_inputs in;
static rc_outputs out;
static uint8_t buf[192];
static uint8_t up[11 * 40];
static uint32_t t_us;
static uint16_t bytes_max; /* the most bytes one tick of the last run was fed */

/* A MANUAL_CONTROL from the ground station, signed with the key (rc_link's own signer). */
static uint16_t our_manual(uint8_t *dst) {
    mavlink_manual_control_t mc;
    memset(&mc, 0, sizeof mc);
    mc.target = 1; mc.x = 400; mc.buttons = SB_MANUAL_BUTTON_ENABLE;
    mavlink_message_t m;
    mavlink_msg_manual_control_encode_status(255, 190, &gcs.tx_status, &m, &mc);
    rc_link_sign_msg(&gcs, &m, t_us);
    return mavlink_msg_to_send_buffer(dst, &m);
}

static uint32_t step_max, steps; /* deferred hashing: the longest step, steps with a block */

/* One tick (rx, rc_tick, tx), timed; with deferred hashing then the idle time's steps, at
 * most 3 (the armed tick leaves ~70 k of the 160 k cycles), each timed apart. */
static uint32_t tick(const uint8_t *data, uint16_t n) {
    uint32_t a = now_cycles();
    rc_link_rx(&link, &core, data, n, t_us);
    in.t_us = t_us;
    rc_tick(&core, &in, &out);
    (void)rc_link_tx(&link, &core, &in, &out, buf, sizeof buf, t_us);
    uint32_t c = now_cycles() - a;
    for (int k = 0; k < 3 && link.signing.defer; ++k) {
        if (!link.signing.job && !link.signing.held.used && !link.signing.tx_pend_len) break;
        uint8_t f[RC_LINK_TX_PEND_LEN];
        const uint32_t b = now_cycles();
        (void)rc_link_signing_step(&link, &core, f, sizeof f, t_us);
        const uint32_t d = now_cycles() - b;
        if (d > step_max) step_max = d;
        steps++;
    }
    t_us += 10000;
    return c;
}

/* The most the NRF24 can bring the rover in one 10 ms tick: 32-byte ACK payloads, one per
 * transaction of an empty PTX packet and its ACK at 250 kbps (protocol/nrf24.py LinkConfig:
 * 171 B; with the rover's own 32-byte packets it is 111 B; UART at 115200 baud, 115 B). */
#define RADIO_MAX_BYTES_PER_TICK 171u

/* scenario: 0 signing off, 1 on, 2 on + sign_all, 3 on + flood of 10 foreign frames/tick (440 B:
 * beyond any radio, the parser's cost), 4 on + foreign frames filling what the radio can carry;
 * 5 and 6: 1 and 4 with deferred hashing (the flight image's: avr/main.c) */
static void run(int scenario, uint32_t *mean, uint32_t *max, uint8_t *mode_end) {
    const int defer = scenario >= 5;
    if (defer) scenario = scenario == 5 ? 1 : 4;
    rc_init(&core, &p);
    rc_link_init(&link, 1, 1);
    rc_link_init(&gcs, 255, 190);
    t_us = 1000000;
    step_max = steps = 0;
    rc_link_signing_set(&gcs, SV_KEY, 0, SV_TS);
    if (scenario) {
        rc_link_signing_set(&link, SV_KEY, 1, 0);
        rc_link_signing_config(&link, 1, scenario == 2);
        rc_link_signing_defer(&link, (uint8_t)defer);
    }
    for (int k = 0; k < 120; ++k) (void)tick(up, 0); /* calibration */
    uint16_t n = our_manual(up);
    (void)tick(up, n);
    mavlink_command_long_t c;
    memset(&c, 0, sizeof c);
    c.target_system = 1; c.target_component = 1; c.command = MAV_CMD_COMPONENT_ARM_DISARM; c.param1 = 1;
    mavlink_message_t m;
    mavlink_msg_command_long_encode_status(255, 190, &gcs.tx_status, &m, &c);
    if (scenario) rc_link_sign_msg(&gcs, &m, t_us);
    n = mavlink_msg_to_send_buffer(up, &m);
    (void)tick(up, n);
    uint32_t sum = 0, mx = 0;
    bytes_max = 0;
    for (int k = 0; k < 200; ++k) { /* 2 s armed */
        n = 0;
        if (scenario == 3) {
            for (int f = 0; f < 10; ++f) { memcpy(up + n, SV_MANUAL_OTHER_KEY, sizeof SV_MANUAL_OTHER_KEY); n += sizeof SV_MANUAL_OTHER_KEY; }
        }
        if (scenario == 4) { /* ours every tick last, the stranger's before it, within the radio's bytes */
            uint8_t ours[64];
            const uint16_t m_ours = our_manual(ours);
            while (n + sizeof SV_MANUAL_OTHER_KEY + m_ours <= RADIO_MAX_BYTES_PER_TICK) { memcpy(up + n, SV_MANUAL_OTHER_KEY, sizeof SV_MANUAL_OTHER_KEY); n += sizeof SV_MANUAL_OTHER_KEY; }
            memcpy(up + n, ours, m_ours); n += m_ours;
        }
        if (scenario == 3 || (scenario != 4 && k % 4 == 0)) n += our_manual(up + n);
        if (!scenario) { /* unsigned uplink: strip the signature by re-packing unsigned */
            n = 0;
            if (k % 4 == 0) {
                mavlink_manual_control_t mc; memset(&mc, 0, sizeof mc);
                mc.target = 1; mc.x = 400; mc.buttons = SB_MANUAL_BUTTON_ENABLE;
                mavlink_msg_manual_control_encode_status(255, 190, &gcs.tx_status, &m, &mc);
                n = mavlink_msg_to_send_buffer(up, &m);
            }
        }
        if (n > bytes_max) bytes_max = n;
        const uint32_t cy = tick(up, n);
        sum += cy;
        if (cy > mx) mx = cy;
    }
    *mean = sum / 200; *max = mx; *mode_end = out.mode;
}

int main(void) {
    UBRR0 = 8; UCSR0B = _BV(TXEN0);
    TCCR1A = 0; TCCR1B = _BV(CS10); TIMSK1 = _BV(TOIE1); sei();
    rc_params_default(&p);
    memset(&in, 0, sizeof in); memset(&out, 0, sizeof out);
    in.accel_pend[2] = (int16_t)p.accel_lsb_per_g;
    in.accel_diff[2] = (int16_t)p.accel_lsb_per_g;
    in.adc_pack_v = 700; in.adc_pack_i = 520; in.adc_fresh = 1;
    rc_init(&core, &p);
    /* one check of a signed MANUAL_CONTROL (ours), one of another key's, one over budget */
    rc_link_init(&link, 1, 1);
    rc_link_signing_set(&link, SV_KEY, 1, 0);
    mavlink_message_t rx, m, m2; mavlink_status_t st, ost; memset(&st, 0, sizeof st);
    for (uint16_t k = 0; k < sizeof SV_MANUAL_OK; ++k) (void)mavlink_frame_char_buffer(&rx, &st, SV_MANUAL_OK[k], &m, &ost);
    for (uint16_t k = 0; k < sizeof SV_MANUAL_OTHER_KEY; ++k) (void)mavlink_frame_char_buffer(&rx, &st, SV_MANUAL_OTHER_KEY[k], &m2, &ost);
    uint32_t a = now_cycles();
    int r0 = rc_link_signing_check(&link, &m, 0);
    uint32_t c_ok = now_cycles() - a;
    a = now_cycles();
    int r1 = rc_link_signing_check(&link, &m2, 10000);
    uint32_t c_bad = now_cycles() - a;
    a = now_cycles();
    int r2 = rc_link_signing_check(&link, &m2, 10000);
    uint32_t c_skip = now_cycles() - a;
    char line[200];
    snprintf(line, sizeof line, "CHECK ok=%d:%lu bad=%d:%lu skipped=%d:%lu\n", r0, (unsigned long)c_ok, r1, (unsigned long)c_bad, r2, (unsigned long)c_skip);
    puts_(line);
    static const char *const NAME[7] = {"off", "on", "on+sign_all", "on+flood10", "on+flood_radio",
                                        "deferred", "deferred+flood_radio"};
    for (int s = 0; s < 7; ++s) {
        uint32_t mean, mx; uint8_t mode;
        run(s, &mean, &mx, &mode);
        snprintf(line, sizeof line, "TICK %s mean=%lu max=%lu mode_end=%u skipped=%lu bytes=%u step_max=%lu steps=%lu\n", NAME[s], (unsigned long)mean, (unsigned long)mx, mode, (unsigned long)rc_link_counter(&link, RC_LINK_SIGN_SKIPPED), bytes_max, (unsigned long)step_max, (unsigned long)steps);
        puts_(line);
    }
    while (!(UCSR0A & _BV(TXC0))) {}
    cli(); /* sleeping with interrupts off ends simavr */
    set_sleep_mode(SLEEP_MODE_PWR_DOWN);
    sleep_enable();
    sleep_cpu();
    return 0;
}
