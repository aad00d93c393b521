/* The core's MAVLink side (see include/rover_link.h): commands in, telemetry out. */
#include <math.h>
#include <stddef.h>
#include <string.h>

#include "rc_internal.h"
#include "rc_link_framer.h"
#include "rc_link_sha256.h"
#include "rover_link.h"

/* The parameter table lives in flash on the AVR (68 entries of 18 B would take 1.2 kB of the
 * Mega's 8 kB RAM); every read goes through param_at. */
#ifdef __AVR__
#include <avr/pgmspace.h>
#define RC_PARAM_FLASH PROGMEM
#define rc_param_copy(dst, src, n) memcpy_P(dst, src, n)
#else
#define RC_PARAM_FLASH
#define rc_param_copy(dst, src, n) memcpy(dst, src, n)
#endif

enum { RC_JOB_NONE = 0, RC_JOB_CHECK = 1, RC_JOB_SIGN = 2 }; /* rc_link_signing.job */

#define MANUAL_FULL_SCALE 1000.0f
#define MANUAL_SPEED_MPS 2.5f /* MANUAL_CONTROL.x = +-1000 means +-2.5 m/s (the dialect) */

/* The rc_params table under MAVLink names (param_id is char[16]). */
typedef struct {
    char name[16];
    uint8_t index;    /* float index into rc_params */
    uint8_t writable; /* 0: fixed by the hardware or the platform's loop; PARAM_SET refused */
} param_entry;

/* Read-only (R): the control period (the platform's timer sets it), the geometry, the drive
 * chain and the sensor scalings (the hardware's), the current limit (the ESCON's output
 * scaling is set from it at boot). The steering mode changes what the stick means: it is
 * taken only while the motors are off (calibrating or disarmed). Everything else is a tuning knob. */
#define P(n, field) {n, (uint8_t)(offsetof(rc_params, field) / sizeof(float)), 1}
#define R(n, field) {n, (uint8_t)(offsetof(rc_params, field) / sizeof(float)), 0}
static const param_entry PARAMS[] RC_PARAM_FLASH = {
    R("TICK_S", tick_s), P("CALIB_S", calibration_s), P("FS_TIMEOUT_S", failsafe_timeout_s),
    P("STILL_SPD", still_speed_mps), P("STILL_S", still_time_s),
    R("SHELL_R", shell_radius_m), R("GEAR_RATIO", gear_ratio), R("ENC_CPT", counts_per_turn),
    R("TRQ_PER_A", torque_per_amp), P("PEND_W_NM", pendulum_weight_nm),
    P("LAT_W_NM", lateral_weight_nm), R("CURR_LIM_A", current_limit_a),
    R("GYR_LSB_DPS", gyro_lsb_per_dps), R("ACC_LSB_G", accel_lsb_per_g),
    R("ADC_V_CODE", adc_v_per_code), R("PACK_DIV", pack_divider),
    R("CURR_V_A", current_v_per_a), R("CURR_ZERO_V", current_zero_v),
    P("TILT_TAU", tilt_tau_s), P("RATE_TAU", rate_tau_s), P("ACC_TAU", accel_tau_s),
    P("ACC_LPF_TAU", accel_lpf_tau_s), P("ACC_GATE_G", accel_gate_g),
    P("SPD_MAX", speed_max_mps), P("LAT_MAX", lateral_max_rad), P("ACC_MAX", accel_max_mps2),
    P("JERK_TAU", jerk_tau_s), P("LAT_RATE_MAX", lateral_rate_max),
    P("SPD_KP", speed_kp), P("SPD_KI", speed_ki), P("SPD_KD", speed_kd),
    P("SPD_ERR_SC", speed_err_scale), P("SPD_DERR_SC", speed_derr_scale),
    P("SPD_ACC_FF", accel_ff_rad_per_mps2), P("FWD_CMD_MAX", forward_cmd_max_rad),
    P("SPD_I_MAX", speed_i_max_rad),
    P("FWD_KP", fwd_kp), P("FWD_KD", fwd_kd), P("FWD_KV", fwd_kv),
    P("LAT_KW1", lat_kw1), P("LAT_KI", lat_ki), P("LAT_KW2", lat_kw2), P("LAT_KW3", lat_kw3),
    P("LAT_KR", lat_kr), P("LAT_KRI", lat_kri), P("LAT_I_MAX", lat_i_max_nm),
    P("PACK_LOW_V", pack_low_v), P("PACK_LOW_S", pack_low_s),
    P("CAL_GYR_TOL", calib_gyro_tol_dps), P("CAL_ACC_TOL", calib_accel_tol_g),
    P("CAL_JNT_TOL", calib_joint_tol_rad),
    P("HOLD_KP", hold_kp), P("HOLD_KD", hold_kd), P("HOLD_KI", hold_ki),
    P("ACC_OFF_X", accel_off_x), P("ACC_OFF_Y", accel_off_y), P("ACC_OFF_Z", accel_off_z),
    P("ACC_SCL_X", accel_scl_x), P("ACC_SCL_Y", accel_scl_y), P("ACC_SCL_Z", accel_scl_z),
    P("STEER_MODE", steer_mode), P("YAW_RATE_MAX", yaw_rate_max_rad_s),
    P("YAW_CURV", yaw_curv_per_rad), P("YAW_STIFF_V", yaw_stiff_speed_mps),
    P("HEAD_KP", head_kp), P("HEAD_KI", head_ki), P("HEAD_I_MAX", head_i_max_rad),
    P("YAW_RATE_KI", yaw_rate_ki), P("YAW_TAU", yaw_tau_s), P("SLOPE_LEAN_FF", slope_lean_ff),
    P("YAW_MIN_SPD", yaw_min_speed_mps), P("STEER_LAT_RATE", steer_lat_rate_max),
    P("BRK_DECEL", brake_decel_mps2), P("BRK_JERK_TAU", brake_jerk_tau_s),
    R("BRK_CURR_A", brake_current_a), P("BRK_PEAK_S", brake_peak_s), P("LAT_KV", lat_kv),
    P("REST_LEAN_MAX", rest_lean_max_rad),
};
#undef P
#undef R
#define PARAM_COUNT ((uint16_t)(sizeof PARAMS / sizeof PARAMS[0]))

