/* The RC_AVR_BENCH build of the Mega harness (build/avr/rover_core_bench.elf, run in simavr by
 * firmware_tools/run_bench.py; the flight loop is avr/main.c, what both share avr/loop_common.h): the
 * same rings and the same calls, driven BENCH_TICKS ticks back to back by a ground station
 * that lives on the AVR: it packs MAVLink frames with the generated library (HEARTBEAT at 1 Hz,
 * MANUAL_CONTROL at 20 Hz, MAV_CMD_COMPONENT_ARM_DISARM every 0.5 s until acknowledged, then
 * silence from tick 400 on: failsafe) straight into the RX ring, and parses what the transmit
 * ring drains at the UART's bit rate (interrupt-driven, as the flight image's). Sensors follow
 * a synthetic drive (boot calibration, armed control with moving sensors, failsafe). Every
 * rc_link_rx call, rc_tick and rc_link_tx call is timed with Timer1 at clk/1, extended to 32
 * bits by its overflow interrupt; per-mode min/max/sum cycles, byte counts, what the ground
 * station saw, the timer's own read overhead and the stack high-water mark go out on UART0 as
 * one "RCBENCH {...}" line of integers.
 *
 * Time base of both: Timer1 free running at clk/1, 65536 cycles = 4096 us per overflow.
 */
#include "loop_common.h"

/* ---- cost bench ----------------------------------------------------------------------------- */

static rc_params params; /* the synthetic drive and the ground station scale by it */

#ifndef BENCH_TICKS
#define BENCH_TICKS 500u
#endif
#define BENCH_SILENT_FROM 400u /* the ground station stops sending: failsafe */
#define STACK_CANARY 0xC5u

extern uint8_t _end;    /* end of .data/.bss/.noinit: the stack may grow down to here */
extern uint8_t __stack; /* RAMEND */

/* Paint the free RAM before the C runtime starts (.init1: no stack in use yet). Top-level
 * assembler rather than a naked function, which -fstack-usage cannot size. */
__asm__(".pushsection .init1,\"ax\",@progbits\n"
        "    ldi r30, lo8(_end)\n"
        "    ldi r31, hi8(_end)\n"
        "    ldi r24, 0xC5\n" /* STACK_CANARY */
        "    ldi r25, hi8(__stack)\n"
        "    rjmp 2f\n"
        "1:  st Z+, r24\n"
        "2:  cpi r30, lo8(__stack)\n"
        "    cpc r31, r25\n"
        "    brlo 1b\n"
        "    breq 1b\n"
        ".popsection\n");

static uint16_t stack_peak_bytes(void) {
    const uint8_t *p = &_end;
    while (p <= &__stack && *p == STACK_CANARY) ++p;
    return (uint16_t)(&__stack - p + 1);
}

static void uart_init(void) {
    UBRR0 = 0;
    UCSR0A = _BV(U2X0);
    UCSR0B = _BV(TXEN0);
    UCSR0C = _BV(UCSZ01) | _BV(UCSZ00);
}

static void put_c(char c) {
    while (!(UCSR0A & _BV(UDRE0))) {}
    UDR0 = (uint8_t)c;
}

static void put_s(const char *s) {
    while (*s) put_c(*s++);
}

static void put_i32(int32_t v) {
    char buf[11];
    uint8_t n = 0;
    uint32_t u = v < 0 ? (uint32_t)(-(v + 1)) + 1u : (uint32_t)v;
    if (v < 0) put_c('-');
    do {
        buf[n++] = (char)('0' + u % 10u);
        u /= 10u;
    } while (u);
    while (n) put_c(buf[--n]);
}

static void put_key(const char *key, const char *sub) {
    put_s(", \"");
    put_s(key);
    if (sub) {
        put_c('.');
        put_s(sub);
    }
    put_s("\": ");
}

static void put_kv(const char *key, int32_t v) {
    put_key(key, 0);
    put_i32(v);
}

typedef struct {
    uint32_t n, min, max, sum;
} stats;

static void stats_add(stats *s, uint32_t x) {
    if (s->n == 0u || x < s->min) s->min = x;
    if (x > s->max) s->max = x;
    s->sum += x;
    s->n += 1u;
}

