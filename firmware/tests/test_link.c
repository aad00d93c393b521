/* The core's MAVLink side: commands in (MANUAL_CONTROL, arm/disarm, parameters), telemetry out
 * at the documented rates. The ground station's frames are packed with the same generated
 * MAVLink library the firmware uses. */
#include "rc_test_util.h"
#include "rover_link.h"

#include <stdlib.h>

#define GCS_SYS 255
#define GCS_COMP 190
#define ROVER_SYS 1

typedef struct {
    rig r;
    rc_link link;
    mavlink_status_t gcs_tx;    /* the ground station's sequence numbers */
    mavlink_message_t gcs_rx;   /* its parser */
    mavlink_status_t gcs_rx_status;
    int count[256];             /* frames the ground station received, by msgid & 0xFF */
    mavlink_command_ack_t last_ack;
    mavlink_param_value_t last_param;
    int params_seen[128];
} bench;

static void bench_init(bench *b) {
    memset(b, 0, sizeof *b);
    rig_init(&b->r, NULL);
    rc_link_init(&b->link, ROVER_SYS, 1);
}

static void send_msg(bench *b, const mavlink_message_t *m) {
    uint8_t buf[MAVLINK_MAX_PACKET_LEN];
    const uint16_t n = mavlink_msg_to_send_buffer(buf, m);
    rc_link_rx(&b->link, &b->r.ctx, buf, n, b->r.in.t_us);
}

static void send_manual(bench *b, int16_t x, int16_t y, uint16_t buttons) {
    mavlink_manual_control_t mc;
    memset(&mc, 0, sizeof mc);
    mc.target = ROVER_SYS;
    mc.x = x;
    mc.y = y;
    mc.buttons = buttons;
    mavlink_message_t m;
    mavlink_msg_manual_control_encode_status(GCS_SYS, GCS_COMP, &b->gcs_tx, &m, &mc);
    send_msg(b, &m);
}

static void send_arm_p2(bench *b, float arm, float param2, uint8_t target) {
    mavlink_command_long_t c;
    memset(&c, 0, sizeof c);
    c.target_system = target;
    c.command = MAV_CMD_COMPONENT_ARM_DISARM;
    c.param1 = arm;
    c.param2 = param2;
    mavlink_message_t m;
    mavlink_msg_command_long_encode_status(GCS_SYS, GCS_COMP, &b->gcs_tx, &m, &c);
    send_msg(b, &m);
}

static void send_arm(bench *b, float arm, uint8_t target) { send_arm_p2(b, arm, 0.0f, target); }

#define FORCE_DISARM 21196.0f /* MAV_CMD_COMPONENT_ARM_DISARM param2: motors off at once */

/* One tick, then the ground station parses what the rover sent. */
static void bench_tick(bench *b) {
    rc_tick(&b->r.ctx, &b->r.in, &b->r.out);
    uint8_t buf[512];
    const uint16_t n = rc_link_tx(&b->link, &b->r.ctx, &b->r.in, &b->r.out, buf, sizeof buf,
                                  b->r.in.t_us);
    for (uint16_t k = 0; k < n; ++k) {
        mavlink_message_t m;
        mavlink_status_t st;
        if (mavlink_frame_char_buffer(&b->gcs_rx, &b->gcs_rx_status, buf[k], &m, &st) !=
            MAVLINK_FRAMING_OK) {
            continue;
        }
        assert_int_equal(m.sysid, ROVER_SYS);
        b->count[m.msgid & 0xFFu]++;
        if (m.msgid == MAVLINK_MSG_ID_COMMAND_ACK) mavlink_msg_command_ack_decode(&m, &b->last_ack);
        if (m.msgid == MAVLINK_MSG_ID_PARAM_VALUE) {
            mavlink_msg_param_value_decode(&m, &b->last_param);
            if (b->last_param.param_index < 128) b->params_seen[b->last_param.param_index]++;
        }
    }
    b->r.in.t_us += b->r.tick_us;
}

static void bench_run(bench *b, double seconds) {
    for (int k = 0; k < rig_ticks_for(&b->r, seconds); ++k) bench_tick(b);
}