uint16_t rc_link_param_count(void) { return PARAM_COUNT; }

static param_entry param_at(uint16_t i) {
    param_entry e;
    rc_param_copy(&e, &PARAMS[i], sizeof e);
    return e;
}

static float *param_slot(rc_params *p, uint16_t i) {
    return (float *)(void *)p + param_at(i).index;
}

int rc_link_param_get(const rc_ctx *core, uint16_t i, char name[16], float *value) {
    if (i >= PARAM_COUNT) return 0;
    const param_entry e = param_at(i);
    memcpy(name, e.name, 16);
    *value = ((const float *)(const void *)&core->p)[e.index];
    return 1;
}

static int param_find(const char id[16]) {
    for (uint16_t i = 0; i < PARAM_COUNT; ++i) {
        if (strncmp(param_at(i).name, id, 16) == 0) return (int)i;
    }
    return -1;
}

uint32_t rc_link_sizeof(void) { return (uint32_t)sizeof(rc_link); }

/* --- MAVLink v2 signing (docs/signing.md) ---------------------------------------------------- */

/* Move our timestamp on with the clock: one unit per 10 us elapsed since the last call. */
static void sign_clock(rc_link_signing *s, uint32_t now_us) {
    if (!s->clock_set) {
        s->clock_set = 1;
        s->clock_us = now_us;
        return;
    }
    const uint32_t units = (uint32_t)(now_us - s->clock_us) / 10u;
    s->timestamp += units;
    s->clock_us += units * 10u;
}

/* First 6 bytes of SHA-256(key + header (10 bytes from the STX) + payload + CRC + link id +
 * timestamp): the signature of the MAVLink v2 signing spec. */
static void signature_of(const rc_link_signing *s, const mavlink_message_t *m, uint8_t out[6]) {
    rc_sha256 ctx;
    rc_sha256_init(&ctx);
    rc_sha256_update(&ctx, s->key, RC_LINK_KEY_LEN);
    rc_sha256_update(&ctx, &m->magic, MAVLINK_NUM_HEADER_BYTES);
    rc_sha256_update(&ctx, _MAV_PAYLOAD(m), m->len);
    rc_sha256_update(&ctx, m->ck, 2);
    rc_sha256_update(&ctx, m->signature, 7);
    rc_sha256_final48(&ctx, out);
}

