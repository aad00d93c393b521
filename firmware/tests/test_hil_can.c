/* HIL over CAN (include/rover_hil_can.h): the frame codec against the golden vectors written
 * from the spec (tests/data/hil_can_vectors.txt, shared with tests/test_hil_can.py), the
 * sample-set assembler's lost / late / missed accounting, the board's tick, plant timeout and
 * failsafe, and the slcan lines. */
#include "rc_test_util.h"
#include "rover_hil_can.h"
#include "rover_link.h"

#include <stdio.h>
#include <stdlib.h>

#ifndef HIL_VECTORS
#define HIL_VECTORS "../tests/data/hil_can_vectors.txt"
#endif

static int hex_bytes(const char *hex, uint8_t *out, int cap) {
    const int n = (int)strlen(hex) / 2;
    if (n > cap || (int)strlen(hex) != 2 * n) return -1;
    for (int k = 0; k < n; ++k) {
        unsigned v;
        if (sscanf(hex + 2 * k, "%2x", &v) != 1) return -1;
        out[k] = (uint8_t)v;
    }
    return n;
}

static void assert_payload(const hil_frame *f, unsigned id, const char *hex) {
    uint8_t want[8];
    const int n = hex_bytes(hex, want, 8);
    assert_int_equal(f->id, id);
    assert_int_equal(f->dlc, n);
    assert_memory_equal(f->data, want, (size_t)n);
}

/* ---- golden vectors -------------------------------------------------------------------- */

static void test_every_golden_vector_packs_to_its_bytes_and_back(void **state) {
    (void)state;
    FILE *fp = fopen(HIL_VECTORS, "r");
    assert_non_null(fp);
    char line[512];
    rc_inputs in;
    hil_frame frames[HIL_SAMPLE_FRAMES];
    int frame_k = 0, checked = 0;
    uint8_t seq = 0;
    while (fgets(line, sizeof line, fp)) {
        char kind[16], name[32];
        if (line[0] == '#' || sscanf(line, "%15s %31s", kind, name) != 2) continue;
        const char *rest = line + strlen(kind) + 1 + strlen(name) + 1;
        if (strcmp(kind, "sample") == 0) {
            long v[20];
            unsigned long t_us;
            int s;
            memset(&in, 0, sizeof in);
            assert_int_equal(sscanf(rest, "%d %lu %ld %ld %ld %ld %ld %ld %ld %ld %ld %ld %ld %ld "
                                          "%ld %ld %ld %ld %ld",
                                    &s, &t_us, &v[0], &v[1], &v[2], &v[3], &v[4], &v[5], &v[6],
                                    &v[7], &v[8], &v[9], &v[10], &v[11], &v[12], &v[13], &v[14],
                                    &v[15], &v[16]),
                             19);
            seq = (uint8_t)s;
            in.t_us = (uint32_t)t_us;
            for (int k = 0; k < 3; ++k) {
                in.gyro_pend[k] = (int16_t)v[k];
                in.accel_pend[k] = (int16_t)v[3 + k];
                in.gyro_diff[k] = (int16_t)v[6 + k];
                in.accel_diff[k] = (int16_t)v[9 + k];
            }
            in.encoder[0] = (int32_t)v[12];
            in.encoder[1] = (int32_t)v[13];
            in.adc_pack_v = (uint16_t)v[14];
            in.adc_pack_i = (uint16_t)v[15];
            in.adc_fresh = (uint8_t)v[16];
            hil_pack_sample(&in, seq, frames);
            frame_k = 0;
        } else if (strcmp(kind, "frame") == 0) {
            unsigned id;
            char hex[32];
            assert_int_equal(sscanf(rest, "%x %31s", &id, hex), 2);
            assert_true(frame_k < (int)HIL_SAMPLE_FRAMES);
            assert_payload(&frames[frame_k], id, hex);
            if (++frame_k == (int)HIL_SAMPLE_FRAMES) {
                /* and back through the assembler: the same inputs, in any arrival order */
                hil_assembler a;
                hil_counters c;
                memset(&c, 0, sizeof c);
                hil_asm_reset(&a);
                rc_inputs got;
                for (int k = (int)HIL_SAMPLE_FRAMES - 1; k >= 0; --k)
                    assert_int_equal(hil_asm_push(&a, &frames[k], &got, &c), k == 0);
                assert_memory_equal(&got, &in, sizeof in);
            }
            ++checked;
        } else if (strcmp(kind, "setpoint") == 0) {
            float i1, i2;
            unsigned s, mode, flags;
            char hex[32];
            assert_int_equal(sscanf(rest, "%f %f %u %u %u %31s", &i1, &i2, &s, &mode, &flags, hex),
                             6);
            hil_frame f;
            hil_pack_setpoint(i1, i2, (uint8_t)s, (uint8_t)mode, (uint8_t)flags, &f);
            assert_payload(&f, HIL_ID_SETPOINT, hex);
            hil_setpoint sp;
            assert_int_equal(hil_unpack_setpoint(&f, &sp), 0);
            assert_int_equal(sp.seq, s);
            assert_int_equal(sp.mode, mode);
            assert_int_equal(sp.flags, flags);
            ++checked;
        } else if (strcmp(kind, "status") == 0) {
            unsigned long v[9];
            char ha[32], hb[32];
            assert_int_equal(sscanf(rest, "%lu %lu %lu %lu %lu %lu %lu %lu %lu %31s %31s", &v[0],
                                    &v[1], &v[2], &v[3], &v[4], &v[5], &v[6], &v[7], &v[8], ha, hb),
                             11);
            hil_counters c;
            memset(&c, 0, sizeof c);
            c.ticks_missed = (uint32_t)v[0];
            c.frames_late = (uint32_t)v[1];
            c.frames_lost = (uint32_t)v[2];
            c.plant_lost_events = (uint32_t)v[3];
            c.overruns = (uint32_t)v[4];
            c.sets_ok = (uint32_t)v[5];
            c.frames_bad = (uint32_t)v[6];
            hil_frame st[2];
            hil_pack_status(&c, (uint8_t)v[7], (uint8_t)v[8], st);
            assert_payload(&st[0], HIL_ID_STATUS_A, ha);
            assert_payload(&st[1], HIL_ID_STATUS_B, hb);
            ++checked;
        } else if (strcmp(kind, "slcan") == 0) {
            unsigned id;
            char hex[32], want[64];
            assert_int_equal(sscanf(rest, "%x %31s %63s", &id, hex, want), 3);
            hil_frame f;
            memset(&f, 0, sizeof f);
            f.id = (uint16_t)id;
            const int n = strcmp(hex, "-") == 0 ? 0 : hex_bytes(hex, f.data, 8);
            assert_true(n >= 0);
            f.dlc = (uint8_t)n;
            char buf[32];
            const int len = hil_slcan_format(&f, buf);
            assert_int_equal(len, (int)strlen(want) + 1);
            assert_memory_equal(buf, want, strlen(want));
            assert_int_equal(buf[len - 1], '\r');
            hil_frame back;
            assert_int_equal(hil_slcan_parse(buf, len - 1, &back), 1);
            assert_int_equal(back.id, f.id);
            assert_int_equal(back.dlc, f.dlc);
            assert_memory_equal(back.data, f.data, f.dlc);
            ++checked;
        }
    }
    fclose(fp);
    assert_int_equal(frame_k, HIL_SAMPLE_FRAMES);
    assert_true(checked >= 2 * (int)HIL_SAMPLE_FRAMES + 5);
}

