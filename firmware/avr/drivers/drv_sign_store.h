/*
 * The MAVLink signing key and the signing timestamp in the ATmega2560's EEPROM
 * (docs/signing.md "Key provisioning", docs/drivers.md "Signing key and timestamp store").
 *
 * Layout (byte offsets in the 4 KB EEPROM; multi-byte values little endian):
 *   0    key record, 38 B: magic "SBK1" (4), the 32-byte key, CRC-16/CCITT-FALSE (poly 0x1021,
 *        init 0xFFFF, no reflection, no final xor) over magic + key (2). All 0xFF: no key
 *        (erased); anything else that does not check: a bad key. Either way signing stays off.
 *   64   timestamp ring: SIGN_STORE_SLOTS slots of 8 B. The record with sequence number s lives
 *        in slot s mod SIGN_STORE_SLOTS: timestamp (6 B, 10 us units since 2015-01-01 UTC),
 *        check (1 B: CRC-8, poly 0x07, init 0, over seq then the 6 timestamp bytes), seq (1 B).
 *        Bytes are written in that order, seq last: until the seq byte is written the slot
 *        still carries the sequence number of the oldest record in the ring, so a write torn
 *        by a power loss at any byte leaves the previous newest record the newest valid one.
 *   1088 end (the rest of the EEPROM is not used).
 * The newest valid record (sequence numbers compared modulo 256: the ring's window of at most
 * 128 consecutive numbers makes that unambiguous) is the boot's timestamp.
 *
 * Pure: record coding, the boot scan (through a byte reader), and the saver's state machine,
 * which hands out one byte write at a time (drv_sign_store_avr.c does one a tick: an EEPROM
 * byte takes ~3.4 ms, a tick is 10 ms, so the loop never waits for one).
 */
#ifndef DRV_SIGN_STORE_H
#define DRV_SIGN_STORE_H

#include <stdint.h>

#define SIGN_STORE_KEY_LEN 32u
#define SIGN_STORE_KEY_ADDR 0u
#define SIGN_STORE_KEY_RECORD_LEN 38u /* magic 4 + key 32 + CRC-16 2 */
#define SIGN_STORE_RING_ADDR 64u
#define SIGN_STORE_SLOT_LEN 8u
#define SIGN_STORE_SLOTS 128u /* divides 256, and at most 128: the seq window is unambiguous */
#define SIGN_STORE_END (SIGN_STORE_RING_ADDR + SIGN_STORE_SLOTS * SIGN_STORE_SLOT_LEN)
#define SIGN_STORE_TS_MAX 0xFFFFFFFFFFFFull /* 48 bits */

/* A save every 10 s, and one at every disarm (docs/signing.md: the wear arithmetic). */
#define SIGN_STORE_SAVE_INTERVAL_US 10000000ul
/* The boot starts signing from the newest record plus this (10 us units): the save interval
 * plus the 8 ticks (80 ms) a record takes to be written, so the start is at or beyond any
 * timestamp the rover's own clock reached before the power went. */
#define SIGN_STORE_BOOT_AHEAD ((SIGN_STORE_SAVE_INTERVAL_US + SIGN_STORE_SLOT_LEN * 10000ul) / 10u)

/* What the boot found at offset 0. */
enum sign_store_key_state {
    SIGN_KEY_NONE = 0, /* erased (all 0xFF): never provisioned; signing off */
    SIGN_KEY_OK = 1,   /* magic and CRC good: signing on with it */
    SIGN_KEY_BAD = 2   /* anything else (torn provisioning, another layout, all-zero key): off */
};

/* The store's state. Layout fixed for a reader of the AVR's RAM (avr/simavr_pty.c reads it by
 * the symbol rc_sign_store; avr-gcc packs it, no padding): version (1) first. */