static uint64_t sig_timestamp(const uint8_t *p) {
    uint64_t t = 0;
    for (int k = 5; k >= 0; --k) t = (t << 8) | p[k];
    return t;
}

void rc_link_signing_set(rc_link *link, const uint8_t key[RC_LINK_KEY_LEN], uint8_t link_id,
                         uint64_t timestamp) {
    rc_link_signing *s = &link->signing;
    memset(s, 0, sizeof *s);
    memcpy(s->key, key, RC_LINK_KEY_LEN);
    s->link_id = link_id;
    s->timestamp = timestamp;
    s->enabled = 1;
    s->checks_per_tick = 1; /* the ground's uplink is one frame per 4 ticks (docs/signing.md) */
}

void rc_link_signing_config(rc_link *link, uint8_t checks_per_tick, uint8_t sign_all) {
    link->signing.checks_per_tick = checks_per_tick;
    link->signing.sign_all = sign_all ? 1u : 0u;
}

void rc_link_signing_off(rc_link *link) { memset(&link->signing, 0, sizeof link->signing); }

uint64_t rc_link_signing_timestamp(rc_link *link, uint32_t now_us) {
    sign_clock(&link->signing, now_us);
    return link->signing.timestamp;
}

static int accept_signed(rc_link_signing *s, const mavlink_message_t *m, uint32_t now_us);

int rc_link_signing_check(rc_link *link, const mavlink_message_t *m, uint32_t now_us) {
    rc_link_signing *s = &link->signing;
    if (!s->enabled) return RC_SIGN_OK;
    if (!(m->incompat_flags & MAVLINK_IFLAG_SIGNED)) return RC_SIGN_UNSIGNED;
    if (s->defer) return RC_SIGN_SKIPPED; /* held for rc_link_signing_step */
    /* The budget: a check is two SHA-256 blocks (~3.2 ms on the Mega), so a flood must not make
     * a tick miss its deadline. Our own frames may be crowded out too; the command timer then
     * runs out and the core's failsafe stops the rover (docs/signing.md). */
    if (s->check_tick_us != now_us) {
        s->check_tick_us = now_us;
        s->checks_used = 0;
    }
    if (s->checks_per_tick && s->checks_used >= s->checks_per_tick) return RC_SIGN_SKIPPED;
    if (s->checks_used < 255u) s->checks_used++;
    uint8_t sig[6];
    signature_of(s, m, sig);
    /* the whole comparison, not memcmp's early exit: no timing hint about the first bytes */
    uint8_t diff = 0;
    for (int k = 0; k < 6; ++k) diff |= (uint8_t)(sig[k] ^ m->signature[7 + k]);
    if (diff) return RC_SIGN_BAD;
    return accept_signed(s, m, now_us);
}

/* The timestamp rules for a frame whose signature is good: RC_SIGN_OK (and its stream's
 * timestamp recorded) or RC_SIGN_REPLAY. Only a frame made with our key gets this far, so a
 * stranger can neither fill the table nor push a stream's timestamp. */
static int accept_signed(rc_link_signing *s, const mavlink_message_t *m, uint32_t now_us) {
    sign_clock(s, now_us);
    const uint64_t t = sig_timestamp(&m->signature[1]);
    const uint8_t link_id = m->signature[0];
    rc_link_sign_stream *free_slot = NULL, *st = NULL;
    for (int k = 0; k < RC_LINK_SIGN_STREAMS; ++k) {
        rc_link_sign_stream *e = &s->stream[k];
        if (!e->used) {
            if (!free_slot) free_slot = e;
        } else if (e->sysid == m->sysid && e->compid == m->compid && e->link_id == link_id) {
            st = e;
        }
    }
    if (st) {
        if (t <= st->timestamp) return RC_SIGN_REPLAY;
    } else {
        if (!free_slot || t + RC_LINK_SIGN_NEW_STREAM_LIMIT < s->timestamp) return RC_SIGN_REPLAY;
        st = free_slot;
        st->used = 1;
        st->sysid = m->sysid;
        st->compid = m->compid;
        st->link_id = link_id;
    }
    st->timestamp = t;
    if (t > s->timestamp) s->timestamp = t; /* ours never falls behind a trusted sender's */
    return RC_SIGN_OK;
}