/* ---- assembler ------------------------------------------------------------------------- */

typedef struct {
    hil_assembler a;
    hil_counters c;
    rc_inputs got;
    int completed;
} asm_rig;

static void sample_frames(uint8_t seq, hil_frame f[HIL_SAMPLE_FRAMES]) {
    rc_inputs in;
    memset(&in, 0, sizeof in);
    in.t_us = 10000u * seq;
    in.encoder[0] = seq;
    hil_pack_sample(&in, seq, f);
}

static void push(asm_rig *r, const hil_frame *f) {
    r->completed += hil_asm_push(&r->a, f, &r->got, &r->c);
}

static void push_set(asm_rig *r, uint8_t seq, int skip) {
    hil_frame f[HIL_SAMPLE_FRAMES];
    sample_frames(seq, f);
    for (int k = 0; k < (int)HIL_SAMPLE_FRAMES; ++k)
        if (k != skip) push(r, &f[k]);
}

static void asm_rig_init(asm_rig *r) {
    memset(r, 0, sizeof *r);
    hil_asm_reset(&r->a);
}

static void test_consecutive_sets_complete_once_each_and_count_nothing_lost(void **state) {
    (void)state;
    asm_rig r;
    asm_rig_init(&r);
    for (int s = 250; s < 250 + 20; ++s) push_set(&r, (uint8_t)s, -1); /* across the wrap */
    assert_int_equal(r.completed, 20);
    assert_int_equal(r.c.sets_ok, 20);
    assert_int_equal(r.got.encoder[0], (uint8_t)(250 + 19));
    assert_int_equal(r.c.ticks_missed + r.c.frames_lost + r.c.frames_late + r.c.frames_bad, 0);
}

