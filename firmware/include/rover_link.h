/*
 * rover_link: the core's radio side, MAVLink v2 (protocol/spherebench.xml) over a byte stream.
 *
 * In: the ground station's HEARTBEAT, MANUAL_CONTROL (x = speed, y = lateral angle, buttons),
 * COMMAND_LONG MAV_CMD_COMPONENT_ARM_DISARM, PARAM_REQUEST_LIST / PARAM_REQUEST_READ /
 * PARAM_SET on the rc_params table. Out: HEARTBEAT, SYS_STATUS, BATTERY_STATUS, ATTITUDE and
 * the SB_* sensor and estimate streams at the rates of RC_LINK_STREAMS (rc_link.c), plus
 * COMMAND_ACK and PARAM_VALUE replies.
 *
 * The platform moves bytes: rc_link_rx with whatever the radio received, rc_link_tx once per
 * control tick to collect what is due (it stops at the buffer's capacity; what did not fit is
 * sent on a later tick). No globals: the MAVLink parser and sequence state live in rc_link
 * (the generated library's *_status functions, never its channel tables).
 *
 * MAVLink v2 signing (docs/signing.md): off after rc_link_init. rc_link_signing_set turns it on
 * with a 32-byte secret key; from then on every frame received must carry a valid signature
 * (SHA-256 of key + header + payload + CRC + link id + timestamp, first 6 bytes) with a
 * timestamp newer than the last one accepted from its (sysid, compid, link id) stream, or it is
 * dropped unread and counted by reason (sign_unsigned, sign_bad, sign_replay); nothing passes
 * unsigned, HEARTBEAT included. A check costs ~3.2 ms on the Mega, so at most checks_per_tick
 * signed frames are checked per tick (all rc_link_rx calls with the same now_us; 1 after
 * rc_link_signing_set): of the frames beyond, one is held over and checked first on the next
 * rc_link_rx call of a later tick (a command before a MANUAL_CONTROL or HEARTBEAT, else the
 * newest), the others are dropped unchecked and counted (sign_skipped). Frames sent
 * are signed if low-rate (HEARTBEAT, SYS_STATUS, BATTERY_STATUS, COMMAND_ACK, PARAM_VALUE);
 * the 10-25 Hz ATTITUDE and SB_* streams only with sign_all (rc_link_signing_config); with a
 * budget, one a tick and none in a tick that checked a frame (the frame stays due). The
 * counters go out in SYS_STATUS errors_count1..4. The check is rc_link's own (the library's
 * parse-time check and signing code stay compiled out on the AVR, mavlink_avr.h), so host and
 * Mega behave alike. The Mega's flight loop hashes between its ticks instead
 * (rc_link_signing_defer, rc_link_signing_step).
 */
#ifndef ROVER_LINK_H
#define ROVER_LINK_H

#include <stdint.h>

#include "rover_core.h"
#include "spherebench/mavlink.h"

#ifdef __cplusplus
extern "C" {
#endif

#define RC_LINK_STREAM_COUNT 10
#define RC_LINK_SIGN_STREAMS 4  /* remote (sysid, compid, link id) streams remembered */
#define RC_LINK_KEY_LEN 32
/* Payload bytes a frame held over to the next tick may carry (COMMAND_LONG's 33, the longest
 * command we take); a longer frame over the budget is skipped. */
#define RC_LINK_HOLD_PAYLOAD 33
/* The longest payload of a frame the rover signs (BATTERY_STATUS, 54 B): deferred hashing
 * keeps one such frame, packed, until its signature is made (rc_link_signing_step). */
#define RC_LINK_TX_PEND_PAYLOAD 54
#define RC_LINK_TX_PEND_LEN (MAVLINK_NUM_NON_PAYLOAD_BYTES + RC_LINK_TX_PEND_PAYLOAD + \
                             MAVLINK_SIGNATURE_BLOCK_LEN)
/* A new stream is taken if its timestamp is at most this far behind ours (the MAVLink
 * spec's one minute), in 10 us units. */
#define RC_LINK_SIGN_NEW_STREAM_LIMIT 6000000u

/* Why rc_link_signing_check refused a frame (0: accepted). */
enum rc_link_sign_result {
    RC_SIGN_OK = 0,
    RC_SIGN_UNSIGNED = 1, /* no signature block */
    RC_SIGN_BAD = 2,      /* signature does not match our key */
    RC_SIGN_REPLAY = 3,   /* timestamp not newer than the stream's last, a new stream too far
                             behind, or no room for a new stream */
    RC_SIGN_SKIPPED = 4   /* signed, but not checked: this tick's checks_per_tick are used up */
};