/* m made ready to sign: the signed flag, the CRC over the new header, our link id and next
 * timestamp in its signature block (the 6 signature bytes left to make). */
static void sign_prepare(rc_link_signing *s, mavlink_message_t *m, uint32_t now_us) {
    sign_clock(s, now_us);
    m->incompat_flags |= MAVLINK_IFLAG_SIGNED;
    uint16_t crc = crc_calculate(&m->len, MAVLINK_NUM_HEADER_BYTES - 1u);
    crc_accumulate_buffer(&crc, _MAV_PAYLOAD(m), m->len);
    crc_accumulate(mavlink_get_crc_extra(m), &crc);
    m->checksum = crc;
    m->ck[0] = (uint8_t)(crc & 0xFFu);
    m->ck[1] = (uint8_t)(crc >> 8);
    m->signature[0] = s->link_id;
    for (int k = 0; k < 6; ++k) m->signature[1 + k] = (uint8_t)(s->timestamp >> (8 * k));
    s->timestamp++; /* a fresh timestamp for every frame, as the spec asks */
}

void rc_link_sign_msg(rc_link *link, mavlink_message_t *m, uint32_t now_us) {
    sign_prepare(&link->signing, m, now_us);
    signature_of(&link->signing, m, &m->signature[7]);
}

void rc_link_sign_defer(rc_link *link, mavlink_message_t *m, uint32_t now_us) {
    rc_link_signing *s = &link->signing;
    sign_prepare(s, m, now_us);
    memset(&m->signature[7], 0, 6);
    s->tx_pend_len = (uint8_t)mavlink_msg_to_send_buffer(s->tx_pend, m);
}

uint32_t rc_link_counter(const rc_link *link, int which) {
    switch (which) {
    case RC_LINK_FRAMES_OK: return link->frames_ok;
    case RC_LINK_FRAMES_BAD: return link->frames_bad;
    case RC_LINK_FRAMES_IGNORED: return link->frames_ignored;
    case RC_LINK_SIGN_UNSIGNED: return link->sign_unsigned;
    case RC_LINK_SIGN_BAD: return link->sign_bad;
    case RC_LINK_SIGN_REPLAY: return link->sign_replay;
    case RC_LINK_SIGN_SKIPPED: return link->sign_skipped;
    default: return 0;
    }
}

void rc_link_init(rc_link *link, uint8_t system_id, uint8_t component_id) {
    memset(link, 0, sizeof *link);
    link->system_id = system_id;
    link->component_id = component_id;
    link->param_next = 0xFF;
    link->param_single = -1;
}

/* Deliver the references and the arm state to the core's command logic. */
static int send_command(rc_link *link, rc_ctx *core, uint32_t now_us) {
    rc_command c;
    memset(&c, 0, sizeof c);
    c.speed_mps = link->speed_ref;
    c.steer = link->steer_ref;
    c.arm = link->arm_requested;
    c.kill = link->kill_requested;
    link->kill_requested = 0;
    return rc_command_set(core, &c, now_us);
}

static void on_manual_control(rc_link *link, rc_ctx *core, const mavlink_message_t *m,
                              uint32_t now_us) {
    mavlink_manual_control_t mc;
    mavlink_msg_manual_control_decode(m, &mc);
    if (mc.target != 0 && mc.target != link->system_id) {
        link->frames_ignored++;
        return;
    }
    const int enabled = (mc.buttons & SB_MANUAL_BUTTON_ENABLE) != 0;
    const float x = rc_clampf((float)mc.x, -MANUAL_FULL_SCALE, MANUAL_FULL_SCALE);
    const float y = rc_clampf((float)mc.y, -MANUAL_FULL_SCALE, MANUAL_FULL_SCALE);
    link->speed_ref = enabled ? x * (MANUAL_SPEED_MPS / MANUAL_FULL_SCALE) : 0.0f;
    /* y = +-1000 is the steering full scale: the yaw-rate limit, or the lateral angle limit */
    link->steer_ref = enabled ? y * (rc_steer_full_scale(&core->p) / MANUAL_FULL_SCALE) : 0.0f;
    link->have_manual = 1;
    (void)send_command(link, core, now_us);
}