typedef struct {
    uint8_t version;    /* 1 */
    uint8_t key_state;  /* enum sign_store_key_state */
    uint8_t have_ts;    /* a valid timestamp record exists (found at boot, or written since) */
    uint8_t boot_seq;   /* its sequence number */
    uint64_t boot_ts;   /* its timestamp, 10 us units */
    uint64_t saved_ts;  /* the newest timestamp completely written (boot_ts before the first) */
    uint16_t saves;     /* records completed since boot */
    uint8_t next_seq;   /* sequence number of the next record */
    uint8_t pos;        /* next byte of rec to write; SIGN_STORE_SLOT_LEN: idle */
    uint8_t pending;    /* a save was asked for while one was being written */
    uint8_t was_armed;  /* the mode at the last sign_store_due call */
    uint8_t pad[2];
    uint32_t last_save_us; /* now_us of the last save started */
    uint8_t rec[SIGN_STORE_SLOT_LEN]; /* the record being written */
} sign_store;

/* CRC-16/CCITT-FALSE of n bytes (the key record's check). */
uint16_t sign_store_crc16(const uint8_t *p, uint16_t n);

/* CRC-8 (poly 0x07, init 0) of n bytes (a timestamp record's check). */
uint8_t sign_store_crc8(const uint8_t *p, uint8_t n);

/* The 38-byte key record of key (what provisioning writes at offset 0). */
void sign_store_key_record(const uint8_t key[SIGN_STORE_KEY_LEN],
                           uint8_t rec[SIGN_STORE_KEY_RECORD_LEN]);

/* The key record's state; with SIGN_KEY_OK the key is copied to key. */
uint8_t sign_store_key_parse(const uint8_t rec[SIGN_STORE_KEY_RECORD_LEN],
                             uint8_t key[SIGN_STORE_KEY_LEN]);

/* The 8 bytes of the timestamp record (seq, ts), in write order. */
void sign_store_slot_record(uint8_t seq, uint64_t ts, uint8_t rec[SIGN_STORE_SLOT_LEN]);

/* 1 when rec is a valid record for ring slot `slot` (check good, seq mod SLOTS == slot, not
 * erased), with its seq and ts; 0 otherwise. */
uint8_t sign_store_slot_parse(const uint8_t rec[SIGN_STORE_SLOT_LEN], uint8_t slot, uint8_t *seq,
                              uint64_t *ts);

/* An EEPROM byte at addr (the platform's reader; ctx is the caller's). */
typedef uint8_t (*sign_store_read_fn)(void *ctx, uint16_t addr);

/* Boot: the key record (state in s->key_state, the key in key when SIGN_KEY_OK) and the newest
 * valid timestamp record; the saver idle, the next record after the newest (seq 0, slot 0 when
 * there is none). now_us: the boot's tick clock, from which the first periodic save counts. */
void sign_store_boot(sign_store *s, sign_store_read_fn read, void *ctx,
                     uint8_t key[SIGN_STORE_KEY_LEN], uint32_t now_us);

/* The timestamp to start signing from (rc_link_signing_set): the newest record's plus
 * SIGN_STORE_BOOT_AHEAD, 0 without a record. 10 us units. */
uint64_t sign_store_start_timestamp(const sign_store *s);

/* Called every tick with the tick's time and whether the core is armed: 1 when a save should
 * start now (the core was disarmed since the last call, SIGN_STORE_SAVE_INTERVAL_US passed
 * since the last save, or one was asked for while the last was being written), 0 otherwise. */
uint8_t sign_store_due(sign_store *s, uint32_t now_us, uint8_t armed);

/* Start saving ts (rc_link_signing_timestamp at now_us) as the next record; nothing is written
 * when ts is not newer than the last record (or is beyond 48 bits). Ignored while busy. */
void sign_store_save(sign_store *s, uint64_t ts, uint32_t now_us);

/* 1 while a record is being written. */
uint8_t sign_store_busy(const sign_store *s);

/* The next byte write of the record being saved (EEPROM address and value): 1, or 0 when idle.
 * The platform writes it (or finds the byte already holds it) and then calls
 * sign_store_written. */
uint8_t sign_store_next_write(const sign_store *s, uint16_t *addr, uint8_t *value);

/* The byte of sign_store_next_write has been written; after the record's last byte the record
 * is the newest (saved_ts, saves, next_seq). */
void sign_store_written(sign_store *s);

#endif /* DRV_SIGN_STORE_H */