static void test_a_missing_frame_abandons_its_set_when_the_next_set_starts(void **state) {
    (void)state;
    asm_rig r;
    asm_rig_init(&r);
    push_set(&r, 10, -1);
    push_set(&r, 11, 3); /* DIFF_ACCEL of set 11 lost */
    assert_int_equal(r.completed, 1);
    push_set(&r, 12, -1);
    assert_int_equal(r.completed, 2);
    assert_int_equal(r.got.encoder[0], 12);
    assert_int_equal(r.c.ticks_missed, 1);
    assert_int_equal(r.c.frames_lost, 1);
    assert_int_equal(r.c.frames_late, 0);
}

static void test_skipped_seqs_count_every_set_and_frame_they_lost(void **state) {
    (void)state;
    asm_rig r;
    asm_rig_init(&r);
    push_set(&r, 100, -1);
    push_set(&r, 104, -1); /* 101, 102, 103 never came */
    assert_int_equal(r.c.ticks_missed, 3);
    assert_int_equal(r.c.frames_lost, 3 * HIL_SAMPLE_FRAMES);
    assert_int_equal(r.completed, 2);
}

static void test_a_frame_delayed_past_its_set_is_late_and_dropped(void **state) {
    (void)state;
    asm_rig r;
    asm_rig_init(&r);
    hil_frame held[HIL_SAMPLE_FRAMES];
    sample_frames(20, held);
    push_set(&r, 20, 0); /* PEND_GYRO of 20 held back */
    push_set(&r, 21, -1);
    push(&r, &held[0]); /* arrives a tick late */
    assert_int_equal(r.completed, 1);
    assert_int_equal(r.got.encoder[0], 21);
    assert_int_equal(r.c.frames_late, 1);
    assert_int_equal(r.c.ticks_missed, 1);
    assert_int_equal(r.c.frames_lost, 1);
    /* a repeat of a frame of the set already handed out is late too */
    hil_frame f[HIL_SAMPLE_FRAMES];
    sample_frames(21, f);
    push(&r, &f[6]);
    assert_int_equal(r.c.frames_late, 2);
    assert_int_equal(r.completed, 1);
}

static void test_malformed_sample_frames_are_bad_and_change_nothing(void **state) {
    (void)state;
    asm_rig r;
    asm_rig_init(&r);
    hil_frame f[HIL_SAMPLE_FRAMES];
    sample_frames(5, f);
    f[2].dlc = 6;
    push(&r, &f[2]);
    f[6].data[7] = HIL_CAN_VERSION + 1;
    push(&r, &f[6]);
    assert_int_equal(r.c.frames_bad, 2);
    push_set(&r, 5, -1);
    assert_int_equal(r.completed, 1);
}

/* ---- board ------------------------------------------------------------------------------ */

#define GCS_SYS 255
#define GCS_COMP 190

typedef struct {
    hil_board b;
    mavlink_status_t gcs_tx;
    uint32_t now_us;  /* board clock */
    uint8_t seq;
    hil_setpoint last_sp;
    int setpoints, plant_lost_setpoints;
    rc_params p;
} board_rig;

static void drain(board_rig *r) {
    hil_frame out[16];
    uint16_t n;
    while ((n = hil_board_poll(&r->b, r->now_us, out, 16)) > 0) {
        for (uint16_t k = 0; k < n; ++k) {
            if (out[k].id != HIL_ID_SETPOINT) continue;
            assert_int_equal(hil_unpack_setpoint(&out[k], &r->last_sp), 0);
            r->setpoints++;
            if (r->last_sp.flags & HIL_SP_PLANT_LOST) r->plant_lost_setpoints++;
        }
    }
}

/* One plant tick: a level, still sample set, then the board's answer; the clocks advance. */
static void plant_tick(board_rig *r) {
    rc_inputs in;
    memset(&in, 0, sizeof in);
    in.t_us = 1000000u + 10000u * r->seq;
    in.accel_diff[2] = in.accel_pend[2] = (int16_t)lround(r->p.accel_lsb_per_g);
    in.adc_pack_v = 700;
    in.adc_pack_i = 520;
    hil_frame f[HIL_SAMPLE_FRAMES];
    hil_pack_sample(&in, r->seq++, f);
    for (int k = 0; k < (int)HIL_SAMPLE_FRAMES; ++k) hil_board_rx(&r->b, &f[k], r->now_us);
    drain(r);
    r->now_us += 10000u;
}