/* Indexes of rc_link_counter. */
enum rc_link_counter_id {
    RC_LINK_FRAMES_OK, RC_LINK_FRAMES_BAD, RC_LINK_FRAMES_IGNORED, RC_LINK_SIGN_UNSIGNED,
    RC_LINK_SIGN_BAD, RC_LINK_SIGN_REPLAY, RC_LINK_SIGN_SKIPPED, RC_LINK_COUNTER_COUNT
};

typedef struct {
    uint64_t timestamp;         /* last accepted timestamp, 10 us units since 2015-01-01 */
    uint8_t sysid, compid, link_id, used;
    uint8_t pad[4];
} rc_link_sign_stream;

/* A signed frame that came over the tick's check budget, kept to be checked first on the
 * next tick (a compact copy of its mavlink_message_t). */
typedef struct {
    uint8_t used;
    uint8_t header[MAVLINK_NUM_HEADER_BYTES]; /* magic .. msgid, as in mavlink_message_t */
    uint8_t payload[RC_LINK_HOLD_PAYLOAD];
    uint8_t ck[2];
    uint8_t signature[MAVLINK_SIGNATURE_BLOCK_LEN];
} rc_link_held_frame;

typedef struct {
    uint8_t key[RC_LINK_KEY_LEN];
    uint64_t timestamp;         /* ours: 10 us units since 2015-01-01 UTC, never goes back */
    uint32_t clock_us;          /* now_us at which `timestamp` was last advanced */
    uint8_t enabled;
    uint8_t link_id;            /* written into every signature we send */
    uint8_t clock_set;          /* clock_us is valid */
    uint8_t checks_per_tick;    /* signature checks allowed per tick; 0: no limit */
    uint8_t sign_all;           /* 1: sign the high-rate streams too (default: low-rate only) */
    uint8_t checks_used;        /* checks made in the tick at check_tick_us */
    uint32_t check_tick_us;     /* now_us of the tick the checks were counted in */
    rc_link_sign_stream stream[RC_LINK_SIGN_STREAMS];
    rc_link_held_frame held;
    /* deferred hashing (rc_link_signing_defer): the job in progress and its SHA-256 state */
    uint8_t defer;              /* 1: no hashing in rc_link_rx/rc_link_tx, rc_link_signing_step */
    uint8_t job;                /* 0 none, 1 checking `held`, 2 signing `tx_pend` */
    uint8_t job_blocks;         /* SHA-256 blocks of the job done */
    uint8_t last_job;           /* the job done last: the other goes first when both wait */
    uint32_t job_state[8];      /* the SHA-256 chaining words after job_blocks blocks */
    uint8_t tx_pend_len;        /* 0: none; else the packed frame waiting for its signature */
    uint8_t tx_pend[RC_LINK_TX_PEND_LEN];
} rc_link_signing;

/* The receive framer's state (src/rc_link_framer.h). */
typedef struct {
    uint8_t state; /* where in the frame the next byte goes */
    uint8_t idx;   /* payload or signature bytes so far */
    uint8_t v1;    /* a MAVLink v1 frame */
    uint8_t bad;   /* its CRC failed (known after the CRC's first byte) */
    uint16_t crc;  /* CRC-16/MCRF4XX so far */
} rc_link_framer;

typedef struct {
    mavlink_message_t rx_msg; /* frame being parsed, and handed on from here when complete */
    rc_link_framer rx;        /* parser state */
    mavlink_status_t tx_status; /* outgoing sequence numbers */
    uint8_t system_id;          /* this rover's MAVLink system id */
    uint8_t component_id;
    uint8_t gcs_system_id;      /* 0 until a ground station's HEARTBEAT is seen */
    uint8_t arm_requested;      /* from the last MAV_CMD_COMPONENT_ARM_DISARM */
    uint8_t have_manual;        /* a MANUAL_CONTROL has arrived */
    uint8_t ack_pending;        /* a COMMAND_ACK is waiting to go out */
    uint8_t ack_result;         /* its MAV_RESULT */
    uint8_t ack_target_system, ack_target_component;
    uint8_t param_next;         /* next index of a PARAM_REQUEST_LIST stream; >= count: idle */
    int16_t param_single;       /* index of a requested/set parameter to send, -1: none */
    uint16_t ack_command;
    float speed_ref;            /* the last MANUAL_CONTROL's references */
    float steer_ref;            /* MANUAL_CONTROL y in steer units (rc_command.steer) */
    uint32_t last_gcs_heartbeat_us;
    uint32_t next_due_us[RC_LINK_STREAM_COUNT];
    uint32_t frames_ok;         /* frames received with a good CRC */
    uint32_t frames_bad;        /* CRC failures and bad frames */
    uint32_t frames_ignored;    /* good frames not addressed to us or not understood */
    uint32_t tx_deferred;       /* stream frames that found no room and waited */
    uint32_t sign_unsigned;     /* signing on: frames dropped for carrying no signature */
    uint32_t sign_bad;          /* ... for a signature not made with our key */
    uint32_t sign_replay;       /* ... for an old or repeated timestamp (RC_SIGN_REPLAY) */
    uint32_t sign_skipped;      /* ... unchecked: the tick's checks_per_tick were used up */
    rc_link_signing signing;
    float charge_mah;           /* pack charge drawn since boot, mAh (BATTERY_STATUS) */
    float shell_angle_rad;      /* integrated shell spin about the shaft (ATTITUDE pitch) */
    uint32_t last_tx_us;
    uint8_t tx_started;
    uint8_t kill_requested;     /* the command being delivered is a forced disarm */
    uint8_t pad[2];
} rc_link;

