/* The link's MAVLink v2 signing (include/rover_link.h, docs/signing.md): frames signed by pymavlink
 * with a fixed key and timestamps (signing_vectors.h, made by tests/test_signing_vectors.py)
 * are obeyed; unsigned, wrongly signed, tampered and replayed ones are ignored and counted by
 * reason; the rover's own signed telemetry passes the generated library's signature check. */
#include "rc_test_util.h"
#include "rover_link.h"
#include "signing_vectors.h"
#include "signing_util.h"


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
    for (int f = 0; f < 5; ++f) { /* one frame a tick: the check budget is per tick */
        for (uint16_t k = 0; k < n[f]; ++k) {
            rc_link_rx(&b.link, &b.r.ctx, &v[f][k], 1, b.r.in.t_us);
        }
        rig_tick(&b.r);
    }
    assert_int_equal(b.r.out.mode, RC_MODE_ARMED);
    assert_counts(&b, 1, 1, 1);
}

/* The library's accept-unsigned hook of a ground station that takes the high-rate streams
 * unsigned (docs/signing.md), not HEARTBEAT, SYS_STATUS, BATTERY_STATUS, COMMAND_ACK,
 * PARAM_VALUE. */
static bool high_rate_unsigned_ok(const mavlink_status_t *status, uint32_t msgid) {
    (void)status;
    return msgid == MAVLINK_MSG_ID_ATTITUDE || (msgid >= 52500u && msgid < 52600u);
}

static int low_rate(uint32_t msgid) {
    return msgid == MAVLINK_MSG_ID_HEARTBEAT || msgid == MAVLINK_MSG_ID_SYS_STATUS ||
           msgid == MAVLINK_MSG_ID_BATTERY_STATUS || msgid == MAVLINK_MSG_ID_COMMAND_ACK ||
           msgid == MAVLINK_MSG_ID_PARAM_VALUE;
}

/* The rover's frames over 1.5 s, parsed by the generated library with its own signing check
 * on; sign_all as given. Every frame must pass; signed: the low-rate ones, or all. */
