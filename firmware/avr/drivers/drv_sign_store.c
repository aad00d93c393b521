/* Signing key and timestamp store: record coding, boot scan, saver (drv_sign_store.h). */
#include "drv_sign_store.h"

#include <string.h>

static const uint8_t MAGIC[4] = {'S', 'B', 'K', '1'};

uint16_t sign_store_crc16(const uint8_t *p, uint16_t n) {
    uint16_t crc = 0xFFFFu;
    while (n--) {
        crc ^= (uint16_t)((uint16_t)*p++ << 8);
        for (uint8_t b = 0; b < 8u; ++b) {
            crc = (crc & 0x8000u) ? (uint16_t)((crc << 1) ^ 0x1021u) : (uint16_t)(crc << 1);
        }
    }
    return crc;
}

uint8_t sign_store_crc8(const uint8_t *p, uint8_t n) {
    uint8_t crc = 0;
    while (n--) {
        crc ^= *p++;
        for (uint8_t b = 0; b < 8u; ++b) {
            crc = (crc & 0x80u) ? (uint8_t)((crc << 1) ^ 0x07u) : (uint8_t)(crc << 1);
        }
    }
    return crc;
}

void sign_store_key_record(const uint8_t key[SIGN_STORE_KEY_LEN],
                           uint8_t rec[SIGN_STORE_KEY_RECORD_LEN]) {
    memcpy(rec, MAGIC, sizeof MAGIC);
    memcpy(rec + sizeof MAGIC, key, SIGN_STORE_KEY_LEN);
    const uint16_t crc = sign_store_crc16(rec, sizeof MAGIC + SIGN_STORE_KEY_LEN);
    rec[SIGN_STORE_KEY_RECORD_LEN - 2u] = (uint8_t)crc;
    rec[SIGN_STORE_KEY_RECORD_LEN - 1u] = (uint8_t)(crc >> 8);
}

uint8_t sign_store_key_parse(const uint8_t rec[SIGN_STORE_KEY_RECORD_LEN],
                             uint8_t key[SIGN_STORE_KEY_LEN]) {
    uint8_t erased = 0xFFu, any_key = 0;
    for (uint8_t i = 0; i < SIGN_STORE_KEY_RECORD_LEN; ++i) erased &= rec[i];
    if (erased == 0xFFu) return SIGN_KEY_NONE;
    for (uint8_t i = 0; i < SIGN_STORE_KEY_LEN; ++i) any_key |= rec[sizeof MAGIC + i];
    const uint16_t crc = sign_store_crc16(rec, sizeof MAGIC + SIGN_STORE_KEY_LEN);
    if (memcmp(rec, MAGIC, sizeof MAGIC) != 0 || !any_key ||
        rec[SIGN_STORE_KEY_RECORD_LEN - 2u] != (uint8_t)crc ||
        rec[SIGN_STORE_KEY_RECORD_LEN - 1u] != (uint8_t)(crc >> 8)) {
        return SIGN_KEY_BAD; /* an all-zero key means "no signing" (common.xml SETUP_SIGNING) */
    }
    memcpy(key, rec + sizeof MAGIC, SIGN_STORE_KEY_LEN);
    return SIGN_KEY_OK;
}

/* CRC-8 over seq, then the 6 timestamp bytes. */
static uint8_t slot_check(uint8_t seq, const uint8_t ts[6]) {
    uint8_t b[7];
    b[0] = seq;
    memcpy(b + 1, ts, 6);
    return sign_store_crc8(b, sizeof b);
}

void sign_store_slot_record(uint8_t seq, uint64_t ts, uint8_t rec[SIGN_STORE_SLOT_LEN]) {
    for (uint8_t k = 0; k < 6u; ++k) rec[k] = (uint8_t)(ts >> (8u * k));
    rec[6] = slot_check(seq, rec);
    rec[7] = seq; /* written last: the commit */
}

uint8_t sign_store_slot_parse(const uint8_t rec[SIGN_STORE_SLOT_LEN], uint8_t slot, uint8_t *seq,
                              uint64_t *ts) {
    uint8_t erased = 0xFFu;
    for (uint8_t k = 0; k < SIGN_STORE_SLOT_LEN; ++k) erased &= rec[k];
    if (erased == 0xFFu || rec[7] % SIGN_STORE_SLOTS != slot || slot_check(rec[7], rec) != rec[6]) {
        return 0;
    }
    uint64_t t = 0;
    for (int8_t k = 5; k >= 0; --k) t = (t << 8) | rec[k];
    *seq = rec[7];
    *ts = t;
    return 1;
}

