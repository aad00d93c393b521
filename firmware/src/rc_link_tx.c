/* The core's MAVLink telemetry: streams at fixed rates, command acks, parameter values. */
#include <math.h>
#include <string.h>

#include "rc_internal.h"
#include "rc_link_internal.h"
#include "rover_link.h"

typedef struct {
    uint8_t *buf;
    uint16_t cap, used;
    uint8_t sign;      /* signing on */
    uint8_t sign_all;  /* ... for every frame, not only the low-rate ones */
    uint8_t sign_left; /* frames this tick may still sign (the check budget's share) */
    uint8_t defer;     /* signed frames go to rc_link_signing.tx_pend (rc_link_signing_defer) */
    uint32_t now_us;
} tx_buffer;

/* Whether a frame of message msgid goes out signed: with signing on, the low-rate ones (1 Hz
 * or on request: they carry mode, arming, battery, acks, parameters), the 5-25 Hz streams only
 * with sign_all. Signing one costs ~49 k cycles on the Mega (docs/signing.md). */
static int signs(const tx_buffer *tx, uint32_t msgid) {
    if (!tx->sign) return 0;
    if (tx->sign_all) return 1;
    switch (msgid) {
    case MAVLINK_MSG_ID_HEARTBEAT:
    case MAVLINK_MSG_ID_SYS_STATUS:
    case MAVLINK_MSG_ID_BATTERY_STATUS:
    case MAVLINK_MSG_ID_COMMAND_ACK:
    case MAVLINK_MSG_ID_PARAM_VALUE: return 1;
    default: return 0;
    }
}

/* Whether a frame of message msgid with up to payload_len bytes of payload fits: checked
 * before packing, so a frame that must wait costs nothing and takes no sequence number. */
static int room(const tx_buffer *tx, uint32_t msgid, uint16_t payload_len) {
    const int sign = signs(tx, msgid);
    if (sign && !tx->sign_left) return 0; /* waits for a tick with no SHA-256 spent yet */
    if (sign && tx->defer) return payload_len <= RC_LINK_TX_PEND_PAYLOAD; /* kept, not in buf */
    const uint16_t extra = sign ? MAVLINK_SIGNATURE_BLOCK_LEN : 0u;
    return (uint32_t)tx->used + MAVLINK_NUM_NON_PAYLOAD_BYTES + extra + payload_len <= tx->cap;
}

/* Append the packed msg; room() has been checked for its message, so it fits. */
static int put(rc_link *link, tx_buffer *tx, mavlink_message_t *msg) {
    if (signs(tx, msg->msgid)) {
        if (tx->sign_left != 0xFFu) tx->sign_left--;
        if (tx->defer) { /* signed and sent by rc_link_signing_step */
            rc_link_sign_defer(link, msg, tx->now_us);
            return 1;
        }
        rc_link_sign_msg(link, msg, tx->now_us);
    }
    tx->used = (uint16_t)(tx->used + mavlink_msg_to_send_buffer(tx->buf + tx->used, msg));
    return 1;
}

static uint16_t sat16(uint32_t n) { return (uint16_t)(n > 65535u ? 65535u : n); }

static int16_t centi(float x) { return (int16_t)lrintf(rc_clampf(x * 100.0f, -32767.0f, 32767.0f)); }

static int send_heartbeat(rc_link *l, tx_buffer *tx, const rc_ctx *c) {
    if (!room(tx, MAVLINK_MSG_ID_HEARTBEAT, MAVLINK_MSG_ID_HEARTBEAT_LEN)) return 0;
    static const uint8_t STATE[4] = {MAV_STATE_CALIBRATING, MAV_STATE_STANDBY, MAV_STATE_ACTIVE,
                                     MAV_STATE_CRITICAL};
    mavlink_heartbeat_t hb;
    memset(&hb, 0, sizeof hb);
    hb.type = MAV_TYPE_GROUND_ROVER;
    hb.autopilot = MAV_AUTOPILOT_GENERIC;
    hb.base_mode = MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | MAV_MODE_FLAG_MANUAL_INPUT_ENABLED;
    if (c->mode == RC_MODE_ARMED || c->mode == RC_MODE_FAILSAFE) {
        hb.base_mode |= MAV_MODE_FLAG_SAFETY_ARMED;
    }
    hb.custom_mode = c->mode; /* SB_FIRMWARE_MODE */
    hb.system_status = STATE[c->mode & 3u];
    hb.mavlink_version = 3;
    mavlink_message_t m;
    mavlink_msg_heartbeat_encode_status(l->system_id, l->component_id, &l->tx_status, &m, &hb);
    return put(l, tx, &m);
}