static void test_arming_is_refused_while_calibrating_then_accepted(void **state) {
    (void)state;
    bench b;
    bench_init(&b);
    send_arm(&b, 1.0f, ROVER_SYS);
    bench_tick(&b);
    assert_int_equal(b.last_ack.command, MAV_CMD_COMPONENT_ARM_DISARM);
    assert_int_equal(b.last_ack.result, MAV_RESULT_TEMPORARILY_REJECTED);
    assert_int_equal(b.last_ack.target_system, GCS_SYS);
    bench_run(&b, b.r.p.calibration_s + 0.05);
    send_arm(&b, 1.0f, ROVER_SYS);
    bench_tick(&b);
    assert_int_equal(b.last_ack.result, MAV_RESULT_ACCEPTED);
    assert_int_equal(b.r.out.mode, RC_MODE_ARMED);
    /* a disarm is a controlled stop: braking (here at rest) until still, then motors off */
    send_arm(&b, 0.0f, ROVER_SYS);
    bench_tick(&b);
    assert_int_equal(b.last_ack.result, MAV_RESULT_ACCEPTED);
    assert_int_equal(b.r.out.mode, RC_MODE_FAILSAFE);
    bench_run(&b, b.r.p.still_time_s + 0.05);
    assert_int_equal(b.r.out.mode, RC_MODE_DISARMED);
}

static void test_a_disarm_while_rolling_brakes_first_a_forced_one_cuts_the_motors(void **state) {
    (void)state;
    bench b;
    bench_init(&b);
    bench_run(&b, b.r.p.calibration_s + 0.05);
    send_arm(&b, 1.0f, ROVER_SYS);
    bench_tick(&b);
    assert_int_equal(b.r.out.mode, RC_MODE_ARMED);
    send_arm(&b, 0.0f, ROVER_SYS);
    for (int k = 0; k < rig_ticks_for(&b.r, 2.0); ++k) { /* still rolling at ~0.9 m/s */
        rig_roll(&b.r, 300);
        bench_tick(&b);
        assert_int_equal(b.r.out.mode, RC_MODE_FAILSAFE);
    }
    assert_true(fabsf(b.r.out.current_a[0]) > 0.0f); /* it brakes */
    assert_int_equal(b.last_ack.result, MAV_RESULT_ACCEPTED);
    send_arm_p2(&b, 0.0f, FORCE_DISARM, ROVER_SYS);
    rig_roll(&b.r, 300);
    bench_tick(&b);
    assert_int_equal(b.r.out.mode, RC_MODE_DISARMED);
    assert_near(b.r.out.current_a[0], 0.0, 0.0);
    assert_near(b.r.out.current_a[1], 0.0, 0.0);
    assert_int_equal(b.last_ack.result, MAV_RESULT_ACCEPTED);
}

static void test_commands_for_another_system_are_ignored(void **state) {
    (void)state;
    bench b;
    bench_init(&b);
    bench_run(&b, b.r.p.calibration_s + 0.05);
    send_arm(&b, 1.0f, 7);
    bench_tick(&b);
    assert_int_equal(b.r.out.mode, RC_MODE_DISARMED);
    assert_int_equal(b.count[MAVLINK_MSG_ID_COMMAND_ACK], 0);
    assert_true(b.link.frames_ignored >= 1);
}

static void test_manual_control_sets_the_references_by_the_dialect_mapping(void **state) {
    (void)state;
    bench b;
    bench_init(&b);
    bench_run(&b, b.r.p.calibration_s + 0.05);
    send_arm(&b, 1.0f, ROVER_SYS);
    send_manual(&b, 400, -500, SB_MANUAL_BUTTON_ENABLE);
    assert_near(b.r.ctx.cmd_speed_mps, 400 * 2.5 / 1000.0, 1e-6);
    /* y = +-1000 is the steering full scale: the yaw-rate limit under the default steering */
    assert_near(b.r.ctx.cmd_steer, -500 * b.r.p.yaw_rate_max_rad_s / 1000.0, 1e-6);
    /* out-of-range sticks are clamped to full scale, not refused */
    send_manual(&b, 1500, 0, SB_MANUAL_BUTTON_ENABLE);
    assert_near(b.r.ctx.cmd_speed_mps, 2.5, 1e-6);
    /* releasing the dead-man means stop, straight */
    send_manual(&b, 400, 300, 0);
    assert_near(b.r.ctx.cmd_speed_mps, 0.0, 0.0);
    assert_near(b.r.ctx.cmd_steer, 0.0, 0.0);
}

static void test_manual_control_y_is_the_lateral_angle_under_lateral_steering(void **state) {
    (void)state;
    bench b;
    bench_init(&b);
    b.r.ctx.p.steer_mode = (float)RC_STEER_LATERAL;
    bench_run(&b, b.r.p.calibration_s + 0.05);
    send_arm(&b, 1.0f, ROVER_SYS);
    send_manual(&b, 400, -500, SB_MANUAL_BUTTON_ENABLE);
    assert_near(b.r.ctx.cmd_steer, -500 * b.r.p.lateral_max_rad / 1000.0, 1e-6);
}