static void put_stats(const char *key, const char *sub, const stats *s) {
    put_key(key, sub);
    put_s("{\"n\": ");
    put_i32((int32_t)s->n);
    put_s(", \"min\": ");
    put_i32((int32_t)s->min);
    put_s(", \"max\": ");
    put_i32((int32_t)s->max);
    put_s(", \"sum\": ");
    put_i32((int32_t)s->sum);
    put_c('}');
}

#define N_MODES 4u
static const char *const MODE_NAMES[N_MODES] = {"calibrating", "disarmed", "armed", "failsafe"};

/* What is timed: each per mode (the core's mode at the start of the tick) and over all. */
enum { F_RX, F_TICK, F_TX, F_SUM, N_FN };
static const char *const FN_NAMES[N_FN] = {"rc_link_rx", "rc_tick", "rc_link_tx", "tick_sum"};
static stats timing[N_FN][N_MODES + 1u];
static uint8_t tick_mode;  /* the current tick's mode */
static uint32_t overhead;  /* what reading the clock twice costs: subtracted from every sample */
static uint32_t rx_cycles; /* this tick's rc_link_rx cycles (all its calls) */
static uint32_t tx_cycles; /* this tick's rc_link_tx cycles */
static uint32_t rx_bytes, tx_bytes, tx_max_call;

static void timing_add(uint8_t fn, uint32_t c) {
    stats_add(&timing[fn][tick_mode], c);
    stats_add(&timing[fn][N_MODES], c);
}

static void link_rx(const uint8_t *data, uint8_t n, uint32_t now_us) {
    const uint32_t a = cycles_now(0);
    rc_link_rx(&radio, &core, data, n, now_us);
    const uint32_t c = cycles_now(0) - a - overhead;
    timing_add(F_RX, c);
    rx_cycles += c;
    rx_bytes += n;
}

static uint16_t link_tx(uint8_t *buf, uint16_t cap, uint32_t now_us) {
    const uint32_t a = cycles_now(0);
    const uint16_t n = rc_link_tx(&radio, &core, &in, &out, buf, cap, now_us);
    tx_cycles = cycles_now(0) - a - overhead;
    timing_add(F_TX, tx_cycles);
    tx_bytes += n;
    if (n > tx_max_call) tx_max_call = n;
    return n;
}

/* ---- the ground station, on the AVR: the generated library with its own status ----------- */

#define GCS_SYSTEM_ID 255u  /* QGroundControl's defaults, as the SIL's scripted operator */
#define GCS_COMPONENT_ID 190u
#define MANUAL_FULL_SCALE 1000.0f
#define MANUAL_SPEED_MPS 2.5f  /* the dialect: MANUAL_CONTROL.x = +-1000 is +-2.5 m/s */
#define ARM_RETRY_TICKS 50u    /* 0.5 s */

static mavlink_status_t gcs_tx_status;           /* its sequence numbers */
static mavlink_message_t gcs_msg;                /* the frame being packed */
static uint8_t gcs_frame[MAVLINK_MAX_PACKET_LEN];
static mavlink_message_t gcs_rx_msg, gcs_rx_frame; /* its parser */
static mavlink_status_t gcs_rx_status, gcs_rx_frame_status;

/* Message ids the ground station counts, in the order of the report's "down" array. */
static const uint32_t DOWN_IDS[] = {
    MAVLINK_MSG_ID_HEARTBEAT,       MAVLINK_MSG_ID_SYS_STATUS,
    MAVLINK_MSG_ID_BATTERY_STATUS,  MAVLINK_MSG_ID_ATTITUDE,
    MAVLINK_MSG_ID_SB_IMU_PENDULUM, MAVLINK_MSG_ID_SB_IMU_DIFFERENTIAL,
    MAVLINK_MSG_ID_SB_ENCODERS,     MAVLINK_MSG_ID_SB_MOTORS,
    MAVLINK_MSG_ID_SB_PENDULUM,     MAVLINK_MSG_ID_SB_CONTROL,
    MAVLINK_MSG_ID_COMMAND_ACK,     MAVLINK_MSG_ID_PARAM_VALUE,
};
#define N_DOWN (sizeof DOWN_IDS / sizeof DOWN_IDS[0])