void sign_store_boot(sign_store *s, sign_store_read_fn read, void *ctx,
                     uint8_t key[SIGN_STORE_KEY_LEN], uint32_t now_us) {
    memset(s, 0, sizeof *s);
    s->version = 1u;
    s->pos = SIGN_STORE_SLOT_LEN;
    s->last_save_us = now_us;
    uint8_t rec[SIGN_STORE_KEY_RECORD_LEN];
    for (uint8_t i = 0; i < SIGN_STORE_KEY_RECORD_LEN; ++i) {
        rec[i] = read(ctx, (uint16_t)(SIGN_STORE_KEY_ADDR + i));
    }
    s->key_state = sign_store_key_parse(rec, key);
    memset(rec, 0, sizeof rec); /* no copy of the key left on the stack */
    for (uint16_t slot = 0; slot < SIGN_STORE_SLOTS; ++slot) {
        const uint16_t at = (uint16_t)(SIGN_STORE_RING_ADDR + slot * SIGN_STORE_SLOT_LEN);
        for (uint8_t k = 0; k < SIGN_STORE_SLOT_LEN; ++k) rec[k] = read(ctx, (uint16_t)(at + k));
        uint8_t seq;
        uint64_t ts;
        if (!sign_store_slot_parse(rec, (uint8_t)slot, &seq, &ts)) continue;
        /* serial-number order: within a window of < 128 numbers the difference's sign says */
        if (!s->have_ts || (int8_t)(uint8_t)(seq - s->boot_seq) > 0) {
            s->have_ts = 1u;
            s->boot_seq = seq;
            s->boot_ts = ts;
        }
    }
    s->saved_ts = s->boot_ts;
    s->next_seq = s->have_ts ? (uint8_t)(s->boot_seq + 1u) : 0u;
}

uint64_t sign_store_start_timestamp(const sign_store *s) {
    if (!s->have_ts) return 0;
    const uint64_t t = s->boot_ts + SIGN_STORE_BOOT_AHEAD;
    return t > SIGN_STORE_TS_MAX ? SIGN_STORE_TS_MAX : t;
}

uint8_t sign_store_busy(const sign_store *s) { return s->pos < SIGN_STORE_SLOT_LEN; }

uint8_t sign_store_due(sign_store *s, uint32_t now_us, uint8_t armed) {
    const uint8_t disarmed = s->was_armed && !armed;
    s->was_armed = armed ? 1u : 0u;
    if (disarmed || (uint32_t)(now_us - s->last_save_us) >= SIGN_STORE_SAVE_INTERVAL_US) {
        s->pending = 1u;
    }
    return s->pending && !sign_store_busy(s);
}

void sign_store_save(sign_store *s, uint64_t ts, uint32_t now_us) {
    if (sign_store_busy(s)) return;
    s->pending = 0;
    s->last_save_us = now_us;
    if (ts > SIGN_STORE_TS_MAX || (s->have_ts && ts <= s->saved_ts)) return;
    sign_store_slot_record(s->next_seq, ts, s->rec);
    s->pos = 0;
}

uint8_t sign_store_next_write(const sign_store *s, uint16_t *addr, uint8_t *value) {
    if (!sign_store_busy(s)) return 0;
    const uint8_t slot = (uint8_t)(s->next_seq % SIGN_STORE_SLOTS);
    *addr = (uint16_t)(SIGN_STORE_RING_ADDR + slot * SIGN_STORE_SLOT_LEN + s->pos);
    *value = s->rec[s->pos];
    return 1;
}

void sign_store_written(sign_store *s) {
    if (!sign_store_busy(s)) return;
    if (++s->pos < SIGN_STORE_SLOT_LEN) return;
    uint64_t t = 0;
    for (int8_t k = 5; k >= 0; --k) t = (t << 8) | s->rec[k];
    s->saved_ts = t;
    s->have_ts = 1u;
    s->next_seq++;
    s->saves++;
}