static void check_telemetry(int sign_all) {
    bench b;
    bench_init(&b, 1);
    /* sign_all is for a processor that can afford it: no budget (with one, the streams would
     * queue behind one signature a tick) */
    rc_link_signing_config(&b.link, sign_all ? 0 : 1, (uint8_t)sign_all);
    FEED(&b, SV_MANUAL_OK);
    FEED(&b, SV_MANUAL_UNSIGNED);
    FEED(&b, SV_ARM_OTHER_KEY);
    FEED(&b, SV_MANUAL_OK);
    b.link.param_next = 0; /* a parameter list too: PARAM_VALUE is low-rate, signed */
    mavlink_signing_t gs;
    memset(&gs, 0, sizeof gs);
    memcpy(gs.secret_key, SV_KEY, 32);
    if (!sign_all) gs.accept_unsigned_callback = high_rate_unsigned_ok;
    mavlink_signing_streams_t streams;
    memset(&streams, 0, sizeof streams);
    mavlink_message_t rx, m;
    mavlink_status_t st, out_st;
    memset(&st, 0, sizeof st);
    st.signing = &gs;
    st.signing_streams = &streams;
    int good = 0, bad = 0, sys_status = 0, signed_n = 0, unsigned_n = 0, params = 0;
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
                const int is_signed = (m.incompat_flags & MAVLINK_IFLAG_SIGNED) != 0;
                assert_int_equal(is_signed, sign_all || low_rate(m.msgid));
                signed_n += is_signed;
                unsigned_n += !is_signed;
                params += m.msgid == MAVLINK_MSG_ID_PARAM_VALUE;
                if (m.msgid == MAVLINK_MSG_ID_SYS_STATUS) {
                    mavlink_sys_status_t s;
                    mavlink_msg_sys_status_decode(&m, &s);
                    assert_int_equal(s.errors_count1, 1); /* unsigned */
                    assert_int_equal(s.errors_count2, 1); /* other key */
                    assert_int_equal(s.errors_count3, 1); /* SV_MANUAL_OK again */
                    assert_int_equal(s.errors_count4, 0); /* one frame a tick: none skipped */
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
    assert_int_equal(params, (int)rc_link_param_count());
    /* 1.5 s: 2 HEARTBEAT + 2 SYS_STATUS + 2 BATTERY_STATUS (1 Hz, first due within 1 s) and
     * the parameters signed; the 10-25 Hz streams (~140 frames/s) unsigned unless sign_all */
    if (sign_all) {
        assert_int_equal(unsigned_n, 0);
    } else {
        assert_true(signed_n <= 6 + (int)rc_link_param_count());
        assert_true(unsigned_n > 150);
    }
    assert_int_equal(streams.num_signing_streams, 1);
    assert_int_equal(streams.stream[0].link_id, 1);
}

static void test_low_rate_telemetry_is_signed_and_high_rate_is_not_by_default(void **state) {
    (void)state;
    check_telemetry(0);
}

static void test_with_sign_all_every_frame_is_signed_and_passes_the_librarys_check(void **st) {
    (void)st;
    check_telemetry(1);
}

/* --- The check budget: at most checks_per_tick signature checks per tick ----------------- */

/* Frames parsed since the counters were ok0, uns0, skip0 less those refused before a check
 * (unsigned, skipped): the checks made, plus the frame now held over, if any. */
static uint32_t checks_since(const rc_link *l, uint32_t ok0, uint32_t uns0, uint32_t skip0) {
    return (rc_link_counter(l, RC_LINK_FRAMES_OK) - ok0) -
           (rc_link_counter(l, RC_LINK_SIGN_UNSIGNED) - uns0) -
           (rc_link_counter(l, RC_LINK_SIGN_SKIPPED) - skip0);
}

/* Transmit shares the budget: a tick that checked a frame signs none, the others one at most
 * (a due HEARTBEAT, SYS_STATUS or BATTERY_STATUS waits a tick), and every low-rate frame
 * still goes out (2 s: 2 of each at 1 Hz). */
static void test_telemetry_signs_at_most_one_frame_a_tick_and_none_after_a_check(void **st) {
    (void)st;
    bench b;
    bench_init(&b, 1);
    signer gcs;
    signer_init(&gcs, SV_KEY, 255, SV_TS);
    mavlink_message_t rx, m;
    mavlink_status_t ps, out_st;
    memset(&ps, 0, sizeof ps);
    int low_rate_n = 0;
    for (int tick = 0; tick < 200; ++tick) {
        uint8_t up[40], buf[512];
        const int checked = tick % 2 == 0; /* our frame every other tick: half the ticks */
        if (checked) rc_link_rx(&b.link, &b.r.ctx, up, manual_frame(&gcs, 0, up), b.r.in.t_us);
        rc_tick(&b.r.ctx, &b.r.in, &b.r.out);
        const uint16_t len = rc_link_tx(&b.link, &b.r.ctx, &b.r.in, &b.r.out, buf, sizeof buf,
                                        b.r.in.t_us);
        b.r.in.t_us += b.r.tick_us;
        int signed_n = 0;
        for (uint16_t k = 0; k < len; ++k) {
            if (mavlink_frame_char_buffer(&rx, &ps, buf[k], &m, &out_st) == MAVLINK_FRAMING_OK) {
                signed_n += (m.incompat_flags & MAVLINK_IFLAG_SIGNED) != 0;
                low_rate_n += low_rate(m.msgid);
            }
        }
        assert_true(signed_n <= (checked ? 0 : 1));
    }
    assert_true(low_rate_n >= 6);
    assert_int_equal(rc_link_counter(&b.link, RC_LINK_SIGN_BAD), 0);
}

/* A burst of 10 strangers' frames and one of ours in one rx call, with a budget of n < 11: n
 * checks; of the other 11 - n, the last is held over and checked first on the next tick, the
 * rest skipped unchecked and counted. Ours is obeyed either way, a stranger's never. */
static void burst(int n, int ours_first) {
    bench b;
    bench_init(&b, 1);
    rc_link_signing_config(&b.link, (uint8_t)n, 0);
    signer gcs, stranger;
    signer_init(&gcs, SV_KEY, 255, SV_TS);
    signer_init(&stranger, OTHER_KEY, 255, SV_TS + 100u);
    uint8_t buf[11 * 40];
    uint16_t len = 0;
    if (ours_first) len = (uint16_t)(len + manual_frame(&gcs, 400, buf + len));
    for (int k = 0; k < 10; ++k) len = (uint16_t)(len + manual_frame(&stranger, -1000, buf + len));
    if (!ours_first) len = (uint16_t)(len + manual_frame(&gcs, 400, buf + len));
    feed(&b, buf, len);
    assert_int_equal(rc_link_counter(&b.link, RC_LINK_FRAMES_OK), 11);
    assert_int_equal(b.link.signing.held.used, 1);
    assert_int_equal(checks_since(&b.link, 0, 0, 0) - 1u, (uint32_t)n); /* 1: the held one */
    assert_int_equal(rc_link_counter(&b.link, RC_LINK_SIGN_SKIPPED), 10u - (uint32_t)n);
    assert_int_equal(rc_link_counter(&b.link, RC_LINK_SIGN_BAD),
                     (uint32_t)(ours_first ? n - 1 : n));
    assert_int_equal(b.link.have_manual, ours_first);
    /* the next tick, no new bytes: the held frame is checked */
    feed(&b, buf, 0);
    assert_int_equal(b.link.signing.held.used, 0);
    assert_int_equal(rc_link_counter(&b.link, RC_LINK_SIGN_BAD), (uint32_t)n);
    assert_int_equal(b.link.have_manual, 1);
    assert_near(b.link.speed_ref, 400 * 2.5 / 1000.0, 1e-6);
    assert_int_equal(rc_link_counter(&b.link, RC_LINK_SIGN_SKIPPED), 10u - (uint32_t)n);
}

static void test_a_burst_gets_at_most_the_ticks_checks_and_the_rest_is_counted(void **state) {
    (void)state;
    burst(1, 0);
    burst(1, 1);
    burst(3, 0);
    burst(10, 1);
}

/* Calls in the same tick (the ring wrapping) share its budget; the frame over it waits a tick;
 * unsigned frames cost no check and use none of the budget. */
static void test_calls_in_the_same_tick_share_the_budget_and_one_frame_waits(void **state) {
    (void)state;
    bench b;
    bench_init(&b, 1);
    signer gcs;
    signer_init(&gcs, SV_KEY, 255, SV_TS);
    uint8_t f[40];
    rc_link_rx(&b.link, &b.r.ctx, f, manual_frame(&gcs, 100, f), b.r.in.t_us);
    rc_link_rx(&b.link, &b.r.ctx, f, manual_frame(&gcs, 300, f), b.r.in.t_us);
    assert_near(b.link.speed_ref, 100 * 2.5 / 1000.0, 1e-6);
    rig_tick(&b.r);
    FEED(&b, SV_MANUAL_UNSIGNED); /* next tick: the held 300 first, then this one refused */
    assert_near(b.link.speed_ref, 300 * 2.5 / 1000.0, 1e-6);
    assert_counts(&b, 1, 0, 0);
    FEED(&b, SV_MANUAL_UNSIGNED);
    b.r.in.t_us -= b.r.tick_us; /* the same tick again: its budget is untouched */
    feed(&b, f, manual_frame(&gcs, 500, f));
    assert_near(b.link.speed_ref, 500 * 2.5 / 1000.0, 1e-6);
    assert_counts(&b, 2, 0, 0);
    assert_int_equal(rc_link_counter(&b.link, RC_LINK_SIGN_SKIPPED), 0);
}

/* A command over the budget is held in preference to a MANUAL_CONTROL (which a newer one
 * follows within 40 ms): arm + drive in one tick arms on the next. */
static void test_a_command_over_the_budget_waits_before_a_manual_control(void **state) {
    (void)state;
    bench b;
    bench_init(&b, 1);
    signer gcs;
    signer_init(&gcs, SV_KEY, 255, SV_TS);
    uint8_t buf[160];
    uint16_t len = manual_frame(&gcs, 400, buf);
    len = (uint16_t)(len + arm_frame(&gcs, buf + len));
    len = (uint16_t)(len + manual_frame(&gcs, 400, buf + len));
    feed(&b, buf, len);
    assert_int_equal(b.r.out.mode, RC_MODE_DISARMED);
    assert_int_equal(rc_link_counter(&b.link, RC_LINK_SIGN_SKIPPED), 1); /* the 2nd drive */
    feed(&b, buf, 0);
    assert_int_equal(b.r.out.mode, RC_MODE_ARMED);
}

/* Armed and driving, then a stranger floods 10 full-reverse frames a tick. Ours last in the
 * tick: held over and obeyed a tick late, the rover drives on. Ours first: crowded out (the
 * strangers' later frames take the hold), and the failsafe stops the rover. Either way no
 * tick checks more than one frame and no stranger's frame is obeyed. */
static void flood(int ours_first) {
    bench b;
    bench_init(&b, 1);
    signer gcs, stranger;
    signer_init(&gcs, SV_KEY, 255, SV_TS);
    signer_init(&stranger, OTHER_KEY, 255, SV_TS);
    uint8_t buf[11 * 60];
    feed(&b, buf, manual_frame(&gcs, 400, buf));
    feed(&b, buf, arm_frame(&gcs, buf));
    for (int t = 0; t < 20; ++t) feed(&b, buf, manual_frame(&gcs, 400, buf)); /* 0.2 s */
    assert_int_equal(b.r.out.mode, RC_MODE_ARMED);
    assert_true(b.r.out.speed_ref_mps > 0.0f);
    const int flood_ticks = rig_ticks_for(&b.r, 2.0 * b.r.p.failsafe_timeout_s + 3.0);
    int saw_failsafe = 0, last_armed = -1;
    for (int t = 0; t < flood_ticks; ++t) {
        uint16_t len = 0;
        if (ours_first) len = manual_frame(&gcs, 400, buf);
        for (int k = 0; k < 10; ++k) len = (uint16_t)(len + manual_frame(&stranger, -1000, buf + len));
        if (!ours_first) len = (uint16_t)(len + manual_frame(&gcs, 400, buf + len));
        const uint32_t ok0 = rc_link_counter(&b.link, RC_LINK_FRAMES_OK);
        const uint32_t uns0 = rc_link_counter(&b.link, RC_LINK_SIGN_UNSIGNED);
        const uint32_t skip0 = rc_link_counter(&b.link, RC_LINK_SIGN_SKIPPED);
        const int held0 = b.link.signing.held.used;
        feed(&b, buf, len);
        /* checks this tick: parsed - unsigned - skipped - (held now - held before) */
        const uint32_t checks = checks_since(&b.link, ok0, uns0, skip0) -
                                (uint32_t)(b.link.signing.held.used - held0);
        assert_true(checks <= 1u);
        assert_true(b.r.out.speed_ref_mps >= 0.0f);
        saw_failsafe |= b.r.out.mode == RC_MODE_FAILSAFE;
        if (b.r.out.mode == RC_MODE_ARMED) last_armed = t;
    }
    if (ours_first) {
        /* armed no longer than the failsafe timeout after the last command got through */
        assert_true(last_armed < rig_ticks_for(&b.r, b.r.p.failsafe_timeout_s) + 1);
        assert_true(saw_failsafe);
        assert_int_equal(b.r.out.mode, RC_MODE_DISARMED); /* braked, still: disarmed */
    } else {
        assert_false(saw_failsafe);
        assert_int_equal(b.r.out.mode, RC_MODE_ARMED);
        assert_near(b.link.speed_ref, 400 * 2.5 / 1000.0, 1e-6);
    }
    assert_int_equal(rc_link_counter(&b.link, RC_LINK_SIGN_REPLAY), 0);
}

static void test_a_steady_flood_never_passes_the_budget_and_ends_in_our_control_or_failsafe(
    void **state) {
    (void)state;
    flood(0);
    flood(1);
}

int main(void) {
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_frames_signed_with_our_key_are_obeyed),
        cmocka_unit_test(test_unsigned_and_wrongly_signed_commands_are_ignored_and_counted),
        cmocka_unit_test(test_replayed_and_older_frames_of_a_stream_are_refused),
        cmocka_unit_test(test_a_new_stream_is_taken_within_a_minute_behind_ours_not_beyond),
        cmocka_unit_test(test_with_signing_off_unsigned_and_signed_frames_are_taken_unchecked),
        cmocka_unit_test(test_frames_fed_byte_by_byte_are_checked_alike),
        cmocka_unit_test(test_low_rate_telemetry_is_signed_and_high_rate_is_not_by_default),
        cmocka_unit_test(test_with_sign_all_every_frame_is_signed_and_passes_the_librarys_check),
        cmocka_unit_test(test_telemetry_signs_at_most_one_frame_a_tick_and_none_after_a_check),
        cmocka_unit_test(test_a_burst_gets_at_most_the_ticks_checks_and_the_rest_is_counted),
        cmocka_unit_test(test_calls_in_the_same_tick_share_the_budget_and_one_frame_waits),
        cmocka_unit_test(test_a_command_over_the_budget_waits_before_a_manual_control),
        cmocka_unit_test(test_a_steady_flood_never_passes_the_budget_and_ends_in_our_control_or_failsafe),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