static struct {
    uint16_t up_heartbeat, up_manual, up_arm; /* frames sent */
    uint16_t down[N_DOWN + 1u];               /* frames received by DOWN_IDS, then others */
    uint16_t down_bad;                        /* CRC failures */
    uint16_t ack_accepted, ack_rejected_temp, ack_other;
    int16_t armed_ack_tick;                   /* tick whose telemetry carried the accepting ack */
    int16_t armed_report_tick;                /* first HEARTBEAT/SB_MOTORS saying armed */
    uint8_t modes_reported;                   /* SB_FIRMWARE_MODE bits seen in telemetry */
    uint8_t armed_flag_seen;                  /* a HEARTBEAT with MAV_MODE_FLAG_SAFETY_ARMED */
    uint16_t next_arm_tick;
    uint32_t wire_bytes;                      /* bytes the modelled UART took off the TX ring */
    uint8_t tx_ring_peak;                     /* most bytes waiting in the TX ring */
} gcs;

/* A packed frame reaches the rover's RX ring as the UART1 interrupt would put it there. */
static void gcs_send(void) {
    const uint16_t n = mavlink_msg_to_send_buffer(gcs_frame, &gcs_msg);
    for (uint16_t k = 0; k < n; ++k) rx_push(gcs_frame[k]);
}

/* The operator: a speed ramp to 1 m/s from 1 s and a lateral weave from 2 s, as MANUAL_CONTROL
 * at 20 Hz with the dead-man held; HEARTBEAT at 1 Hz; arm every 0.5 s until acknowledged
 * (refused while the rover calibrates); silence from BENCH_SILENT_FROM on. */
static void gcs_uplink(uint16_t k) {
    if (k >= BENCH_SILENT_FROM) return;
    if (k % 100u == 0u) {
        mavlink_msg_heartbeat_pack_status(GCS_SYSTEM_ID, GCS_COMPONENT_ID, &gcs_tx_status,
                                          &gcs_msg, MAV_TYPE_GCS, MAV_AUTOPILOT_INVALID, 0, 0,
                                          MAV_STATE_ACTIVE);
        gcs_send();
        gcs.up_heartbeat++;
    }
    if (gcs.armed_ack_tick < 0 && k >= gcs.next_arm_tick) {
        gcs.next_arm_tick = (uint16_t)(k + ARM_RETRY_TICKS);
        mavlink_command_long_t c;
        memset(&c, 0, sizeof c);
        c.target_system = ROVER_SYSTEM_ID;
        c.target_component = ROVER_COMPONENT_ID;
        c.command = MAV_CMD_COMPONENT_ARM_DISARM;
        c.param1 = 1.0f;
        mavlink_msg_command_long_encode_status(GCS_SYSTEM_ID, GCS_COMPONENT_ID, &gcs_tx_status,
                                               &gcs_msg, &c);
        gcs_send();
        gcs.up_arm++;
    }
    if (k % 5u == 0u) {
        const float t = (float)k * params.tick_s;
        const float speed = t < 1.0f ? 0.0f : (t - 1.0f < 1.0f ? t - 1.0f : 1.0f);
        const float lateral = t < 2.0f ? 0.0f : 0.2f * sinf(0.8f * t);
        const int16_t x = (int16_t)lrintf(speed / MANUAL_SPEED_MPS * MANUAL_FULL_SCALE);
        const int16_t y = (int16_t)lrintf(lateral / params.lateral_max_rad * MANUAL_FULL_SCALE);
        mavlink_msg_manual_control_pack_status(GCS_SYSTEM_ID, GCS_COMPONENT_ID, &gcs_tx_status,
                                               &gcs_msg, ROVER_SYSTEM_ID, x, y, 0, 0,
                                               SB_MANUAL_BUTTON_ENABLE, 0, 0, 0, 0, 0, 0, 0, 0,
                                               0, 0);
        gcs_send();
        gcs.up_manual++;
    }
}