static int send_sys_status(rc_link *l, tx_buffer *tx, const rc_ctx *c) {
    if (!room(tx, MAVLINK_MSG_ID_SYS_STATUS, MAVLINK_MSG_ID_SYS_STATUS_LEN)) return 0;
    const uint32_t sensors = MAV_SYS_STATUS_SENSOR_3D_GYRO | MAV_SYS_STATUS_SENSOR_3D_ACCEL |
                             MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS | MAV_SYS_STATUS_SENSOR_BATTERY;
    mavlink_sys_status_t s;
    memset(&s, 0, sizeof s);
    s.onboard_control_sensors_present = sensors;
    s.onboard_control_sensors_enabled = sensors;
    s.onboard_control_sensors_health = c->mode == RC_MODE_CALIBRATING
                                           ? (MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS |
                                              MAV_SYS_STATUS_SENSOR_BATTERY)
                                           : sensors;
    s.voltage_battery = (uint16_t)lrintf(rc_clampf(c->pack_v * 1000.0f, 0.0f, 65534.0f));
    s.current_battery = centi(c->pack_a);
    s.battery_remaining = -1; /* the ground station's battery estimator knows the pack */
    const uint32_t total = l->frames_ok + l->frames_bad;
    s.drop_rate_comm = total ? (uint16_t)((uint64_t)l->frames_bad * 10000u / total) : 0u;
    s.errors_comm = sat16(l->frames_bad);
    /* signing on: frames dropped unsigned, badly signed, replayed, unchecked (docs/signing.md) */
    s.errors_count1 = sat16(l->sign_unsigned);
    s.errors_count2 = sat16(l->sign_bad);
    s.errors_count3 = sat16(l->sign_replay);
    s.errors_count4 = sat16(l->sign_skipped);
    mavlink_message_t m;
    mavlink_msg_sys_status_encode_status(l->system_id, l->component_id, &l->tx_status, &m, &s);
    return put(l, tx, &m);
}

static int send_battery(rc_link *l, tx_buffer *tx, const rc_ctx *c) {
    if (!room(tx, MAVLINK_MSG_ID_BATTERY_STATUS, MAVLINK_MSG_ID_BATTERY_STATUS_LEN)) return 0;
    mavlink_battery_status_t b;
    memset(&b, 0, sizeof b);
    b.id = 0;
    b.battery_function = MAV_BATTERY_FUNCTION_ALL;
    b.type = MAV_BATTERY_TYPE_LION;
    b.temperature = INT16_MAX;
    for (int k = 0; k < 10; ++k) b.voltages[k] = UINT16_MAX;
    b.voltages[0] = (uint16_t)lrintf(rc_clampf(c->pack_v * 1000.0f, 0.0f, 65534.0f)); /* total */
    b.current_battery = centi(c->pack_a);
    b.current_consumed = (int32_t)lrintf(l->charge_mah);
    b.energy_consumed = -1;
    b.battery_remaining = -1;
    mavlink_message_t m;
    mavlink_msg_battery_status_encode_status(l->system_id, l->component_id, &l->tx_status, &m,
                                             &b);
    return put(l, tx, &m);
}

/* The shell: roll = lean of the main shaft (from the estimator's up vector), pitch = its spin
 * angle about the shaft (wrapped), yaw = the estimator's integrated heading (drifts: no
 * magnetometer). */
static int send_attitude(rc_link *l, tx_buffer *tx, const rc_ctx *c, const rc_outputs *o,
                         float yaw_rate, uint32_t now_us) {
    if (!room(tx, MAVLINK_MSG_ID_ATTITUDE, MAVLINK_MSG_ID_ATTITUDE_LEN)) return 0;
    mavlink_attitude_t a;
    a.time_boot_ms = now_us / 1000u;
    a.roll = asinf(rc_clampf(c->up[1], -1.0f, 1.0f));
    a.pitch = l->shell_angle_rad;
    a.yaw = o->heading_rad;
    a.rollspeed = o->shell_roll_rate;
    a.pitchspeed = o->speed_mps / c->p.shell_radius_m;
    a.yawspeed = yaw_rate;
    mavlink_message_t m;
    mavlink_msg_attitude_encode_status(l->system_id, l->component_id, &l->tx_status, &m, &a);
    return put(l, tx, &m);
}

