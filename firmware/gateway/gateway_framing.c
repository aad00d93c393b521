/* The gateway framing in C99: see gateway_framing.h and docs/gateway.md. */
#include "gateway_framing.h"

#include <string.h>

uint16_t gw_crc16(const uint8_t *data, size_t len, uint16_t crc) {
    /* CRC-16/MCRF4XX, as MAVLink's crc_accumulate: no table (the Nano has 2 KB of RAM) */
    for (size_t i = 0; i < len; i++) {
        uint8_t tmp = (uint8_t)(data[i] ^ (uint8_t)(crc & 0xFFu));
        tmp ^= (uint8_t)(tmp << 4);
        crc = (uint16_t)((crc >> 8) ^ ((uint16_t)tmp << 8) ^ ((uint16_t)tmp << 3) ^
                         ((uint16_t)tmp >> 4));
    }
    return crc;
}

size_t gw_cobs_encode(const uint8_t *raw, size_t len, uint8_t *out) {
    size_t code_at = 0, n = 1;
    uint8_t code = 1;
    for (size_t i = 0; i < len; i++) {
        if (raw[i] == 0) {
            out[code_at] = code;
            code_at = n++;
            code = 1;
            continue;
        }
        out[n++] = raw[i];
        if (++code == 0xFFu) {
            out[code_at] = code;
            code_at = n++;
            code = 1;
        }
    }
    out[code_at] = code;
    return n;
}

size_t gw_encode_frame(uint8_t type, uint8_t seq, const uint8_t *body, size_t body_len,
                       uint8_t *out) {
    uint8_t raw[GW_MAX_RAW];
    if (body_len + 4u > GW_MAX_RAW) return 0;
    raw[0] = type;
    raw[1] = seq;
    if (body_len) memcpy(raw + 2, body, body_len);
    uint16_t crc = gw_crc16(raw, body_len + 2u, 0xFFFFu);
    raw[body_len + 2u] = (uint8_t)(crc & 0xFFu);
    raw[body_len + 3u] = (uint8_t)(crc >> 8);
    size_t n = gw_cobs_encode(raw, body_len + 4u, out);
    out[n++] = 0;
    return n;
}

static void put32(uint8_t *p, uint32_t v) {
    p[0] = (uint8_t)v;
    p[1] = (uint8_t)(v >> 8);
    p[2] = (uint8_t)(v >> 16);
    p[3] = (uint8_t)(v >> 24);
}

static uint32_t get32(const uint8_t *p) {
    return (uint32_t)p[0] | (uint32_t)p[1] << 8 | (uint32_t)p[2] << 16 | (uint32_t)p[3] << 24;
}

void gw_status_pack(const gw_status *s, uint8_t out[GW_STATUS_LEN]) {
    out[0] = s->version;
    out[1] = s->flags;
    out[2] = s->max_payload;
    out[3] = s->queue_free_pct;
    out[4] = s->link_quality;
    out[5] = s->reserved;
    const uint32_t v[7] = {s->uptime_ms, s->rx_packets, s->tx_packets, s->retries,
                           s->max_rt,    s->fifo_drops, s->rx_overflows};
    for (int i = 0; i < 7; i++) put32(out + 6 + 4 * i, v[i]);
    out[34] = (uint8_t)s->host_bad_frames;
    out[35] = (uint8_t)(s->host_bad_frames >> 8);
}

int gw_status_unpack(const uint8_t *b, size_t len, gw_status *s) {
    if (len < GW_STATUS_LEN || b[0] < 1u) return -1;
    s->version = b[0];
    s->flags = b[1];
    s->max_payload = b[2];
    s->queue_free_pct = b[3];
    s->link_quality = b[4];
    s->reserved = b[5];
    s->uptime_ms = get32(b + 6);
    s->rx_packets = get32(b + 10);
    s->tx_packets = get32(b + 14);
    s->retries = get32(b + 18);
    s->max_rt = get32(b + 22);
    s->fifo_drops = get32(b + 26);
    s->rx_overflows = get32(b + 30);
    s->host_bad_frames = (uint16_t)(b[34] | b[35] << 8);
    return 0;
}

void gw_decoder_init(gw_decoder *d) { memset(d, 0, sizeof *d); }

uint16_t gw_decoder_bad_total(const gw_decoder *d) {
    uint16_t t = 0;
    for (int i = 0; i < GW_N_BAD; i++) t = (uint16_t)(t + d->bad[i]);
    return t;
}

/* COBS-decode d->buf[0..d->len) into d->raw; the decoded length, or -1. */
static int cobs_decode(gw_decoder *d) {
    size_t i = 0, n = 0, len = d->len;
    while (i < len) {
        uint8_t code = d->buf[i];
        if (code == 0 || i + code > len) return -1;
        for (size_t k = 1; k < code; k++) {
            if (n >= GW_MAX_RAW) return -1;
            d->raw[n++] = d->buf[i + k];
        }
        i += code;
        if (code < 0xFFu && i < len) {
            if (n >= GW_MAX_RAW) return -1;
            d->raw[n++] = 0;
        }
    }
    return (int)n;
}

static int end_frame(gw_decoder *d, gw_frame *out) {
    if (d->overflow) {
        d->overflow = 0;
        d->len = 0;
        return 0;
    }
    if (d->len == 0) return 0; /* an empty frame: a flush delimiter */
    int n = cobs_decode(d);
    d->len = 0;
    if (n < 0) {
        d->bad[GW_BAD_COBS]++;
        return 0;
    }
    if (n < 4) {
        d->bad[GW_TOO_SHORT]++;
        return 0;
    }
    uint16_t crc = (uint16_t)(d->raw[n - 2] | d->raw[n - 1] << 8);
    if (gw_crc16(d->raw, (size_t)n - 2u, 0xFFFFu) != crc) {
        d->bad[GW_BAD_CRC]++;
        return 0;
    }
    uint8_t type = d->raw[0], body_len = (uint8_t)(n - 4);
    if (type == GW_FRAME_PAYLOAD) {
        if (body_len < 1u || body_len > GW_MAX_PAYLOAD) {
            d->bad[GW_BAD_LENGTH]++;
            return 0;
        }
    } else if (type == GW_FRAME_STATUS) {
        if (body_len < GW_STATUS_LEN || d->raw[2] < 1u) {
            d->bad[GW_BAD_LENGTH]++;
            return 0;
        }
    } else {
        d->bad[GW_UNKNOWN_TYPE]++;
        return 0;
    }
    out->type = type;
    out->seq = d->raw[1];
    out->body = d->raw + 2;
    out->body_len = body_len;
    d->frames_ok++;
    return 1;
}

int gw_decoder_feed(gw_decoder *d, uint8_t byte, gw_frame *out) {
    if (byte == 0) return end_frame(d, out);
    if (d->overflow) return 0;
    if (d->len >= GW_MAX_ENCODED) {
        d->bad[GW_TOO_LONG]++;
        d->overflow = 1;
        d->len = 0;
        return 0;
    }
    d->buf[d->len++] = byte;
    return 0;
}