static void on_command_long(rc_link *link, rc_ctx *core, const mavlink_message_t *m,
                            uint32_t now_us) {
    mavlink_command_long_t cmd;
    mavlink_msg_command_long_decode(m, &cmd);
    if (cmd.target_system != link->system_id) {
        link->frames_ignored++;
        return;
    }
    link->ack_pending = 1;
    link->ack_command = cmd.command;
    link->ack_target_system = m->sysid;
    link->ack_target_component = m->compid;
    if (cmd.command != MAV_CMD_COMPONENT_ARM_DISARM) {
        link->ack_result = MAV_RESULT_UNSUPPORTED;
        return;
    }
    const int arm = cmd.param1 > 0.5f;
    /* a disarm brakes to a stop first; the forced disarm (param2 = 21196, as ArduPilot and
     * QGroundControl's emergency stop send it) cuts the motors at once */
    link->kill_requested = (uint8_t)(!arm && cmd.param2 > 21195.5f && cmd.param2 < 21196.5f);
    if (arm && core->mode == RC_MODE_CALIBRATING) {
        link->ack_result = MAV_RESULT_TEMPORARILY_REJECTED;
        return;
    }
    link->arm_requested = (uint8_t)arm;
    if (arm) {
        /* An arm command is a fresh request in itself. The latch only stops the MANUAL_CONTROL
         * stream (whose arm level stays 1) from re-arming a rover that failsafe disarmed. */
        core->arm_latch = 0;
    } else {
        link->speed_ref = link->steer_ref = 0.0f;
    }
    const int status = send_command(link, core, now_us);
    const int stopping = core->mode == RC_MODE_FAILSAFE || core->mode == RC_MODE_DISARMED;
    const int ok = status == RC_CMD_OK && (arm ? core->mode == RC_MODE_ARMED : stopping);
    link->ack_result = ok ? MAV_RESULT_ACCEPTED : MAV_RESULT_DENIED;
}

static void on_param_set(rc_link *link, rc_ctx *core, const mavlink_message_t *m) {
    mavlink_param_set_t ps;
    mavlink_msg_param_set_decode(m, &ps);
    if (ps.target_system != link->system_id) {
        link->frames_ignored++;
        return;
    }
    const int i = param_find(ps.param_id);
    if (i < 0) {
        link->frames_ignored++;
        return;
    }
    rc_params trial = core->p;
    *param_slot(&trial, (uint16_t)i) = ps.param_value;
    /* a read-only or unusable value is not taken: the reply carries the one in force; nor is
     * a new steering mode while the motors run (it changes what the stick means) */
    const param_entry e = param_at((uint16_t)i);
    const int driving = core->mode == RC_MODE_ARMED || core->mode == RC_MODE_FAILSAFE;
    const int steer = e.index == offsetof(rc_params, steer_mode) / sizeof(float);
    if (e.writable && !(steer && driving) && rc_params_valid(&trial)) {
        core->p = trial;
    }
    link->param_single = (int16_t)i;
}

static void on_frame(rc_link *link, rc_ctx *core, const mavlink_message_t *m, uint32_t now_us) {
    switch (m->msgid) {
    case MAVLINK_MSG_ID_HEARTBEAT:
        if (mavlink_msg_heartbeat_get_type(m) == MAV_TYPE_GCS) {
            link->gcs_system_id = m->sysid;
            link->last_gcs_heartbeat_us = now_us;
        }
        break;
    case MAVLINK_MSG_ID_MANUAL_CONTROL:
        on_manual_control(link, core, m, now_us);
        break;
    case MAVLINK_MSG_ID_COMMAND_LONG:
        on_command_long(link, core, m, now_us);
        break;
    case MAVLINK_MSG_ID_PARAM_REQUEST_LIST:
        if (mavlink_msg_param_request_list_get_target_system(m) == link->system_id) {
            link->param_next = 0;
        }
        break;
    case MAVLINK_MSG_ID_PARAM_REQUEST_READ: {
        mavlink_param_request_read_t rr;
        mavlink_msg_param_request_read_decode(m, &rr);
        if (rr.target_system != link->system_id) break;
        const int i = rr.param_index >= 0 ? rr.param_index : param_find(rr.param_id);
        if (i >= 0 && i < (int)PARAM_COUNT) link->param_single = (int16_t)i;
        break;
    }
    case MAVLINK_MSG_ID_PARAM_SET:
        on_param_set(link, core, m);
        break;
    default:
        link->frames_ignored++;
        break;
    }
}