static void test_manual_control_stream_keeps_failsafe_away_and_its_loss_brings_it(void **state) {
    (void)state;
    bench b;
    bench_init(&b);
    bench_run(&b, b.r.p.calibration_s + 0.05);
    send_arm(&b, 1.0f, ROVER_SYS);
    for (int k = 0; k < rig_ticks_for(&b.r, 2.0); ++k) {
        if (k % 5 == 0) send_manual(&b, 0, 0, SB_MANUAL_BUTTON_ENABLE); /* 20 Hz */
        bench_tick(&b);
        assert_int_equal(b.r.out.mode, RC_MODE_ARMED);
    }
    bench_run(&b, b.r.p.failsafe_timeout_s + 0.05);
    assert_int_equal(b.r.out.mode, RC_MODE_FAILSAFE);
}

static void test_after_a_failsafe_disarm_only_an_arm_command_arms_again(void **state) {
    (void)state;
    bench b;
    bench_init(&b);
    bench_run(&b, b.r.p.calibration_s + 0.05);
    send_arm(&b, 1.0f, ROVER_SYS);
    send_manual(&b, 0, 0, SB_MANUAL_BUTTON_ENABLE);
    bench_tick(&b);
    assert_int_equal(b.r.out.mode, RC_MODE_ARMED);
    /* silence: failsafe, then disarmed once still (at rest: at once after still_time_s) */
    bench_run(&b, b.r.p.failsafe_timeout_s + b.r.p.still_time_s + 0.2);
    assert_int_equal(b.r.out.mode, RC_MODE_DISARMED);
    /* the stream coming back does not re-arm the rover by itself */
    for (int k = 0; k < 10; ++k) {
        send_manual(&b, 200, 0, SB_MANUAL_BUTTON_ENABLE);
        bench_tick(&b);
        assert_int_equal(b.r.out.mode, RC_MODE_DISARMED);
    }
    /* an arm command does, and is acknowledged as accepted */
    send_arm(&b, 1.0f, ROVER_SYS);
    bench_tick(&b);
    assert_int_equal(b.last_ack.result, MAV_RESULT_ACCEPTED);
    assert_int_equal(b.r.out.mode, RC_MODE_ARMED);
}

static void test_telemetry_streams_at_the_documented_rates(void **state) {
    (void)state;
    bench b;
    bench_init(&b);
    const double seconds = 10.0;
    bench_run(&b, seconds);
    const struct {
        uint32_t msgid;
        double hz;
    } want[] = {
        {MAVLINK_MSG_ID_HEARTBEAT, 1},        {MAVLINK_MSG_ID_SYS_STATUS, 1},
        {MAVLINK_MSG_ID_BATTERY_STATUS, 1},   {MAVLINK_MSG_ID_ATTITUDE, 10},
        {MAVLINK_MSG_ID_SB_IMU_PENDULUM, 25}, {MAVLINK_MSG_ID_SB_IMU_DIFFERENTIAL, 25},
        {MAVLINK_MSG_ID_SB_ENCODERS, 25},     {MAVLINK_MSG_ID_SB_MOTORS, 10},
        {MAVLINK_MSG_ID_SB_PENDULUM, 10},     {MAVLINK_MSG_ID_SB_CONTROL, 5},
    };
    for (size_t i = 0; i < sizeof want / sizeof want[0]; ++i) {
        const int n = b.count[want[i].msgid & 0xFFu];
        if (abs(n - (int)lround(want[i].hz * seconds)) > 1) {
            fail_msg("msgid %u: %d frames in %g s, want %g Hz", (unsigned)want[i].msgid, n,
                     seconds, want[i].hz);
        }
    }
}

