/* Deferred hashing (rc_link_signing_defer, rc_link_signing_step; docs/signing.md): the Mega's
 * flight loop hashes nothing inside its tick; one SHA-256 block per step from the idle time between
 * ticks. The same rules as in-tick checking: ours obeyed (two steps later), a stranger's and
 * replays refused and counted, the rover's signed telemetry passes the library's own check,
 * and the held frame and the frame kept for signing take turns. */
#include "signing_util.h"

#define STEP_CAP RC_LINK_TX_PEND_LEN

/* Steps until there is nothing left to do (at most `max`); the signed frames they complete
 * are appended to out (if given). Returns the steps that did a block. */
static int drain(bench *b, int max, uint8_t *out, uint16_t *out_len) {
    int n = 0;
    uint8_t frame[STEP_CAP];
    for (; n < max; ++n) {
        const rc_link_signing *s = &b->link.signing;
        if (!s->job && !s->held.used && !s->tx_pend_len) break;
        const uint16_t len = rc_link_signing_step(&b->link, &b->r.ctx, frame, sizeof frame,
                                                  b->r.in.t_us);
        if (len && out) {
            memcpy(out + *out_len, frame, len);
            *out_len = (uint16_t)(*out_len + len);
        }
    }
    return n;
}

static void bench_defer(bench *b) {
    bench_init(b, 1);
    rc_link_signing_defer(&b->link, 1);
}

static void test_our_frames_are_obeyed_two_steps_later_and_nothing_is_hashed_in_rx(void **st) {
    (void)st;
    bench b;
    bench_defer(&b);
    FEED(&b, SV_MANUAL_OK);
    assert_int_equal(b.link.have_manual, 0); /* held, not checked in rc_link_rx */
    assert_int_equal(rc_link_signing_step(&b.link, &b.r.ctx, NULL, 0, b.r.in.t_us), 0);
    assert_int_equal(b.link.have_manual, 0); /* one block done */
    assert_int_equal(rc_link_signing_step(&b.link, &b.r.ctx, NULL, 0, b.r.in.t_us), 0);
    assert_int_equal(b.link.have_manual, 1);
    assert_near(b.link.speed_ref, SV_SPEED_COUNTS * 2.5 / 1000.0, 1e-6);
    FEED(&b, SV_ARM_OK);
    assert_int_equal(drain(&b, 10, NULL, NULL), 2);
    rig_tick(&b.r);
    assert_int_equal(b.r.out.mode, RC_MODE_ARMED);
    /* nothing to do: a step returns at once */
    assert_int_equal(drain(&b, 10, NULL, NULL), 0);
    assert_int_equal(rc_link_counter(&b.link, RC_LINK_SIGN_BAD), 0);
}

static void test_strangers_unsigned_and_replayed_frames_are_refused_and_counted(void **st) {
    (void)st;
    bench b;
    bench_defer(&b);
    FEED(&b, SV_MANUAL_UNSIGNED); /* no hash needed: refused in rc_link_rx */
    assert_int_equal(rc_link_counter(&b.link, RC_LINK_SIGN_UNSIGNED), 1);
    assert_int_equal(b.link.signing.held.used, 0);
    FEED(&b, SV_ARM_OTHER_KEY);
    drain(&b, 10, NULL, NULL);
    FEED(&b, SV_MANUAL_OTHER_KEY);
    drain(&b, 10, NULL, NULL);
    assert_int_equal(rc_link_counter(&b.link, RC_LINK_SIGN_BAD), 2);
    assert_int_equal(b.link.have_manual, 0);
    FEED(&b, SV_MANUAL_OK);
    drain(&b, 10, NULL, NULL);
    FEED(&b, SV_MANUAL_OK); /* the same frame again */
    drain(&b, 10, NULL, NULL);
    FEED(&b, SV_MANUAL_OLDER);
    drain(&b, 10, NULL, NULL);
    assert_int_equal(rc_link_counter(&b.link, RC_LINK_SIGN_REPLAY), 2);
    rig_tick(&b.r);
    assert_int_equal(b.r.out.mode, RC_MODE_DISARMED);
}

/* Telemetry: rc_link_tx writes no signed frame itself; the low-rate frames come out of the
 * steps, signed, and pass the generated library's check with our key; every low-rate stream
 * keeps its 1 Hz with two steps a tick. */