/* Whether a frame of msgid is one of the ground station's periodic ones (a newer one follows
 * within 40 ms or 1 s), which a held command is not given up for. */
static int periodic(uint32_t msgid) {
    return msgid == MAVLINK_MSG_ID_MANUAL_CONTROL || msgid == MAVLINK_MSG_ID_HEARTBEAT;
}

/* A frame over the tick's budget: held over to the next tick if it fits and ranks no lower
 * than the one held (a command before a periodic frame, else the newer), else skipped. */
static void hold_frame(rc_link *link, const mavlink_message_t *m) {
    rc_link_held_frame *h = &link->signing.held;
    const uint32_t held_id =
        (uint32_t)h->header[9] << 16 | (uint32_t)h->header[8] << 8 | h->header[7];
    const int held_is_command = h->used && !periodic(held_id);
    if (m->len > RC_LINK_HOLD_PAYLOAD || (held_is_command && periodic(m->msgid))) {
        link->sign_skipped++;
        return;
    }
    if (h->used) link->sign_skipped++; /* the one it replaces */
    if (link->signing.job == RC_JOB_CHECK) link->signing.job = RC_JOB_NONE; /* its check too */
    h->used = 1;
    memcpy(h->header, &m->magic, MAVLINK_NUM_HEADER_BYTES);
    memcpy(h->payload, _MAV_PAYLOAD(m), m->len);
    memcpy(h->ck, m->ck, 2);
    memcpy(h->signature, m->signature, MAVLINK_SIGNATURE_BLOCK_LEN);
}

/* Check a frame (with the tick's budget) and act on it, or count why not. */
static void take_frame(rc_link *link, rc_ctx *core, const mavlink_message_t *m,
                       uint32_t now_us) {
    switch (rc_link_signing_check(link, m, now_us)) {
    case RC_SIGN_OK: on_frame(link, core, m, now_us); break;
    case RC_SIGN_UNSIGNED: link->sign_unsigned++; break;
    case RC_SIGN_BAD: link->sign_bad++; break;
    case RC_SIGN_SKIPPED: hold_frame(link, m); break;
    default: link->sign_replay++; break;
    }
}

/* The held frame as a mavlink_message_t again (its payload zero-filled past its length). */
static void unhold(const rc_link_held_frame *h, mavlink_message_t *frame) {
    memset(frame, 0, sizeof *frame);
    memcpy(&frame->magic, h->header, MAVLINK_NUM_HEADER_BYTES);
    memcpy(_MAV_PAYLOAD_NON_CONST(frame), h->payload, frame->len);
    memcpy(frame->ck, h->ck, 2);
    memcpy(frame->signature, h->signature, MAVLINK_SIGNATURE_BLOCK_LEN);
}

void rc_link_rx(rc_link *link, rc_ctx *core, const uint8_t *data, uint16_t n, uint32_t now_us) {
    rc_link_held_frame *h = &link->signing.held;
    if (h->used && !link->signing.defer && link->signing.check_tick_us != now_us) {
        /* last tick's held frame goes first: it came before anything in this call */
        mavlink_message_t frame;
        unhold(h, &frame);
        h->used = 0;
        take_frame(link, core, &frame, now_us);
    }
    for (uint16_t k = 0; k < n; ++k) {
        const uint8_t r = rc_frame_byte(&link->rx, &link->rx_msg, data[k]);
        if (r == MAVLINK_FRAMING_OK) {
            link->frames_ok++;
            take_frame(link, core, &link->rx_msg, now_us);
        } else if (r == MAVLINK_FRAMING_BAD_CRC) {
            link->frames_bad++;
        }
    }
}

