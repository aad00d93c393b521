/* The USB radio gateway's serial framing (docs/gateway.md): the C mirror of
 * protocol/gateway_framing.py. Pure C99, no Arduino, no allocation: the firmware (gateway.c)
 * and the host cross-check (tests/test_serial_gateway_c.py) build the same file.
 *
 * Wire: COBS(type, seq, body..., crc_lo, crc_hi) 0x00, CRC-16/MCRF4XX over type..body.
 */
#ifndef GATEWAY_FRAMING_H
#define GATEWAY_FRAMING_H

#include <stddef.h>
#include <stdint.h>

#define GW_FRAME_PAYLOAD 0x01u  /* one NRF24 payload, 1..32 bytes, either way */
#define GW_FRAME_STATUS 0x02u   /* gw_status, gateway -> host */
#define GW_MAX_PAYLOAD 32u
#define GW_MAX_RAW 64u          /* type + seq + body + CRC */
#define GW_MAX_ENCODED (GW_MAX_RAW + 1u)
#define GW_MAX_WIRE (GW_MAX_ENCODED + 1u) /* with the delimiter */
#define GW_STATUS_LEN 36u
#define GW_STATUS_VERSION 1u
#define GW_FLAG_RADIO_OK 0x01u
#define GW_FLAG_ROLE_PTX 0x02u

/* FRAME_STATUS body, packed little endian in this order (GatewayStatus in Python). */
typedef struct {
    uint8_t version, flags, max_payload, queue_free_pct, link_quality, reserved;
    uint32_t uptime_ms, rx_packets, tx_packets, retries, max_rt, fifo_drops, rx_overflows;
    uint16_t host_bad_frames;
} gw_status;

uint16_t gw_crc16(const uint8_t *data, size_t len, uint16_t crc);

/* COBS of raw[0..len) into out (room for len + len/254 + 1); returns the encoded length. */
size_t gw_cobs_encode(const uint8_t *raw, size_t len, uint8_t *out);

/* One whole frame with its delimiter into out (GW_MAX_WIRE bytes); returns its length, 0 if
 * body_len is too long. */
size_t gw_encode_frame(uint8_t type, uint8_t seq, const uint8_t *body, size_t body_len,
                       uint8_t *out);

void gw_status_pack(const gw_status *s, uint8_t out[GW_STATUS_LEN]);
/* 0 on success; -1 when len < GW_STATUS_LEN or version 0. */
int gw_status_unpack(const uint8_t *body, size_t len, gw_status *s);

/* Why a frame was dropped (counters of gw_decoder). */
enum { GW_BAD_CRC, GW_BAD_COBS, GW_TOO_LONG, GW_TOO_SHORT, GW_BAD_LENGTH, GW_UNKNOWN_TYPE,
       GW_N_BAD };

typedef struct {
    uint8_t buf[GW_MAX_ENCODED];
    uint8_t raw[GW_MAX_RAW];
    uint8_t len;
    uint8_t overflow;
    uint16_t bad[GW_N_BAD];
    uint32_t frames_ok;
} gw_decoder;

typedef struct {
    uint8_t type, seq;
    const uint8_t *body; /* points into the decoder: valid until the next gw_decoder_feed */
    uint8_t body_len;
} gw_frame;

void gw_decoder_init(gw_decoder *d);
/* Feed one byte; 1 when it completed a valid frame (then *out is set), else 0. */
int gw_decoder_feed(gw_decoder *d, uint8_t byte, gw_frame *out);
/* All rejected frames so far (wraps at 2^16). */
uint16_t gw_decoder_bad_total(const gw_decoder *d);

#endif