static void gcs_mode_reported(uint32_t mode, uint16_t k) {
    if (mode >= N_MODES) return;
    gcs.modes_reported |= (uint8_t)(1u << mode);
    if (mode == RC_MODE_ARMED && gcs.armed_report_tick < 0) gcs.armed_report_tick = (int16_t)k;
}

static void gcs_on_frame(const mavlink_message_t *m, uint16_t k) {
    uint8_t i = 0;
    while (i < N_DOWN && DOWN_IDS[i] != m->msgid) ++i;
    gcs.down[i]++;
    switch (m->msgid) {
    case MAVLINK_MSG_ID_HEARTBEAT:
        gcs_mode_reported(mavlink_msg_heartbeat_get_custom_mode(m), k);
        if (mavlink_msg_heartbeat_get_base_mode(m) & MAV_MODE_FLAG_SAFETY_ARMED) {
            gcs.armed_flag_seen = 1;
        }
        break;
    case MAVLINK_MSG_ID_SB_MOTORS:
        gcs_mode_reported(mavlink_msg_sb_motors_get_mode(m), k);
        break;
    case MAVLINK_MSG_ID_COMMAND_ACK:
        if (mavlink_msg_command_ack_get_command(m) != MAV_CMD_COMPONENT_ARM_DISARM ||
            mavlink_msg_command_ack_get_target_system(m) != GCS_SYSTEM_ID) {
            gcs.ack_other++;
        } else if (mavlink_msg_command_ack_get_result(m) == MAV_RESULT_ACCEPTED) {
            gcs.ack_accepted++;
            if (gcs.armed_ack_tick < 0) gcs.armed_ack_tick = (int16_t)k;
        } else if (mavlink_msg_command_ack_get_result(m) == MAV_RESULT_TEMPORARILY_REJECTED) {
            gcs.ack_rejected_temp++;
        } else {
            gcs.ack_other++;
        }
        break;
    default:
        break;
    }
}

/* The downlink: the flight image's UART sends on its UDRE interrupt, during the tick's work as
 * well as the wait: one byte per 10 bit times over the whole 10 ms period (busy_cycles, the
 * tick's work, no longer holds it back). */
#define CYCLES_PER_BYTE ((uint32_t)(F_CPU * 10UL / RADIO_BAUD_ACTUAL))

static void gcs_downlink(uint32_t busy_cycles, uint16_t k) {
    static uint32_t credit;
    (void)busy_cycles;
    credit += (uint32_t)(params.tick_s * (float)F_CPU + 0.5f);
    while (tx_tail != tx_head && credit >= CYCLES_PER_BYTE) {
        credit -= CYCLES_PER_BYTE;
        gcs.wire_bytes++;
        const uint8_t r = mavlink_frame_char_buffer(&gcs_rx_msg, &gcs_rx_status, tx_ring[tx_tail++],
                                                    &gcs_rx_frame, &gcs_rx_frame_status);
        if (r == MAVLINK_FRAMING_OK) {
            gcs_on_frame(&gcs_rx_frame, k);
        } else if (r == MAVLINK_FRAMING_BAD_CRC || r == MAVLINK_FRAMING_BAD_SIGNATURE) {
            gcs.down_bad++;
        }
    }
    if (tx_tail == tx_head) credit = 0; /* an idle line saves no time for later */
}

/* ---- synthetic sensors ---------------------------------------------------------------------- */

/* xorshift16: sensor noise */
static uint16_t noise_state = 0xACE1u;
static int16_t noise(uint8_t amplitude) {
    noise_state ^= (uint16_t)(noise_state << 7);
    noise_state ^= (uint16_t)(noise_state >> 9);
    noise_state ^= (uint16_t)(noise_state << 8);
    return (int16_t)((int16_t)(noise_state % (2u * amplitude + 1u)) - (int16_t)amplitude);
}

#define BENCH_PI 3.14159265f

/* A synthetic drive: at rest during calibration, then a pendulum swinging about a forward lean
 * that follows the speed, the shell rolling up to 1 m/s and a slow lateral weave. */