/* ---- deferred hashing ---------------------------------------------------------------------- */

void rc_link_signing_defer(rc_link *link, uint8_t on) {
    rc_link_signing *s = &link->signing;
    s->defer = on ? 1u : 0u;
    s->job = RC_JOB_NONE;
    s->tx_pend_len = 0;
}

static void put_bytes(uint8_t *msg, uint8_t *at, const uint8_t *p, uint8_t n) {
    memcpy(msg + *at, p, n);
    *at = (uint8_t)(*at + n);
}

/* The job's signature input, SHA-256-padded into two blocks: key + the frame from its STX to
 * its timestamp (n + 32 <= 119 bytes, so two blocks always do). */
static void job_message(const rc_link_signing *s, uint8_t msg[128]) {
    uint8_t at = 0;
    put_bytes(msg, &at, s->key, RC_LINK_KEY_LEN);
    if (s->job == RC_JOB_CHECK) {
        const rc_link_held_frame *h = &s->held;
        put_bytes(msg, &at, h->header, MAVLINK_NUM_HEADER_BYTES);
        put_bytes(msg, &at, h->payload, h->header[1]);
        put_bytes(msg, &at, h->ck, 2);
        put_bytes(msg, &at, h->signature, 7);
    } else {
        put_bytes(msg, &at, s->tx_pend, (uint8_t)(s->tx_pend_len - 6u));
    }
    const uint16_t bits = (uint16_t)(at * 8u);
    msg[at++] = 0x80;
    memset(msg + at, 0, (size_t)(126u - at));
    msg[126] = (uint8_t)(bits >> 8);
    msg[127] = (uint8_t)bits;
}

uint16_t rc_link_signing_step(rc_link *link, rc_ctx *core, uint8_t *out, uint16_t cap,
                              uint32_t now_us) {
    rc_link_signing *s = &link->signing;
    if (!s->enabled || !s->defer) return 0;
    if (s->job == RC_JOB_NONE) {
        const uint8_t rx = s->held.used, tx = s->tx_pend_len != 0;
        if (rx && (!tx || s->last_job != RC_JOB_CHECK)) {
            s->job = RC_JOB_CHECK;
        } else if (tx) {
            s->job = RC_JOB_SIGN;
        } else {
            return 0;
        }
        s->job_blocks = 0;
        rc_sha256 iv; /* its IV assigned in code: a table would be RAM on the AVR */
        rc_sha256_init(&iv);
        memcpy(s->job_state, iv.h, sizeof iv.h);
    }
    uint8_t msg[128];
    job_message(s, msg);
    rc_sha256_block_into(s->job_state, msg + 64u * s->job_blocks);
    if (++s->job_blocks < 2u) return 0;
    uint8_t sig[6];
    rc_sha_put_word(sig, s->job_state[0]);
    sig[4] = (uint8_t)(s->job_state[1] >> 24);
    sig[5] = (uint8_t)(s->job_state[1] >> 16);
    const uint8_t job = s->job;
    s->job = RC_JOB_NONE;
    s->last_job = job;
    if (job == RC_JOB_SIGN) {
        const uint8_t n = s->tx_pend_len;
        s->tx_pend_len = 0;
        if (cap < n) return 0; /* the platform's buffer is too small: the frame is lost */
        memcpy(&s->tx_pend[n - 6u], sig, 6);
        memcpy(out, s->tx_pend, n);
        return n;
    }
    mavlink_message_t frame;
    unhold(&s->held, &frame);
    s->held.used = 0;
    uint8_t diff = 0;
    for (int k = 0; k < 6; ++k) diff |= (uint8_t)(sig[k] ^ frame.signature[7 + k]);
    switch (diff ? RC_SIGN_BAD : accept_signed(s, &frame, now_us)) {
    case RC_SIGN_OK: on_frame(link, core, &frame, now_us); break;
    case RC_SIGN_BAD: link->sign_bad++; break;
    default: link->sign_replay++; break;
    }
    return 0;
}
