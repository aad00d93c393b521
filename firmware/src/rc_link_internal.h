/* Internal to rc_link.c / rc_link_tx.c: the telemetry streams and their periods. */
#ifndef RC_LINK_INTERNAL_H
#define RC_LINK_INTERNAL_H

#include <stdint.h>

#include "rover_link.h"

enum rc_link_stream {
    RC_ST_HEARTBEAT, RC_ST_SYS_STATUS, RC_ST_BATTERY, RC_ST_ATTITUDE, RC_ST_IMU_PEND,
    RC_ST_IMU_DIFF, RC_ST_ENCODERS, RC_ST_MOTORS, RC_ST_PENDULUM, RC_ST_CONTROL
};

/* Stream periods, ms, in rc_link_stream order (the rates of protocol/telemetry.py):
 * HEARTBEAT, SYS_STATUS, BATTERY_STATUS 1 Hz; ATTITUDE 10 Hz; both IMUs and the encoders
 * 25 Hz; SB_MOTORS, SB_PENDULUM 10 Hz; SB_CONTROL 5 Hz. */
static const uint16_t RC_STREAM_PERIOD_MS[RC_LINK_STREAM_COUNT] = {
    1000, 1000, 1000, 100, 40, 40, 40, 100, 100, 200,
};

/* Sign m (packed unsigned, as the library's *_encode_status leaves it) in place at now_us:
 * sets MAVLINK_IFLAG_SIGNED, recomputes the CRC over the new header, fills the 13-byte
 * signature block with our link id, next timestamp and the SHA-256 signature (in rc_link.c,
 * the one translation unit with the SHA-256 code, rc_link_sha256.h). */
void rc_link_sign_msg(rc_link *link, mavlink_message_t *m, uint32_t now_us);

/* Deferred hashing (rc_link_signing_defer): m prepared for signing as rc_link_sign_msg does,
 * but packed into link->signing.tx_pend without its signature, which rc_link_signing_step
 * makes later. The caller has checked that tx_pend is free and m->len fits. */
void rc_link_sign_defer(rc_link *link, mavlink_message_t *m, uint32_t now_us);

#endif