static void bench_inputs(uint16_t k, rc_inputs *s, int32_t *enc_f, int32_t *enc_l) {
    const float t = (float)k * params.tick_s;
    const float lsb_per_rad_s = params.gyro_lsb_per_dps * (180.0f / BENCH_PI);
    const float moving = k < 110u ? 0.0f : 1.0f;
    const float v = moving * (t - 1.1f < 1.0f ? t - 1.1f : 1.0f); /* m/s */
    const float w = 2.0f * BENCH_PI * 0.7f;
    const float th = moving * (0.08f * v + 0.05f * sinf(w * t));   /* forward angle, rad */
    const float th_rate = moving * 0.05f * w * cosf(w * t);
    const float q_l = moving * 0.15f * sinf(0.5f * t);             /* lateral joint, rad */

    s->t_us = (uint32_t)k * 10000u + (uint32_t)(noise(30) + 30); /* sampling jitter */
    s->gyro_diff[0] = (int16_t)(12 + noise(4));
    s->gyro_diff[1] = (int16_t)(-33 - (int16_t)(th_rate * lsb_per_rad_s) + noise(4));
    s->gyro_diff[2] = (int16_t)(9 + noise(4));
    s->accel_diff[0] = (int16_t)(params.accel_lsb_per_g * sinf(th) + noise(40));
    s->accel_diff[1] = (int16_t)(25 + noise(40));
    s->accel_diff[2] = (int16_t)(params.accel_lsb_per_g * cosf(th) + noise(40));
    for (uint8_t i = 0; i < 3u; ++i) {
        s->gyro_pend[i] = (int16_t)(s->gyro_diff[i] + noise(6));
        s->accel_pend[i] = (int16_t)(s->accel_diff[i] + noise(80));
    }
    /* joint rate = v / R, as counts: counts_per_turn * gear / (2 pi) per rad */
    const float counts_per_rad = params.counts_per_turn * params.gear_ratio / (2.0f * BENCH_PI);
    *enc_f += (int32_t)(v / params.shell_radius_m * params.tick_s * counts_per_rad);
    *enc_l = (int32_t)(q_l * counts_per_rad);
    s->encoder[0] = *enc_f + *enc_l;
    s->encoder[1] = *enc_f - *enc_l;
    /* pack: sagging with the last tick's current demand */
    const float amps = 0.8f + 0.5f * (out.current_a[0] < 0 ? -out.current_a[0] : out.current_a[0]) +
                       0.5f * (out.current_a[1] < 0 ? -out.current_a[1] : out.current_a[1]);
    const float v_code = (28.0f - 0.05f * amps) * params.pack_divider / params.adc_v_per_code;
    const float i_code =
        (params.current_zero_v + params.current_v_per_a * amps) / params.adc_v_per_code;
    s->adc_pack_v = (uint16_t)(v_code + (float)noise(2));
    s->adc_pack_i = (uint16_t)(i_code + (float)noise(2));
    s->adc_fresh = (uint8_t)(k % 2u == 0u);
}