static void test_parameters_list_read_and_set(void **state) {
    (void)state;
    bench b;
    bench_init(&b);
    mavlink_message_t m;
    mavlink_msg_param_request_list_pack_status(GCS_SYS, GCS_COMP, &b.gcs_tx, &m, ROVER_SYS, 1);
    send_msg(&b, &m);
    bench_run(&b, 1.0);
    const uint16_t count = rc_link_param_count();
    assert_true(count <= 128);
    for (uint16_t i = 0; i < count; ++i) assert_int_equal(b.params_seen[i], 1);
    assert_int_equal(b.last_param.param_count, count);
    /* set one by name */
    char id[16] = {0};
    memcpy(id, "FWD_KP", 6);
    mavlink_msg_param_set_pack_status(GCS_SYS, GCS_COMP, &b.gcs_tx, &m, ROVER_SYS, 1, id, 12.5f,
                                      MAV_PARAM_TYPE_REAL32);
    send_msg(&b, &m);
    bench_tick(&b);
    assert_near(b.r.ctx.p.fwd_kp, 12.5, 0.0);
    assert_near(b.last_param.param_value, 12.5, 0.0);
    /* a value the core would refuse leaves the old one, and the reply says so */
    memcpy(id, "TICK_S\0\0", 8);
    const float old_tick = b.r.ctx.p.tick_s;
    mavlink_msg_param_set_pack_status(GCS_SYS, GCS_COMP, &b.gcs_tx, &m, ROVER_SYS, 1, id, -1.0f,
                                      MAV_PARAM_TYPE_REAL32);
    send_msg(&b, &m);
    bench_tick(&b);
    assert_near(b.r.ctx.p.tick_s, old_tick, 0.0);
    assert_near(b.last_param.param_value, old_tick, 0.0);
    /* a read-only one (the platform's loop period) is refused even with a valid value */
    mavlink_msg_param_set_pack_status(GCS_SYS, GCS_COMP, &b.gcs_tx, &m, ROVER_SYS, 1, id,
                                      0.02f, MAV_PARAM_TYPE_REAL32);
    send_msg(&b, &m);
    bench_tick(&b);
    assert_near(b.r.ctx.p.tick_s, old_tick, 0.0);
    assert_near(b.last_param.param_value, old_tick, 0.0);
}

static void set_param(bench *b, const char *name, float value) {
    char id[16] = {0};
    memcpy(id, name, strlen(name));
    mavlink_message_t m;
    mavlink_msg_param_set_pack_status(GCS_SYS, GCS_COMP, &b->gcs_tx, &m, ROVER_SYS, 1, id, value,
                                      MAV_PARAM_TYPE_REAL32);
    send_msg(b, &m);
    bench_tick(b);
}

static void test_steering_mode_is_taken_only_with_the_motors_off(void **state) {
    (void)state;
    bench b;
    bench_init(&b);
    set_param(&b, "STEER_MODE", (float)RC_STEER_LATERAL); /* calibrating: motors holding */
    assert_near(b.r.ctx.p.steer_mode, RC_STEER_LATERAL, 0.0);
    bench_run(&b, b.r.p.calibration_s + 0.05);
    send_arm(&b, 1.0f, ROVER_SYS);
    assert_int_equal(b.r.ctx.mode, RC_MODE_ARMED);
    set_param(&b, "STEER_MODE", (float)RC_STEER_YAW_RATE); /* armed: refused, reply says so */
    assert_near(b.r.ctx.p.steer_mode, RC_STEER_LATERAL, 0.0);
    assert_near(b.last_param.param_value, RC_STEER_LATERAL, 0.0);
    send_arm_p2(&b, 0.0f, FORCE_DISARM, ROVER_SYS);
    set_param(&b, "STEER_MODE", (float)RC_STEER_YAW_RATE); /* disarmed: taken */
    assert_near(b.r.ctx.p.steer_mode, RC_STEER_YAW_RATE, 0.0);
    set_param(&b, "STEER_MODE", 0.5f); /* not a mode: refused */
    assert_near(b.r.ctx.p.steer_mode, RC_STEER_YAW_RATE, 0.0);
}

static void test_garbage_and_split_frames_are_survived(void **state) {
    (void)state;
    bench b;
    bench_init(&b);
    bench_run(&b, b.r.p.calibration_s + 0.05);
    uint8_t junk[300];
    for (int k = 0; k < 300; ++k) junk[k] = (uint8_t)(k * 37u + 0xFDu * (k % 3 == 0));
    rc_link_rx(&b.link, &b.r.ctx, junk, sizeof junk, b.r.in.t_us);
    /* an arm command delivered one byte at a time still arms */
    mavlink_command_long_t c;
    memset(&c, 0, sizeof c);
    c.target_system = ROVER_SYS;
    c.command = MAV_CMD_COMPONENT_ARM_DISARM;
    c.param1 = 1.0f;
    mavlink_message_t m;
    mavlink_msg_command_long_encode_status(GCS_SYS, GCS_COMP, &b.gcs_tx, &m, &c);
    uint8_t buf[MAVLINK_MAX_PACKET_LEN];
    const uint16_t n = mavlink_msg_to_send_buffer(buf, &m);
    for (uint16_t k = 0; k < n; ++k) rc_link_rx(&b.link, &b.r.ctx, buf + k, 1, b.r.in.t_us);
    assert_int_equal(b.r.ctx.mode, RC_MODE_ARMED);
    /* a frame with one flipped bit is a bad frame, not a command */
    send_arm_p2(&b, 0.0f, FORCE_DISARM, ROVER_SYS);
    assert_int_equal(b.r.ctx.mode, RC_MODE_DISARMED);
    send_arm(&b, 1.0f, ROVER_SYS); /* fresh edge */
    const uint32_t bad_before = b.link.frames_bad;
    mavlink_msg_command_long_encode_status(GCS_SYS, GCS_COMP, &b.gcs_tx, &m, &c);
    const uint16_t n2 = mavlink_msg_to_send_buffer(buf, &m);
    buf[12] ^= 0x10u;
    rc_link_rx(&b.link, &b.r.ctx, buf, n2, b.r.in.t_us);
    assert_int_equal(b.link.frames_bad, bad_before + 1);
}