/* Reset the link state; sysid/compid are this rover's MAVLink ids. */
void rc_link_init(rc_link *link, uint8_t system_id, uint8_t component_id);

/* Parse received bytes at now_us and act on complete frames (commands go to the core). Call
 * it every tick, with n = 0 when nothing arrived: a frame held over the last tick's check
 * budget is checked on the first call of a later tick. */
void rc_link_rx(rc_link *link, rc_ctx *core, const uint8_t *data, uint16_t n, uint32_t now_us);

/* Write the frames due at now_us into buf (at most cap bytes, whole frames only); returns the
 * number of bytes written. `in` and `out` are this tick's samples and results. */
uint16_t rc_link_tx(rc_link *link, const rc_ctx *core, const rc_inputs *in, const rc_outputs *out,
                    uint8_t *buf, uint16_t cap, uint32_t now_us);

/* Number of entries in the parameter table, and the MAVLink name (16 chars, not necessarily
 * NUL-terminated) and value of entry i; returns 0 for i out of range. */
uint16_t rc_link_param_count(void);
int rc_link_param_get(const rc_ctx *core, uint16_t i, char name[16], float *value);

/* Turn signing on with a 32-byte secret key, our link id and our starting timestamp (10 us
 * units since 2015-01-01 00:00 UTC: the one saved at the last shutdown, or a clock's; 0 with
 * none, the first accepted frame then sets it). Forgets the remote streams. */
void rc_link_signing_set(rc_link *link, const uint8_t key[RC_LINK_KEY_LEN], uint8_t link_id,
                         uint64_t timestamp);

/* Signing options (after rc_link_signing_set, which sets 1 and 0): at most checks_per_tick
 * signature checks per tick (0: no limit, for hosts that can afford it); sign_all = 1 signs
 * every frame sent, 0 only the low-rate ones. */
void rc_link_signing_config(rc_link *link, uint8_t checks_per_tick, uint8_t sign_all);

/* Deferred hashing, for a loop whose tick cannot hold a whole SHA-256 (avr/main.c: a check or
 * a signature is two ~1.5 ms blocks, the armed tick ~7 ms of the Mega's 10 ms). With on = 1,
 * rc_link_rx and rc_link_tx hash nothing: a signed frame received is held (one, ranked as over
 * a budget; the others skipped and counted), a frame due signed is packed and kept (one; the
 * next waits, due). rc_link_signing_step does one SHA-256 block of that work per call, from the
 * idle time between ticks; a check and a signature each take two calls, the held frame and
 * the kept one taking turns when both wait. Call it after rc_link_signing_set, which turns it
 * off (as it resets all signing state). */
void rc_link_signing_defer(rc_link *link, uint8_t on);

/* One SHA-256 block of the deferred work (see rc_link_signing_defer) at now_us (the current
 * tick's time). A check that completes acts on its frame or counts it, like rc_link_rx would;
 * a signature that completes writes its whole signed frame into out (cap >= RC_LINK_TX_PEND_LEN
 * bytes) and returns its length, for the platform to send; otherwise 0. Returns 0 at once with
 * nothing to do, or with signing off or not deferred. */
uint16_t rc_link_signing_step(rc_link *link, rc_ctx *core, uint8_t *out, uint16_t cap,
                              uint32_t now_us);

/* Turn signing off (frames are taken unchecked and sent unsigned again); wipes the key. */
void rc_link_signing_off(rc_link *link);

/* Our signing timestamp at now_us (10 us units since 2015-01-01), e.g. to save at shutdown. */
uint64_t rc_link_signing_timestamp(rc_link *link, uint32_t now_us);

/* Whether frame m (as parsed, signature block included) passes the signing rules at now_us
 * (RC_SIGN_OK, which also records its timestamp), or why not. With signing off: RC_SIGN_OK. */
int rc_link_signing_check(rc_link *link, const mavlink_message_t *m, uint32_t now_us);

/* Counter `which` (enum rc_link_counter_id); 0 for an unknown index. */
uint32_t rc_link_counter(const rc_link *link, int which);

/* sizeof(rc_link), for loaders that treat it as opaque. */
uint32_t rc_link_sizeof(void);

#ifdef __cplusplus
}
#endif

#endif /* ROVER_LINK_H */