static int send_imu(rc_link *l, tx_buffer *tx, const int16_t g[3], const int16_t acc[3],
                    int pendulum, uint32_t now_us) {
    if (!room(tx, MAVLINK_MSG_ID_SB_IMU_PENDULUM, MAVLINK_MSG_ID_SB_IMU_PENDULUM_LEN)) return 0;
    mavlink_message_t m;
    const uint32_t ms = now_us / 1000u;
    if (pendulum) {
        const mavlink_sb_imu_pendulum_t s = {.time_boot_ms = ms, .xacc = acc[0], .yacc = acc[1],
                                             .zacc = acc[2], .xgyro = g[0], .ygyro = g[1],
                                             .zgyro = g[2]};
        mavlink_msg_sb_imu_pendulum_encode_status(l->system_id, l->component_id, &l->tx_status,
                                                  &m, &s);
    } else {
        const mavlink_sb_imu_differential_t s = {.time_boot_ms = ms, .xacc = acc[0],
                                                 .yacc = acc[1], .zacc = acc[2], .xgyro = g[0],
                                                 .ygyro = g[1], .zgyro = g[2]};
        mavlink_msg_sb_imu_differential_encode_status(l->system_id, l->component_id,
                                                      &l->tx_status, &m, &s);
    }
    return put(l, tx, &m);
}

static int send_stream(rc_link *l, tx_buffer *tx, int stream, const rc_ctx *c,
                       const rc_inputs *in, const rc_outputs *o, float yaw_rate, uint32_t now_us) {
    mavlink_message_t m;
    const uint32_t ms = now_us / 1000u;
    const uint8_t sys = l->system_id, comp = l->component_id;
    switch (stream) {
    case RC_ST_HEARTBEAT: return send_heartbeat(l, tx, c);
    case RC_ST_SYS_STATUS: return send_sys_status(l, tx, c);
    case RC_ST_BATTERY: return send_battery(l, tx, c);
    case RC_ST_ATTITUDE: return send_attitude(l, tx, c, o, yaw_rate, now_us);
    case RC_ST_IMU_PEND: return send_imu(l, tx, in->gyro_pend, in->accel_pend, 1, now_us);
    case RC_ST_IMU_DIFF: return send_imu(l, tx, in->gyro_diff, in->accel_diff, 0, now_us);
    case RC_ST_ENCODERS: {
        if (!room(tx, MAVLINK_MSG_ID_SB_ENCODERS, MAVLINK_MSG_ID_SB_ENCODERS_LEN)) return 0;
        const mavlink_sb_encoders_t s = {.time_boot_ms = ms, .motor1 = in->encoder[0],
                                         .motor2 = in->encoder[1]};
        mavlink_msg_sb_encoders_encode_status(sys, comp, &l->tx_status, &m, &s);
        break;
    }
    case RC_ST_MOTORS: {
        if (!room(tx, MAVLINK_MSG_ID_SB_MOTORS, MAVLINK_MSG_ID_SB_MOTORS_LEN)) return 0;
        mavlink_sb_motors_t s;
        s.time_boot_ms = ms;
        s.setpoint1 = centi(o->current_a[0]);
        s.setpoint2 = centi(o->current_a[1]);
        s.current1 = s.current2 = INT16_MAX; /* the ESCON monitor is not wired yet */
        s.pack_voltage = (uint16_t)lrintf(rc_clampf(c->pack_v * 1000.0f, 0.0f, 65535.0f));
        s.pack_current = centi(c->pack_a);
        s.mode = o->mode;
        mavlink_msg_sb_motors_encode_status(sys, comp, &l->tx_status, &m, &s);
        break;
    }
    case RC_ST_PENDULUM: {
        if (!room(tx, MAVLINK_MSG_ID_SB_PENDULUM, MAVLINK_MSG_ID_SB_PENDULUM_LEN)) return 0;
        const mavlink_sb_pendulum_t s = {.time_boot_ms = ms, .forward = o->forward_rad,
                                         .lateral = o->lateral_rad,
                                         .lateral_joint = o->lateral_joint_rad,
                                         .speed = o->speed_mps};
        mavlink_msg_sb_pendulum_encode_status(sys, comp, &l->tx_status, &m, &s);
        break;
    }
    default: {
        if (!room(tx, MAVLINK_MSG_ID_SB_CONTROL, MAVLINK_MSG_ID_SB_CONTROL_LEN)) return 0;
        const mavlink_sb_control_t s = {.time_boot_ms = ms, .speed_ref = o->speed_ref_mps,
                                        .lateral_ref = o->lateral_ref_rad,
                                        .forward_cmd = o->forward_cmd_rad,
                                        .saturated = o->saturated};
        mavlink_msg_sb_control_encode_status(sys, comp, &l->tx_status, &m, &s);
        break;
    }
    }
    return put(l, tx, &m);
}