static void test_a_full_buffer_defers_whole_frames(void **state) {
    (void)state;
    bench b;
    bench_init(&b);
    rc_tick(&b.r.ctx, &b.r.in, &b.r.out);
    uint8_t buf[512];
    /* no room for even a HEARTBEAT (12 + 9 bytes): nothing goes, the frame waits */
    assert_int_equal(rc_link_tx(&b.link, &b.r.ctx, &b.r.in, &b.r.out, buf, 16, b.r.in.t_us), 0);
    assert_true(b.link.tx_deferred > 0);
    b.r.in.t_us += b.r.tick_us;
    rc_tick(&b.r.ctx, &b.r.in, &b.r.out);
    const uint16_t n = rc_link_tx(&b.link, &b.r.ctx, &b.r.in, &b.r.out, buf, sizeof buf,
                                  b.r.in.t_us);
    /* what went out is whole frames, the waiting HEARTBEAT first, and the wait cost no
     * sequence number (the ground station would count a gap as a lost frame) */
    mavlink_message_t m, rx;
    mavlink_status_t st, rs;
    memset(&st, 0, sizeof st);
    int frames = 0, seq = -1, heartbeat = 0;
    for (uint16_t k = 0; k < n; ++k) {
        if (mavlink_frame_char_buffer(&rx, &st, buf[k], &m, &rs) != MAVLINK_FRAMING_OK) continue;
        if (seq >= 0) assert_int_equal(m.seq, (uint8_t)(seq + 1));
        seq = m.seq;
        if (frames == 0) assert_int_equal(m.seq, 0);
        heartbeat += m.msgid == MAVLINK_MSG_ID_HEARTBEAT;
        frames++;
    }
    assert_true(frames >= 1);
    assert_int_equal(heartbeat, 1);
    assert_int_equal(st.parse_state, MAVLINK_PARSE_STATE_IDLE);
}

static void test_streams_are_staggered_not_all_due_on_one_tick(void **state) {
    (void)state;
    bench b;
    bench_init(&b);
    uint16_t most = 0;
    for (int k = 0; k < rig_ticks_for(&b.r, 3.0); ++k) {
        rc_tick(&b.r.ctx, &b.r.in, &b.r.out);
        uint8_t buf[512];
        const uint16_t n = rc_link_tx(&b.link, &b.r.ctx, &b.r.in, &b.r.out, buf, sizeof buf,
                                      b.r.in.t_us);
        if (n > most) most = n;
        b.r.in.t_us += b.r.tick_us;
    }
    /* in phase, every stream falls due together once a second: about 350 bytes */
    assert_true(most < 200);
}

int main(void) {
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_arming_is_refused_while_calibrating_then_accepted),
        cmocka_unit_test(test_a_disarm_while_rolling_brakes_first_a_forced_one_cuts_the_motors),
        cmocka_unit_test(test_commands_for_another_system_are_ignored),
        cmocka_unit_test(test_manual_control_sets_the_references_by_the_dialect_mapping),
        cmocka_unit_test(test_manual_control_y_is_the_lateral_angle_under_lateral_steering),
        cmocka_unit_test(test_manual_control_stream_keeps_failsafe_away_and_its_loss_brings_it),
        cmocka_unit_test(test_after_a_failsafe_disarm_only_an_arm_command_arms_again),
        cmocka_unit_test(test_telemetry_streams_at_the_documented_rates),
        cmocka_unit_test(test_parameters_list_read_and_set),
        cmocka_unit_test(test_steering_mode_is_taken_only_with_the_motors_off),
        cmocka_unit_test(test_garbage_and_split_frames_are_survived),
        cmocka_unit_test(test_a_full_buffer_defers_whole_frames),
        cmocka_unit_test(test_streams_are_staggered_not_all_due_on_one_tick),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
