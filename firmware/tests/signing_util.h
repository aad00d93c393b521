/* Shared by the signing tests (test_link_signing.c, test_link_signing_defer.c): a calibrated
 * core with its link, a ground station's (or a stranger's) signer in the generated library, and
 * frame helpers. Static functions: each test program includes it once. */
#ifndef SIGNING_UTIL_H
#define SIGNING_UTIL_H

#include "rc_test_util.h"
#include "rover_link.h"
#include "signing_vectors.h"

typedef struct {
    rig r;
    rc_link link;
} bench;

/* Calibrated and disarmed, signing on with the vectors' key, our timestamp 0. */
static inline void bench_init(bench *b, int signing) {
    memset(b, 0, sizeof *b);
    rig_init(&b->r, NULL);
    rc_link_init(&b->link, 1, 1);
    if (signing) rc_link_signing_set(&b->link, SV_KEY, 1, 0);
    rig_calibrate(&b->r);
}

static inline void feed(bench *b, const uint8_t *frame, uint16_t n) {
    rc_link_rx(&b->link, &b->r.ctx, frame, n, b->r.in.t_us);
    rig_tick(&b->r);
}

#define FEED(b, v) feed((b), (v), (uint16_t)sizeof(v))

/* A ground station's (or a stranger's) signer in the generated library: key, link id 0. */
typedef struct {
    mavlink_signing_t signing;
    mavlink_status_t status;
    uint8_t sysid;
} signer;

static inline void signer_init(signer *g, const uint8_t key[32], uint8_t sysid, uint64_t ts) {
    memset(g, 0, sizeof *g);
    memcpy(g->signing.secret_key, key, 32);
    g->signing.flags = MAVLINK_SIGNING_FLAG_SIGN_OUTGOING;
    g->signing.timestamp = ts;
    g->status.signing = &g->signing;
    g->sysid = sysid;
}

/* A freshly signed MANUAL_CONTROL, x in counts, enable button held; returns its length. */
static inline uint16_t manual_frame(signer *g, int16_t x, uint8_t *buf) {
    mavlink_manual_control_t mc;
    memset(&mc, 0, sizeof mc);
    mc.target = 1;
    mc.x = x;
    mc.buttons = SB_MANUAL_BUTTON_ENABLE;
    mavlink_message_t m;
    mavlink_msg_manual_control_encode_status(g->sysid, 190, &g->status, &m, &mc);
    return mavlink_msg_to_send_buffer(buf, &m);
}

static inline uint16_t arm_frame(signer *g, uint8_t *buf) {
    mavlink_command_long_t c;
    memset(&c, 0, sizeof c);
    c.target_system = 1;
    c.target_component = 1;
    c.command = MAV_CMD_COMPONENT_ARM_DISARM;
    c.param1 = 1.0f;
    mavlink_message_t m;
    mavlink_msg_command_long_encode_status(g->sysid, 190, &g->status, &m, &c);
    return mavlink_msg_to_send_buffer(buf, &m);
}

static const uint8_t OTHER_KEY[32] = {9, 9, 9, 9, 9, 9, 9, 9, 9, 9, 9, 9, 9, 9, 9, 9,
                                      9, 9, 9, 9, 9, 9, 9, 9, 9, 9, 9, 9, 9, 9, 9, 9};

/* Signed frames in a transmit buffer (parsed with the library). */
static inline int signed_frames(const uint8_t *buf, uint16_t len) {
    mavlink_message_t rx, m;
    mavlink_status_t ps, out_st;
    memset(&ps, 0, sizeof ps);
    int n = 0;
    for (uint16_t k = 0; k < len; ++k)
        if (mavlink_frame_char_buffer(&rx, &ps, buf[k], &m, &out_st) == MAVLINK_FRAMING_OK)
            n += (m.incompat_flags & MAVLINK_IFLAG_SIGNED) != 0;
    return n;
}

#endif /* SIGNING_UTIL_H */