static void send_mavlink(board_rig *r, const mavlink_message_t *m) {
    uint8_t buf[MAVLINK_MAX_PACKET_LEN];
    const uint16_t n = mavlink_msg_to_send_buffer(buf, m);
    for (uint16_t k = 0; k < n; k = (uint16_t)(k + 8u)) {
        hil_frame f;
        memset(&f, 0, sizeof f);
        f.id = HIL_ID_MAVLINK_UP;
        f.dlc = (uint8_t)((unsigned)(n - k) < 8u ? (unsigned)(n - k) : 8u);
        memcpy(f.data, &buf[k], f.dlc);
        hil_board_rx(&r->b, &f, r->now_us);
    }
}

static void send_arm(board_rig *r) {
    mavlink_command_long_t c;
    memset(&c, 0, sizeof c);
    c.target_system = 1;
    c.command = MAV_CMD_COMPONENT_ARM_DISARM;
    c.param1 = 1.0f;
    mavlink_message_t m;
    mavlink_msg_command_long_encode_status(GCS_SYS, GCS_COMP, &r->gcs_tx, &m, &c);
    send_mavlink(r, &m);
}

static void send_manual(board_rig *r, int16_t x) {
    mavlink_manual_control_t mc;
    memset(&mc, 0, sizeof mc);
    mc.target = 1;
    mc.x = x;
    mc.buttons = 1; /* dead-man held */
    mavlink_message_t m;
    mavlink_msg_manual_control_encode_status(GCS_SYS, GCS_COMP, &r->gcs_tx, &m, &mc);
    send_mavlink(r, &m);
}

static void board_rig_init(board_rig *r, uint32_t timeout_us) {
    memset(r, 0, sizeof *r);
    rc_params_default(&r->p);
    r->now_us = 5000000u;
    assert_int_equal(hil_board_init(&r->b, &r->p, 1, 1, timeout_us, r->now_us), 0);
}

/* Calibrated, armed, commanded forward, ticking. */
static void board_rig_arm(board_rig *r) {
    const int n_cal = (int)lround(r->p.calibration_s / r->p.tick_s) + 2;
    for (int k = 0; k < n_cal; ++k) plant_tick(r);
    assert_int_equal(r->b.core.mode, RC_MODE_DISARMED);
    send_arm(r);
    send_manual(r, 400);
    plant_tick(r);
    assert_int_equal(r->last_sp.mode, RC_MODE_ARMED);
}

static void test_board_answers_every_complete_set_with_its_seq(void **state) {
    (void)state;
    board_rig r;
    board_rig_init(&r, 30000u);
    for (int k = 0; k < 5; ++k) {
        plant_tick(&r);
        assert_int_equal(r.last_sp.seq, (uint8_t)(r.seq - 1u));
    }
    assert_int_equal(r.setpoints, 5);
    assert_int_equal(r.b.count.sets_ok, 5);
    assert_int_equal(r.last_sp.mode, RC_MODE_CALIBRATING);
}

static void test_board_refuses_a_plant_timeout_shorter_than_a_tick(void **state) {
    (void)state;
    hil_board b;
    rc_params p;
    rc_params_default(&p);
    assert_int_equal(hil_board_init(&b, &p, 1, 1, 5000u, 0u), -1);
}

static void test_lost_plant_zeroes_the_motors_disarms_and_needs_a_fresh_arm(void **state) {
    (void)state;
    board_rig r;
    const uint32_t timeout_us = 30000u;
    board_rig_init(&r, timeout_us);
    board_rig_arm(&r);
    for (int k = 0; k < 20; ++k) {
        send_manual(&r, 400);
        plant_tick(&r);
    }
    assert_int_equal(r.last_sp.mode, RC_MODE_ARMED);
    assert_true(r.last_sp.current_a[0] != 0.0f); /* driving */

    /* the plant goes quiet: within the timeout nothing changes, past it the motors go off */
    const uint32_t silent_from = r.now_us - 10000u; /* board clock of the last set */
    r.now_us = silent_from + timeout_us;
    drain(&r);
    assert_int_equal(r.b.count.plant_lost_events, 0);
    assert_int_equal(r.plant_lost_setpoints, 0);
    r.now_us = silent_from + timeout_us + 1000u;
    drain(&r);
    assert_int_equal(r.b.count.plant_lost_events, 1);
    assert_int_equal(r.plant_lost_setpoints, 1);
    assert_true(r.last_sp.current_a[0] == 0.0f && r.last_sp.current_a[1] == 0.0f);
    assert_int_equal(r.last_sp.mode, RC_MODE_DISARMED);
    /* zero setpoints keep coming every tick while it lasts, the event counts once */
    for (int k = 0; k < 5; ++k) {
        r.now_us += 10000u;
        drain(&r);
    }
    assert_int_equal(r.plant_lost_setpoints, 6);
    assert_int_equal(r.b.count.plant_lost_events, 1);

    /* the plant returns (any seq): ticks again, but stays disarmed under MANUAL_CONTROL */
    r.seq = (uint8_t)(r.seq + 77u);
    for (int k = 0; k < 10; ++k) {
        send_manual(&r, 400);
        plant_tick(&r);
        assert_int_equal(r.last_sp.flags & HIL_SP_PLANT_LOST, 0);
        assert_int_equal(r.last_sp.mode, RC_MODE_DISARMED);
        assert_true(r.last_sp.current_a[0] == 0.0f);
    }
    assert_int_equal(r.b.count.ticks_missed, 0); /* the reset assembler judged no gap */
    send_arm(&r);
    send_manual(&r, 400);
    plant_tick(&r);
    assert_int_equal(r.last_sp.mode, RC_MODE_ARMED);
}