int main(void) {
    uart_init();
    rc_params_default(&params);
    const int init_rc = rc_init(&core, &params);
    rc_link_init(&radio, ROVER_SYSTEM_ID, ROVER_COMPONENT_ID);
    timebase_init();
    sei();

    overhead = 0xFFFFFFFFu;
    for (uint8_t i = 0; i < 16u; ++i) {
        const uint32_t a = cycles_now(0);
        const uint32_t b = cycles_now(0);
        if (b - a < overhead) overhead = b - a;
    }

    gcs.armed_ack_tick = gcs.armed_report_tick = -1;
    int32_t enc_f = 0, enc_l = 0;
    uint8_t modes_seen = 0;
    for (uint16_t k = 0; k < BENCH_TICKS && init_rc == 0; ++k) {
        bench_inputs(k, &in, &enc_f, &enc_l);
        gcs_uplink(k);
        tick_mode = core.mode < N_MODES ? core.mode : 0u;
        rx_cycles = 0;
        radio_rx(in.t_us);
        const uint32_t a = cycles_now(0);
        rc_tick(&core, &in, &out);
        const uint32_t tick_cycles = cycles_now(0) - a - overhead;
        timing_add(F_TICK, tick_cycles);
        radio_tx(in.t_us);
        const uint32_t busy = rx_cycles + tick_cycles + tx_cycles;
        timing_add(F_SUM, busy);
        if (tx_used() > gcs.tx_ring_peak) gcs.tx_ring_peak = tx_used();
        gcs_downlink(busy, k);
        modes_seen |= (uint8_t)(1u << out.mode);
    }

    /* Timer check: a busy loop of known length (4 cycles per iteration) */
    const uint32_t a = cycles_now(0);
    __asm__ __volatile__("    ldi r24, 0xFF\n"
                         "    ldi r25, 0xFF\n"
                         "1:  sbiw r24, 1\n"
                         "    brne 1b\n" ::: "r24", "r25");
    const uint32_t busy = cycles_now(0) - a - overhead;

    put_s("RCBENCH {\"f_cpu_hz\": ");
    put_i32((int32_t)(F_CPU));
    put_kv("tick_us", (int32_t)(params.tick_s * 1e6f + 0.5f));
    put_kv("ticks", BENCH_TICKS);
    put_kv("rc_init", init_rc);
    put_kv("timer_overhead_cycles", (int32_t)overhead);
    put_kv("busy_loop_cycles", (int32_t)busy);
    put_kv("busy_loop_expected", 2L + 4L * 65535L - 1L);
    put_kv("sizeof_rc_ctx", (int32_t)rc_sizeof(0));
    put_kv("sizeof_rc_link", (int32_t)rc_link_sizeof());
    put_kv("stack_peak_bytes", stack_peak_bytes());
    put_kv("modes_seen", modes_seen);
    put_kv("final_mode", out.mode);
    put_kv("final_current_ma_1", (int32_t)(out.current_a[0] * 1000.0f));
    put_kv("final_current_ma_2", (int32_t)(out.current_a[1] * 1000.0f));
    put_kv("final_speed_mmps", (int32_t)(out.speed_mps * 1000.0f));
    for (uint8_t f = 0; f < N_FN; ++f) {
        put_stats(FN_NAMES[f], 0, &timing[f][N_MODES]);
        for (uint8_t m = 0; m < N_MODES; ++m) put_stats(FN_NAMES[f], MODE_NAMES[m], &timing[f][m]);
    }
    put_kv("radio_baud", (int32_t)RADIO_BAUD_ACTUAL);
    put_kv("tx_chunk", TX_CHUNK);
    put_kv("rx_bytes", (int32_t)rx_bytes);
    put_kv("rx_lost", rx_lost);
    put_kv("tx_bytes", (int32_t)tx_bytes);
    put_kv("tx_max_call", (int32_t)tx_max_call);
    put_kv("tx_deferred", (int32_t)radio.tx_deferred);
    put_kv("tx_ring_peak", gcs.tx_ring_peak);
    put_kv("wire_bytes", (int32_t)gcs.wire_bytes);
    put_kv("rover_frames_ok", (int32_t)radio.frames_ok);
    put_kv("rover_frames_bad", (int32_t)radio.frames_bad);
    put_kv("rover_frames_ignored", (int32_t)radio.frames_ignored);
    put_kv("up_heartbeat", gcs.up_heartbeat);
    put_kv("up_manual", gcs.up_manual);
    put_kv("up_arm", gcs.up_arm);
    put_key("down", 0);
    for (uint8_t i = 0; i <= N_DOWN; ++i) {
        put_s(i ? ", " : "[");
        put_i32(gcs.down[i]);
    }
    put_c(']');
    put_kv("down_bad", gcs.down_bad);
    put_kv("ack_accepted", gcs.ack_accepted);
    put_kv("ack_temporarily_rejected", gcs.ack_rejected_temp);
    put_kv("ack_other", gcs.ack_other);
    put_kv("armed_ack_tick", gcs.armed_ack_tick);
    put_kv("armed_report_tick", gcs.armed_report_tick);
    put_kv("modes_reported", gcs.modes_reported);
    put_kv("armed_flag_seen", gcs.armed_flag_seen);
    put_s("}\n");
    while (!(UCSR0A & _BV(TXC0))) {}
    cli();
    SMCR = _BV(SE); /* sleep with interrupts off: simavr ends the run here */
    __asm__ __volatile__("sleep");
    for (;;) {}
}

