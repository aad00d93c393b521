/* MAVLink framing for rc_link_rx, included by rc_link.c only: the generated library's
 * mavlink_frame_char_buffer state machine, byte for byte the same frames, CRC verdicts and
 * resynchronisation (firmware/tests/test_link_framer.c runs both on the same damaged streams),
 * without its bookkeeping.
 *
 * Why not the library's: on the ATmega2560 it costs 291 cycles a byte (simavr), mostly what it
 * does besides framing: a status copy on every byte and a 291-byte message copy on every frame,
 * for counters rc_link does not read. A flood at what the NRF24 can deliver (171 B a tick) then
 * cost 50 k cycles of the 160 k tick before any signature check (docs/signing.md). Here a frame is
 * parsed in place in link->rx_msg and handed on from there; the CRC is avr-libc's
 * _crc_ccitt_update on the AVR (the same CRC-16/MCRF4XX as the library's crc_accumulate, in
 * inline assembly), the library's on the host. */
#ifndef RC_LINK_FRAMER_H
#define RC_LINK_FRAMER_H

#include <stdint.h>
#include <string.h>

#include "rover_link.h"

#ifdef __AVR__
#include <util/crc16.h>
#define RC_CRC(crc, c) _crc_ccitt_update((crc), (c))
#else
static inline uint16_t rc_crc_x25(uint16_t crc, uint8_t c) {
    crc_accumulate(c, &crc);
    return crc;
}
#define RC_CRC(crc, c) rc_crc_x25((crc), (c))
#endif

enum {
    RC_FR_IDLE = 0,
    RC_FR_LEN,      /* STX seen */
    RC_FR_INCOMPAT, /* v2 */
    RC_FR_COMPAT,
    RC_FR_SEQ,
    RC_FR_SYSID,
    RC_FR_COMPID,
    RC_FR_MSGID0,
    RC_FR_MSGID1, /* v2 */
    RC_FR_MSGID2,
    RC_FR_PAYLOAD,
    RC_FR_CRC0,
    RC_FR_CRC1,
    RC_FR_SIGNATURE,
};

/* The frame's end after its payload: the CRC extra folded in, the short payload zero-filled
 * (MAVLink v2 trims trailing zeros). 0 when the id is not in the dialect: a bad CRC. */
static uint8_t rc_frame_payload_end(rc_link_framer *f, mavlink_message_t *m) {
    const mavlink_msg_entry_t *e = mavlink_get_msg_entry(m->msgid);
    if (e == NULL) return 0;
    f->crc = RC_CRC(f->crc, e->crc_extra);
    const uint8_t fill = e->max_msg_len < MAVLINK_MAX_PAYLOAD_LEN ? e->max_msg_len
                                                                   : MAVLINK_MAX_PAYLOAD_LEN;
    if (f->idx < fill) memset(&_MAV_PAYLOAD_NON_CONST(m)[f->idx], 0, (size_t)(fill - f->idx));
    return 1;
}

/* One received byte into the frame being parsed in m: MAVLINK_FRAMING_INCOMPLETE, or at the
 * frame's last byte MAVLINK_FRAMING_OK (m holds it, checksum and ck set) or
 * MAVLINK_FRAMING_BAD_CRC. */
static uint8_t rc_frame_byte(rc_link_framer *f, mavlink_message_t *m, uint8_t c) {
    switch (f->state) {
    case RC_FR_IDLE:
        if (c == MAVLINK_STX || c == MAVLINK_STX_MAVLINK1) {
            m->magic = c;
            m->len = 0;
            f->v1 = c == MAVLINK_STX_MAVLINK1;
            f->crc = X25_INIT_CRC;
            f->state = RC_FR_LEN;
        }
        break;
    case RC_FR_LEN:
        m->len = c;
        f->idx = 0;
        f->crc = RC_CRC(f->crc, c);
        if (f->v1) {
            m->incompat_flags = 0;
            m->compat_flags = 0;
            f->state = RC_FR_SEQ;
        } else {
            f->state = RC_FR_INCOMPAT;
        }
        break;
    case RC_FR_INCOMPAT:
        m->incompat_flags = c;
        if (c & ~MAVLINK_IFLAG_MASK) { /* a feature we do not know: not a frame for us */
            f->state = RC_FR_IDLE;
            break;
        }
        f->crc = RC_CRC(f->crc, c);
        f->state = RC_FR_COMPAT;
        break;
    case RC_FR_COMPAT:
        m->compat_flags = c;
        f->crc = RC_CRC(f->crc, c);
        f->state = RC_FR_SEQ;
        break;
    case RC_FR_SEQ:
        m->seq = c;
        f->crc = RC_CRC(f->crc, c);
        f->state = RC_FR_SYSID;
        break;
    case RC_FR_SYSID:
        m->sysid = c;
        f->crc = RC_CRC(f->crc, c);
        f->state = RC_FR_COMPID;
        break;
    case RC_FR_COMPID:
        m->compid = c;
        f->crc = RC_CRC(f->crc, c);
        f->state = RC_FR_MSGID0;
        break;
    case RC_FR_MSGID0:
        m->msgid = c;
        f->crc = RC_CRC(f->crc, c);
        f->state = f->v1 ? (m->len ? RC_FR_PAYLOAD : RC_FR_CRC0) : RC_FR_MSGID1;
        break;
    case RC_FR_MSGID1:
        m->msgid |= (uint32_t)c << 8;
        f->crc = RC_CRC(f->crc, c);
        f->state = RC_FR_MSGID2;
        break;
    case RC_FR_MSGID2:
        m->msgid |= (uint32_t)c << 16;
        f->crc = RC_CRC(f->crc, c);
        f->state = m->len ? RC_FR_PAYLOAD : RC_FR_CRC0;
        break;
    case RC_FR_PAYLOAD:
        _MAV_PAYLOAD_NON_CONST(m)[f->idx++] = (char)c;
        f->crc = RC_CRC(f->crc, c);
        if (f->idx == m->len) f->state = RC_FR_CRC0;
        break;
    case RC_FR_CRC0:
        /* bad: an id outside the dialect, or the low byte differs; the frame is still read
         * to its end, as the library does, so its bytes are not taken for a new start */
        f->bad = !rc_frame_payload_end(f, m) || c != (uint8_t)f->crc;
        m->ck[0] = c;
        f->state = RC_FR_CRC1;
        break;
    case RC_FR_CRC1:
        f->bad = f->bad || c != (uint8_t)(f->crc >> 8);
        m->ck[1] = c;
        m->checksum = f->crc;
        if (m->incompat_flags & MAVLINK_IFLAG_SIGNED) {
            f->idx = 0;
            f->state = RC_FR_SIGNATURE;
            break;
        }
        f->state = RC_FR_IDLE;
        return f->bad ? MAVLINK_FRAMING_BAD_CRC : MAVLINK_FRAMING_OK;
    case RC_FR_SIGNATURE:
        m->signature[f->idx++] = c;
        if (f->idx < MAVLINK_SIGNATURE_BLOCK_LEN) break;
        f->state = RC_FR_IDLE;
        return f->bad ? MAVLINK_FRAMING_BAD_CRC : MAVLINK_FRAMING_OK;
    default:
        f->state = RC_FR_IDLE;
        break;
    }
    return MAVLINK_FRAMING_INCOMPLETE;
}

#endif /* RC_LINK_FRAMER_H */