static void test_board_streams_status_frames_at_10_hz_with_its_counters(void **state) {
    (void)state;
    board_rig r;
    board_rig_init(&r, 30000u);
    int status = 0;
    hil_frame out[16];
    for (int ms = 0; ms < 1000; ms += 5) {
        r.now_us += 5000u;
        uint16_t n;
        while ((n = hil_board_poll(&r.b, r.now_us, out, 16)) > 0)
            for (uint16_t k = 0; k < n; ++k) status += out[k].id == HIL_ID_STATUS_A;
    }
    assert_int_equal(status, 10);
}

static void test_unknown_ids_and_empty_tunnel_frames_are_bad(void **state) {
    (void)state;
    board_rig r;
    board_rig_init(&r, 30000u);
    hil_frame f;
    memset(&f, 0, sizeof f);
    f.id = 0x123;
    f.dlc = 8;
    hil_board_rx(&r.b, &f, r.now_us);
    f.id = HIL_ID_MAVLINK_UP;
    f.dlc = 0;
    hil_board_rx(&r.b, &f, r.now_us);
    assert_int_equal(r.b.count.frames_bad, 2);
    assert_int_equal(r.b.count.frames_rx, 2);
}

/* ---- slcan ------------------------------------------------------------------------------ */

static void test_slcan_commands_are_not_frames_and_malformed_lines_are_refused(void **state) {
    (void)state;
    hil_frame f;
    memset(&f, 0, sizeof f);
    f.id = 0x42;
    assert_int_equal(hil_slcan_parse("O", 1, &f), 0);
    assert_int_equal(hil_slcan_parse("S6", 2, &f), 0);
    assert_int_equal(hil_slcan_parse("", 0, &f), 0);
    assert_int_equal(f.id, 0x42);
    assert_int_equal(hil_slcan_parse("t10", 3, &f), -1);            /* cut short */
    assert_int_equal(hil_slcan_parse("t1012AB", 7, &f), -1);        /* dlc 2, one byte */
    assert_int_equal(hil_slcan_parse("t1019AABBCCDD", 13, &f), -1); /* dlc 9 */
    assert_int_equal(hil_slcan_parse("t10G1AA", 7, &f), -1);        /* not hex */
    assert_int_equal(hil_slcan_parse("t8001AA", 7, &f), -1);        /* beyond 11 bits */
    assert_int_equal(hil_slcan_parse("t1011aa", 7, &f), 1);         /* lower-case hex is fine */
    assert_int_equal(f.id, 0x101);
    assert_int_equal(f.data[0], 0xAA);
}

int main(void) {
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_every_golden_vector_packs_to_its_bytes_and_back),
        cmocka_unit_test(test_consecutive_sets_complete_once_each_and_count_nothing_lost),
        cmocka_unit_test(test_a_missing_frame_abandons_its_set_when_the_next_set_starts),
        cmocka_unit_test(test_skipped_seqs_count_every_set_and_frame_they_lost),
        cmocka_unit_test(test_a_frame_delayed_past_its_set_is_late_and_dropped),
        cmocka_unit_test(test_malformed_sample_frames_are_bad_and_change_nothing),
        cmocka_unit_test(test_board_answers_every_complete_set_with_its_seq),
        cmocka_unit_test(test_board_refuses_a_plant_timeout_shorter_than_a_tick),
        cmocka_unit_test(test_lost_plant_zeroes_the_motors_disarms_and_needs_a_fresh_arm),
        cmocka_unit_test(test_board_streams_status_frames_at_10_hz_with_its_counters),
        cmocka_unit_test(test_unknown_ids_and_empty_tunnel_frames_are_bad),
        cmocka_unit_test(test_slcan_commands_are_not_frames_and_malformed_lines_are_refused),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
