/* The link's MAVLink v2 signing (include/rover_link.h, SIGNING.md): frames signed by pymavlink
 * with a fixed key and timestamps (signing_vectors.h, made by tests/test_signing_vectors.py)
 * are obeyed; unsigned, wrongly signed, tampered and replayed ones are ignored and counted by
 * reason; the rover's own signed telemetry passes the generated library's signature check. */
#include "rc_test_util.h"
#include "rover_link.h"
#include "signing_vectors.h"

typedef struct {
    rig r;
    rc_link link;
} bench;

/* Calibrated and disarmed, signing on with the vectors' key, our timestamp 0. */
static void bench_init(bench *b, int signing) {
    memset(b, 0, sizeof *b);
    rig_init(&b->r, NULL);
    rc_link_init(&b->link, 1, 1);
    if (signing) rc_link_signing_set(&b->link, SV_KEY, 1, 0);
    rig_calibrate(&b->r);
}

static void feed(bench *b, const uint8_t *frame, uint16_t n) {
    rc_link_rx(&b->link, &b->r.ctx, frame, n, b->r.in.t_us);
    rig_tick(&b->r);
}

#define FEED(b, v) feed((b), (v), (uint16_t)sizeof(v))

static void assert_counts(const bench *b, uint32_t unsigned_n, uint32_t bad, uint32_t replay) {
    assert_int_equal(rc_link_counter(&b->link, RC_LINK_SIGN_UNSIGNED), unsigned_n);
    assert_int_equal(rc_link_counter(&b->link, RC_LINK_SIGN_BAD), bad);
    assert_int_equal(rc_link_counter(&b->link, RC_LINK_SIGN_REPLAY), replay);
}

static void test_frames_signed_with_our_key_are_obeyed(void **state) {
    (void)state;
    bench b;
    bench_init(&b, 1);
    FEED(&b, SV_MANUAL_OK);
    FEED(&b, SV_ARM_OK);
    assert_int_equal(b.r.out.mode, RC_MODE_ARMED);
    assert_near(b.link.speed_ref, SV_SPEED_COUNTS * 2.5 / 1000.0, 1e-6);
    assert_counts(&b, 0, 0, 0);
    /* our timestamp has caught up with the ground station's */
    assert_true(rc_link_signing_timestamp(&b.link, b.r.in.t_us) >= SV_TS + 1);
}

static void test_unsigned_and_wrongly_signed_commands_are_ignored_and_counted(void **state) {
    (void)state;
    bench b;
    bench_init(&b, 1);
    FEED(&b, SV_MANUAL_UNSIGNED);
    FEED(&b, SV_ARM_OTHER_KEY);
    FEED(&b, SV_MANUAL_OTHER_KEY);
    assert_int_equal(b.r.out.mode, RC_MODE_DISARMED);
    assert_int_equal(b.link.have_manual, 0);
    assert_counts(&b, 1, 2, 0);
    /* a frame changed after signing, its CRC made good again */
    FEED(&b, SV_MANUAL_OK);
    FEED(&b, SV_ARM_OK);
    const float ref = b.link.speed_ref;
    FEED(&b, SV_MANUAL_TAMPERED);
    assert_near(b.link.speed_ref, ref, 0.0);
    assert_counts(&b, 1, 3, 0);
    assert_int_equal(b.r.out.mode, RC_MODE_ARMED);
    /* all had a good CRC: none is a bad frame */
    assert_int_equal(rc_link_counter(&b.link, RC_LINK_FRAMES_BAD), 0);
    assert_int_equal(rc_link_counter(&b.link, RC_LINK_FRAMES_OK), 6);
}

static void test_replayed_and_older_frames_of_a_stream_are_refused(void **state) {
    (void)state;
    bench b;
    bench_init(&b, 1);
    FEED(&b, SV_MANUAL_OK);
    FEED(&b, SV_ARM_OK);
    FEED(&b, SV_MANUAL_OK); /* the very same frame again */
    FEED(&b, SV_ARM_OK);
    FEED(&b, SV_MANUAL_OLDER); /* recorded before SV_MANUAL_OK: full reverse */
    assert_counts(&b, 0, 0, 3);
    assert_true(b.link.speed_ref > 0.0f);
}

static void test_a_new_stream_is_taken_within_a_minute_behind_ours_not_beyond(void **state) {
    (void)state;
    bench b;
    bench_init(&b, 1);
    FEED(&b, SV_MANUAL_OK);
    FEED(&b, SV_ARM_OK); /* ours: >= SV_TS + 1 */
    FEED(&b, SV_NEW_STREAM_70S);
    assert_counts(&b, 0, 0, 1);
    FEED(&b, SV_NEW_STREAM_50S);
    assert_counts(&b, 0, 0, 1);
    assert_int_equal(b.link.signing.stream[1].sysid, 77);
}