static void test_signed_telemetry_comes_out_of_the_steps_and_passes_the_librarys_check(void **st) {
    (void)st;
    bench b;
    bench_defer(&b);
    mavlink_signing_t verify;
    memset(&verify, 0, sizeof verify);
    memcpy(verify.secret_key, SV_KEY, 32);
    mavlink_signing_streams_t streams;
    memset(&streams, 0, sizeof streams);
    mavlink_status_t ps;
    memset(&ps, 0, sizeof ps);
    ps.signing = &verify;
    ps.signing_streams = &streams;
    mavlink_message_t rx, m;
    mavlink_status_t out_st;
    int by_id[3] = {0, 0, 0}; /* HEARTBEAT, SYS_STATUS, BATTERY_STATUS */
    for (int tick = 0; tick < 300; ++tick) { /* 3 s */
        uint8_t buf[512], stepped[4 * STEP_CAP];
        uint16_t n_step = 0;
        rc_tick(&b.r.ctx, &b.r.in, &b.r.out);
        const uint16_t len = rc_link_tx(&b.link, &b.r.ctx, &b.r.in, &b.r.out, buf, sizeof buf,
                                        b.r.in.t_us);
        assert_int_equal(signed_frames(buf, len), 0);
        for (int k = 0; k < 2; ++k) {
            uint8_t f[STEP_CAP];
            const uint16_t n = rc_link_signing_step(&b.link, &b.r.ctx, f, sizeof f, b.r.in.t_us);
            memcpy(stepped + n_step, f, n);
            n_step = (uint16_t)(n_step + n);
        }
        for (uint16_t k = 0; k < n_step; ++k) {
            const uint8_t r = mavlink_frame_char_buffer(&rx, &ps, stepped[k], &m, &out_st);
            assert_int_not_equal(r, MAVLINK_FRAMING_BAD_SIGNATURE);
            if (r != MAVLINK_FRAMING_OK) continue;
            assert_true(m.incompat_flags & MAVLINK_IFLAG_SIGNED);
            by_id[0] += m.msgid == MAVLINK_MSG_ID_HEARTBEAT;
            by_id[1] += m.msgid == MAVLINK_MSG_ID_SYS_STATUS;
            by_id[2] += m.msgid == MAVLINK_MSG_ID_BATTERY_STATUS;
        }
        b.r.in.t_us += b.r.tick_us;
    }
    for (int k = 0; k < 3; ++k) assert_in_range(by_id[k], 2, 4);
}

/* Our MANUAL_CONTROL every tick held and checked while a frame to sign waits too: they take
 * turns, so neither starves. A stranger's frame after ours in every tick takes the held slot
 * each time: ours is never obeyed (the failsafe then stops the rover, docs/signing.md). */
static void test_held_and_kept_frames_take_turns_and_a_stranger_last_in_each_tick_wins_the_slot(
    void **st) {
    (void)st;
    bench b;
    bench_defer(&b);
    signer gcs, stranger;
    signer_init(&gcs, SV_KEY, 255, SV_TS);
    signer_init(&stranger, OTHER_KEY, 255, SV_TS + 100u);
    int signed_out = 0;
    const uint32_t ok0 = rc_link_counter(&b.link, RC_LINK_FRAMES_OK);
    for (int tick = 0; tick < 200; ++tick) {
        uint8_t up[40], buf[512], f[STEP_CAP];
        rc_link_rx(&b.link, &b.r.ctx, up, manual_frame(&gcs, (int16_t)(tick + 1), up),
                   b.r.in.t_us);
        rc_tick(&b.r.ctx, &b.r.in, &b.r.out);
        (void)rc_link_tx(&b.link, &b.r.ctx, &b.r.in, &b.r.out, buf, sizeof buf, b.r.in.t_us);
        for (int k = 0; k < 2; ++k)
            signed_out += rc_link_signing_step(&b.link, &b.r.ctx, f, sizeof f, b.r.in.t_us) > 0;
        b.r.in.t_us += b.r.tick_us;
    }
    assert_true(b.link.have_manual);
    assert_true(b.link.speed_ref > 150 * 2.5 / 1000.0); /* a recent one of ours */
    assert_true(signed_out >= 5); /* 2 s of 3 low-rate streams at 1 Hz, less what waited */
    assert_int_equal(rc_link_counter(&b.link, RC_LINK_FRAMES_OK) - ok0, 200);
    /* now a stranger's frame after ours, every tick */
    const float ref = b.link.speed_ref;
    const uint32_t bad0 = rc_link_counter(&b.link, RC_LINK_SIGN_BAD);
    for (int tick = 0; tick < 50; ++tick) {
        uint8_t up[80];
        uint16_t n = manual_frame(&gcs, 900, up);
        n = (uint16_t)(n + manual_frame(&stranger, -900, up + n));
        rc_link_rx(&b.link, &b.r.ctx, up, n, b.r.in.t_us);
        for (int k = 0; k < 2; ++k) (void)rc_link_signing_step(&b.link, &b.r.ctx, NULL, 0, b.r.in.t_us);
        b.r.in.t_us += b.r.tick_us;
    }
    assert_near(b.link.speed_ref, ref, 0.0);
    assert_int_equal(rc_link_counter(&b.link, RC_LINK_SIGN_BAD) - bad0, 50);
    assert_true(rc_link_counter(&b.link, RC_LINK_SIGN_SKIPPED) >= 50);
}

int main(void) {
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_our_frames_are_obeyed_two_steps_later_and_nothing_is_hashed_in_rx),
        cmocka_unit_test(test_strangers_unsigned_and_replayed_frames_are_refused_and_counted),
        cmocka_unit_test(test_signed_telemetry_comes_out_of_the_steps_and_passes_the_librarys_check),
        cmocka_unit_test(test_held_and_kept_frames_take_turns_and_a_stranger_last_in_each_tick_wins_the_slot),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