static int send_param(rc_link *l, tx_buffer *tx, const rc_ctx *c, uint16_t i) {
    if (!room(tx, MAVLINK_MSG_ID_PARAM_VALUE, MAVLINK_MSG_ID_PARAM_VALUE_LEN)) return 0;
    mavlink_param_value_t pv;
    memset(&pv, 0, sizeof pv);
    if (!rc_link_param_get(c, i, pv.param_id, &pv.param_value)) return 1;
    pv.param_type = MAV_PARAM_TYPE_REAL32;
    pv.param_count = rc_link_param_count();
    pv.param_index = i;
    mavlink_message_t m;
    mavlink_msg_param_value_encode_status(l->system_id, l->component_id, &l->tx_status, &m, &pv);
    return put(l, tx, &m);
}

static int send_ack(rc_link *l, tx_buffer *tx) {
    if (!room(tx, MAVLINK_MSG_ID_COMMAND_ACK, MAVLINK_MSG_ID_COMMAND_ACK_LEN)) return 0;
    mavlink_command_ack_t a;
    memset(&a, 0, sizeof a);
    a.command = l->ack_command;
    a.result = l->ack_result;
    a.target_system = l->ack_target_system;
    a.target_component = l->ack_target_component;
    mavlink_message_t m;
    mavlink_msg_command_ack_encode_status(l->system_id, l->component_id, &l->tx_status, &m, &a);
    return put(l, tx, &m);
}

uint16_t rc_link_tx(rc_link *l, const rc_ctx *c, const rc_inputs *in, const rc_outputs *o,
                    uint8_t *buf, uint16_t cap, uint32_t now_us) {
    /* With a check budget, signing shares it: one signature (~3 ms on the Mega) a tick, and
     * none in a tick that has already checked a frame; the frame stays due (docs/signing.md). */
    const rc_link_signing *sg = &l->signing;
    const uint8_t sign_left = sg->defer ? (sg->tx_pend_len ? 0u : 1u)
                              : !sg->checks_per_tick ? 0xFFu
                              : (sg->check_tick_us == now_us && sg->checks_used) ? 0u
                                                                                  : 1u;
    tx_buffer tx = {buf, cap, 0, sg->enabled, sg->sign_all, sign_left, sg->defer, now_us};
    const float dt = l->tx_started ? (float)(uint32_t)(now_us - l->last_tx_us) * 1e-6f : 0.0f;
    if (!l->tx_started) {
        /* stagger the streams (stream s first due s x 13 ms later, within its period), so
         * they do not all fall due on the same tick once a period */
        for (int s = 0; s < RC_LINK_STREAM_COUNT; ++s) {
            const uint32_t period_ms = RC_STREAM_PERIOD_MS[s];
            l->next_due_us[s] = now_us + (uint32_t)((13u * (uint32_t)s) % period_ms) * 1000u;
        }
    }
    l->tx_started = 1;
    l->last_tx_us = now_us;
    /* heading and yaw rate are the estimator's (rc_outputs), so the operator sees the very
     * heading the yaw-rate loop holds */
    const float yaw_rate = o->yaw_rate_rad_s;
    l->shell_angle_rad = rc_wrap_pi(l->shell_angle_rad + o->speed_mps / c->p.shell_radius_m * dt);
    l->charge_mah += c->pack_a * dt * (1000.0f / 3600.0f);

    if (l->ack_pending && send_ack(l, &tx)) l->ack_pending = 0;
    if (l->param_single >= 0 && send_param(l, &tx, c, (uint16_t)l->param_single)) {
        l->param_single = -1;
    }
    for (int s = 0; s < RC_LINK_STREAM_COUNT; ++s) {
        if ((int32_t)(now_us - l->next_due_us[s]) < 0) continue;
        if (!send_stream(l, &tx, s, c, in, o, yaw_rate, now_us)) {
            l->tx_deferred++;
            continue; /* stays due: next tick */
        }
        const uint32_t period = (uint32_t)RC_STREAM_PERIOD_MS[s] * 1000u;
        /* keep the phase, but never fall more than one period behind */
        l->next_due_us[s] += period;
        if ((int32_t)(now_us - l->next_due_us[s]) >= 0) l->next_due_us[s] = now_us + period;
    }
    /* a parameter list streams two values per tick so it never crowds out telemetry */
    for (int k = 0; k < 2 && l->param_next < rc_link_param_count(); ++k) {
        if (!send_param(l, &tx, c, l->param_next)) break;
        l->param_next++;
    }
    return tx.used;
}