static void test_with_signing_off_unsigned_and_signed_frames_are_taken_unchecked(void **state) {
    (void)state;
    bench b;
    bench_init(&b, 0);
    FEED(&b, SV_MANUAL_OTHER_KEY); /* a signature we cannot check: taken, as before signing */
    assert_near(b.link.speed_ref, -2.5, 1e-6);
    FEED(&b, SV_MANUAL_UNSIGNED);
    FEED(&b, SV_ARM_OK);
    assert_int_equal(b.r.out.mode, RC_MODE_ARMED);
    assert_counts(&b, 0, 0, 0);
    /* on, then off again: back to taking everything */
    rc_link_signing_set(&b.link, SV_KEY, 1, 0);
    FEED(&b, SV_MANUAL_UNSIGNED);
    assert_counts(&b, 1, 0, 0);
    rc_link_signing_off(&b.link);
    FEED(&b, SV_MANUAL_OLDER);
    assert_near(b.link.speed_ref, -2.5, 1e-6);
}

static void test_frames_fed_byte_by_byte_are_checked_alike(void **state) {
    (void)state;
    bench b;
    bench_init(&b, 1);
    const uint8_t *v[] = {SV_MANUAL_UNSIGNED, SV_MANUAL_OK, SV_ARM_OTHER_KEY, SV_ARM_OK,
                          SV_MANUAL_OK};
    const uint16_t n[] = {sizeof SV_MANUAL_UNSIGNED, sizeof SV_MANUAL_OK, sizeof SV_ARM_OTHER_KEY,
                          sizeof SV_ARM_OK, sizeof SV_MANUAL_OK};
    for (int f = 0; f < 5; ++f) {
        for (uint16_t k = 0; k < n[f]; ++k) {
            rc_link_rx(&b.link, &b.r.ctx, &v[f][k], 1, b.r.in.t_us);
        }
    }
    rig_tick(&b.r);
    assert_int_equal(b.r.out.mode, RC_MODE_ARMED);
    assert_counts(&b, 1, 1, 1);
}

/* The rover's frames, parsed by the generated library with its own signing check on. */
static void test_telemetry_is_signed_and_passes_the_librarys_check(void **state) {
    (void)state;
    bench b;
    bench_init(&b, 1);
    FEED(&b, SV_MANUAL_OK);
    FEED(&b, SV_MANUAL_UNSIGNED);
    FEED(&b, SV_ARM_OTHER_KEY);
    FEED(&b, SV_MANUAL_OK);
    mavlink_signing_t gs;
    memset(&gs, 0, sizeof gs);
    memcpy(gs.secret_key, SV_KEY, 32);
    mavlink_signing_streams_t streams;
    memset(&streams, 0, sizeof streams);
    mavlink_message_t rx, m;
    mavlink_status_t st, out_st;
    memset(&st, 0, sizeof st);
    st.signing = &gs;
    st.signing_streams = &streams;
    int good = 0, bad = 0, sys_status = 0;
    for (int tick = 0; tick < 150; ++tick) {
        uint8_t buf[512];
        rc_tick(&b.r.ctx, &b.r.in, &b.r.out);
        const uint16_t len = rc_link_tx(&b.link, &b.r.ctx, &b.r.in, &b.r.out, buf, sizeof buf,
                                        b.r.in.t_us);
        b.r.in.t_us += b.r.tick_us;
        for (uint16_t k = 0; k < len; ++k) {
            const uint8_t r = mavlink_frame_char_buffer(&rx, &st, buf[k], &m, &out_st);
            if (r == MAVLINK_FRAMING_OK) {
                good++;
                assert_true(m.incompat_flags & MAVLINK_IFLAG_SIGNED);
                if (m.msgid == MAVLINK_MSG_ID_SYS_STATUS) {
                    mavlink_sys_status_t s;
                    mavlink_msg_sys_status_decode(&m, &s);
                    assert_int_equal(s.errors_count1, 1); /* unsigned */
                    assert_int_equal(s.errors_count2, 1); /* other key */
                    assert_int_equal(s.errors_count3, 1); /* SV_MANUAL_OK again */
                    sys_status++;
                }
            } else if (r != MAVLINK_FRAMING_INCOMPLETE) {
                bad++;
            }
        }
    }
    assert_true(good > 100);
    assert_int_equal(bad, 0);
    assert_true(sys_status >= 1);
    assert_int_equal(streams.num_signing_streams, 1);
    assert_int_equal(streams.stream[0].link_id, 1);
}

int main(void) {
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_frames_signed_with_our_key_are_obeyed),
        cmocka_unit_test(test_unsigned_and_wrongly_signed_commands_are_ignored_and_counted),
        cmocka_unit_test(test_replayed_and_older_frames_of_a_stream_are_refused),
        cmocka_unit_test(test_a_new_stream_is_taken_within_a_minute_behind_ours_not_beyond),
        cmocka_unit_test(test_with_signing_off_unsigned_and_signed_frames_are_taken_unchecked),
        cmocka_unit_test(test_frames_fed_byte_by_byte_are_checked_alike),
        cmocka_unit_test(test_telemetry_is_signed_and_passes_the_librarys_check),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
