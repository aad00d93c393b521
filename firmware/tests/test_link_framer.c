/* rc_link's own MAVLink framer (src/rc_link_framer.h) against the generated library's
 * mavlink_frame_char_buffer, byte for byte on the same streams: frames of the dialect (v2
 * unsigned, v2 signed, v1, trailing-zero-trimmed payloads), an id outside the dialect, garbage
 * between frames, and frames damaged by bit flips, dropped and inserted bytes. Every byte must
 * give both the same verdict (incomplete, OK, bad CRC; but for one library quirk, below), and
 * every frame both take for OK the same header, payload (zero-filled as far as the library
 * fills it), CRC and signature. */
#include "rc_test_util.h"
#include "rover_link.h"
#include "rc_link_framer.h"

static uint32_t rng = 0x9e3779b9u;
static uint32_t next_u32(void) { /* xorshift32 */
    rng ^= rng << 13;
    rng ^= rng >> 17;
    rng ^= rng << 5;
    return rng;
}

/* One frame of the dialect packed by the library into out; returns its length. */
static uint16_t make_frame(uint8_t *out, mavlink_status_t *tx, mavlink_signing_t *signing) {
    mavlink_message_t m;
    const uint32_t kind = next_u32() % 5u;
    tx->flags = 0;
    tx->signing = NULL;
    const uint32_t variant = next_u32() % 3u; /* v2, v2 signed, v1 */
    if (variant == 1) tx->signing = signing;
    if (variant == 2) tx->flags |= MAVLINK_STATUS_FLAG_OUT_MAVLINK1;
    const uint8_t sys = (uint8_t)next_u32(), comp = (uint8_t)next_u32();
    switch (kind) {
    case 0: {
        mavlink_heartbeat_t hb = {.custom_mode = next_u32(), .type = 6, .base_mode = (uint8_t)next_u32()};
        mavlink_msg_heartbeat_encode_status(sys, comp, tx, &m, &hb);
        break;
    }
    case 1: { /* mostly zeros: v2 trims them */
        mavlink_manual_control_t mc;
        memset(&mc, 0, sizeof mc);
        mc.target = 1;
        if (next_u32() & 1u) mc.x = (int16_t)next_u32();
        mavlink_msg_manual_control_encode_status(sys, comp, tx, &m, &mc);
        break;
    }
    case 2: {
        mavlink_command_long_t c;
        memset(&c, 0, sizeof c);
        c.command = MAV_CMD_COMPONENT_ARM_DISARM;
        c.param1 = (float)(next_u32() & 1u);
        c.target_system = 1;
        mavlink_msg_command_long_encode_status(sys, comp, tx, &m, &c);
        break;
    }
    case 3: {
        mavlink_param_set_t p;
        memset(&p, 0, sizeof p);
        p.param_value = (float)next_u32();
        memcpy(p.param_id, "SPD_MAX", 7);
        mavlink_msg_param_set_encode_status(sys, comp, tx, &m, &p);
        break;
    }
    default: { /* a v2 frame whose id the dialect does not have: the library calls it a bad CRC */
        const uint8_t f[] = {0xFD, 3, 0, 0, (uint8_t)next_u32(), sys, comp, 0x56, 0x34, 0x12,
                             1, 2, 3, (uint8_t)next_u32(), (uint8_t)next_u32()};
        memcpy(out, f, sizeof f);
        return sizeof f;
    }
    }
    return mavlink_msg_to_send_buffer(out, &m);
}

static void damage(uint8_t *buf, uint16_t *n) {
    const uint32_t what = next_u32() % 8u;
    if (*n == 0) return;
    const uint16_t at = (uint16_t)(next_u32() % *n);
    if (what == 0) {
        buf[at] ^= (uint8_t)(1u << (next_u32() % 8u));
    } else if (what == 1) { /* drop a byte */
        memmove(&buf[at], &buf[at + 1], (size_t)(*n - at - 1));
        (*n)--;
    } else if (what == 2) { /* insert one, sometimes a start byte */
        memmove(&buf[at + 1], &buf[at], (size_t)(*n - at));
        buf[at] = (next_u32() & 1u) ? MAVLINK_STX : (uint8_t)next_u32();
        (*n)++;
    } /* else intact */
}

static void assert_same_frame(const mavlink_message_t *a, const mavlink_message_t *b) {
    assert_int_equal(a->magic, b->magic);
    assert_int_equal(a->len, b->len);
    assert_int_equal(a->incompat_flags, b->incompat_flags);
    assert_int_equal(a->compat_flags, b->compat_flags);
    assert_int_equal(a->seq, b->seq);
    assert_int_equal(a->sysid, b->sysid);
    assert_int_equal(a->compid, b->compid);
    assert_int_equal(a->msgid, b->msgid);
    assert_int_equal(a->checksum, b->checksum);
    assert_memory_equal(a->ck, b->ck, 2);
    const mavlink_msg_entry_t *e = mavlink_get_msg_entry(a->msgid);
    const uint8_t fill = e && e->max_msg_len > a->len ? e->max_msg_len : a->len;
    assert_memory_equal(_MAV_PAYLOAD(a), _MAV_PAYLOAD(b), fill);
    if (a->incompat_flags & MAVLINK_IFLAG_SIGNED)
        assert_memory_equal(a->signature, b->signature, MAVLINK_SIGNATURE_BLOCK_LEN);
}

static void test_framer_agrees_with_the_library_on_damaged_streams(void **state) {
    (void)state;
    static mavlink_message_t lib_rx, lib_out, ours; /* static: 291 B each */
    mavlink_status_t lib_status, lib_out_status, tx;
    rc_link_framer fr;
    memset(&lib_status, 0, sizeof lib_status);
    memset(&tx, 0, sizeof tx);
    memset(&fr, 0, sizeof fr);
    memset(&ours, 0xA5, sizeof ours); /* stale bytes must not show through the zero-fill */
    mavlink_signing_t signing;
    memset(&signing, 0, sizeof signing);
    signing.flags = MAVLINK_SIGNING_FLAG_SIGN_OUTGOING;
    signing.link_id = 3;
    signing.timestamp = 1234567;
    for (int k = 0; k < 32; ++k) signing.secret_key[k] = (uint8_t)(k * 7 + 1);
    uint32_t ok = 0, bad = 0, signed_ok = 0, v1_ok = 0;
    uint8_t buf[600];
    for (int f = 0; f < 20000; ++f) {
        uint16_t n = 0;
        const uint16_t garbage = (next_u32() % 4u == 0) ? (uint16_t)(next_u32() % 8u) : 0u;
        for (uint16_t g = 0; g < garbage; ++g) buf[n++] = (uint8_t)next_u32();
        uint16_t m = make_frame(&buf[n], &tx, &signing);
        if (next_u32() % 3u == 0) damage(&buf[n], &m);
        n = (uint16_t)(n + m);
        for (uint16_t i = 0; i < n; ++i) {
            const uint8_t r_lib = mavlink_frame_char_buffer(&lib_rx, &lib_status, buf[i], &lib_out,
                                                            &lib_out_status);
            const uint8_t r_ours = rc_frame_byte(&fr, &ours, buf[i]);
            /* The one difference, on purpose: the library reports a signed frame with a bad CRC
             * twice, at its CRC's last byte and again after its signature; ours once, at its
             * end (rc_link counted such frames twice before). */
            const int lib_early_bad = r_lib == MAVLINK_FRAMING_BAD_CRC &&
                                      lib_status.parse_state == MAVLINK_PARSE_STATE_SIGNATURE_WAIT_BAD_CRC;
            assert_int_equal(r_ours, lib_early_bad ? MAVLINK_FRAMING_INCOMPLETE : r_lib);
            if (r_ours == MAVLINK_FRAMING_OK) {
                assert_same_frame(&ours, &lib_out);
                ok++;
                signed_ok += (ours.incompat_flags & MAVLINK_IFLAG_SIGNED) != 0;
                v1_ok += ours.magic == MAVLINK_STX_MAVLINK1;
            } else if (r_ours == MAVLINK_FRAMING_BAD_CRC) {
                bad++;
            }
        }
    }
    /* the stream exercised every path */
    assert_true(ok > 10000);
    assert_true(bad > 1000);
    assert_true(signed_ok > 2000);
    assert_true(v1_ok > 2000);
}

int main(void) {
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_framer_agrees_with_the_library_on_damaged_streams),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
