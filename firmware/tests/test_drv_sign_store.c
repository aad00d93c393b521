/* Signing key and timestamp store (avr/drivers/drv_sign_store): the record formats against the
 * CRC catalogue's check values and their layout, every single-byte corruption refused, the boot
 * scan on an erased, provisioned and worn ring, the saver's one-byte-a-tick writes and its
 * triggers, and power lost at every byte of a write (and mid-byte, every value) never giving
 * the boot a wrong or older timestamp than before the write. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <string.h>

#include <cmocka.h>

#include "drv_sign_store.h"

#define EE_SIZE 4096u

static uint8_t ee_read(void *ctx, uint16_t addr) { return ((const uint8_t *)ctx)[addr]; }

static void ee_erase(uint8_t *ee) { memset(ee, 0xFF, EE_SIZE); }

static void boot(sign_store *s, uint8_t *ee, uint8_t key[SIGN_STORE_KEY_LEN]) {
    sign_store_boot(s, ee_read, ee, key, 0);
}

/* The saver's writes into ee until the record is complete: returns the writes made. */
static unsigned run_save(sign_store *s, uint8_t *ee) {
    unsigned n = 0;
    uint16_t a;
    uint8_t v;
    while (sign_store_next_write(s, &a, &v)) {
        assert_true(a >= SIGN_STORE_RING_ADDR && a < SIGN_STORE_END);
        ee[a] = v;
        sign_store_written(s);
        ++n;
    }
    return n;
}

static const uint8_t KEY[SIGN_STORE_KEY_LEN] = {
    0x5a, 0x01, 0x9c, 0x33, 0xe0, 0x47, 0x12, 0xff, 0x00, 0x81, 0x7e, 0x6d, 0x2b, 0xc4, 0x9a, 0x10,
    0x03, 0xbe, 0x58, 0x71, 0xaa, 0x0f, 0xd2, 0x64, 0x39, 0x8e, 0x15, 0xf7, 0x40, 0x22, 0xcb, 0x96};

static void test_crcs_match_the_catalogues_check_values(void **state) {
    (void)state;
    const uint8_t check[] = "123456789";
    /* reveng catalogue: CRC-16/IBM-3740 (CCITT-FALSE) check 0x29B1, CRC-8/SMBUS check 0xF4 */
    assert_int_equal(sign_store_crc16(check, 9), 0x29B1);
    assert_int_equal(sign_store_crc8(check, 9), 0xF4);
}

static void test_the_key_record_is_magic_key_and_crc_little_endian(void **state) {
    (void)state;
    uint8_t rec[SIGN_STORE_KEY_RECORD_LEN], key[SIGN_STORE_KEY_LEN];
    sign_store_key_record(KEY, rec);
    assert_memory_equal(rec, "SBK1", 4);
    assert_memory_equal(rec + 4, KEY, sizeof KEY);
    const uint16_t crc = sign_store_crc16(rec, 36);
    assert_int_equal(rec[36] | rec[37] << 8, crc);
    memset(key, 0, sizeof key);
    assert_int_equal(sign_store_key_parse(rec, key), SIGN_KEY_OK);
    assert_memory_equal(key, KEY, sizeof KEY);
}

static void test_an_erased_key_record_is_no_key_and_any_damage_a_bad_one(void **state) {
    (void)state;
    uint8_t rec[SIGN_STORE_KEY_RECORD_LEN], key[SIGN_STORE_KEY_LEN];
    memset(rec, 0xFF, sizeof rec);
    memset(key, 0xA5, sizeof key);
    assert_int_equal(sign_store_key_parse(rec, key), SIGN_KEY_NONE);
    for (unsigned i = 0; i < sizeof rec; ++i) {
        for (unsigned bit = 0; bit < 8; ++bit) {
            sign_store_key_record(KEY, rec);
            rec[i] ^= (uint8_t)(1u << bit);
            assert_int_equal(sign_store_key_parse(rec, key), SIGN_KEY_BAD);
        }
    }
    for (unsigned i = 0; i < sizeof key; ++i) assert_int_equal(key[i], 0xA5); /* untouched */
    /* provisioning torn after n bytes: the rest still erased */
    for (unsigned n = 1; n < sizeof rec; ++n) {
        uint8_t torn[SIGN_STORE_KEY_RECORD_LEN];
        sign_store_key_record(KEY, rec);
        memset(torn, 0xFF, sizeof torn);
        memcpy(torn, rec, n);
        assert_int_equal(sign_store_key_parse(torn, key), SIGN_KEY_BAD);
    }
    const uint8_t zero[SIGN_STORE_KEY_LEN] = {0};
    sign_store_key_record(zero, rec); /* a good CRC, but all zero means "no signing" */
    assert_int_equal(sign_store_key_parse(rec, key), SIGN_KEY_BAD);
}

static void test_a_timestamp_record_round_trips_and_refuses_every_single_byte_change(void **state) {
    (void)state;
    const uint64_t ts = 0xA1B2C3D4E5F6ull;
    uint8_t rec[SIGN_STORE_SLOT_LEN], seq;
    uint64_t got;
    sign_store_slot_record(200, ts, rec);
    /* timestamp little endian, then the check, then the sequence number */
    const uint8_t ts_le[6] = {0xF6, 0xE5, 0xD4, 0xC3, 0xB2, 0xA1};
    assert_memory_equal(rec, ts_le, 6);
    assert_int_equal(rec[7], 200);
    assert_true(sign_store_slot_parse(rec, 200 % SIGN_STORE_SLOTS, &seq, &got));
    assert_int_equal(seq, 200);
    assert_true(got == ts);
    assert_false(sign_store_slot_parse(rec, (200 + 1) % SIGN_STORE_SLOTS, &seq, &got));
    for (unsigned i = 0; i < sizeof rec; ++i) {
        for (unsigned v = 0; v < 256; ++v) {
            uint8_t bad[SIGN_STORE_SLOT_LEN];
            memcpy(bad, rec, sizeof bad);
            if (bad[i] == v) continue;
            bad[i] = (uint8_t)v;
            for (uint8_t slot = 0; slot < SIGN_STORE_SLOTS; ++slot) {
                assert_false(sign_store_slot_parse(bad, slot, &seq, &got));
            }
        }
    }
    uint8_t erased[SIGN_STORE_SLOT_LEN];
    memset(erased, 0xFF, sizeof erased);
    for (uint8_t slot = 0; slot < SIGN_STORE_SLOTS; ++slot) {
        assert_false(sign_store_slot_parse(erased, slot, &seq, &got));
    }
}

static void test_an_erased_eeprom_boots_without_key_or_timestamp(void **state) {
    (void)state;
    static uint8_t ee[EE_SIZE];
    uint8_t key[SIGN_STORE_KEY_LEN];
    sign_store s;
    ee_erase(ee);
    boot(&s, ee, key);
    assert_int_equal(s.version, 1);
    assert_int_equal(s.key_state, SIGN_KEY_NONE);
    assert_false(s.have_ts);
    assert_true(sign_store_start_timestamp(&s) == 0);
    assert_int_equal(s.next_seq, 0);
    assert_false(sign_store_busy(&s));
}

static void test_a_provisioned_eeprom_gives_the_key_and_starts_a_save_interval_ahead(void **state) {
    (void)state;
    static uint8_t ee[EE_SIZE];
    uint8_t key[SIGN_STORE_KEY_LEN];
    sign_store s;
    ee_erase(ee);
    sign_store_key_record(KEY, ee + SIGN_STORE_KEY_ADDR);
    const uint64_t t0 = 37600000000000ull;  /* ~2026 in 10 us units since 2015 */
    sign_store_slot_record(0, t0, ee + SIGN_STORE_RING_ADDR);
    boot(&s, ee, key);
    assert_int_equal(s.key_state, SIGN_KEY_OK);
    assert_memory_equal(key, KEY, sizeof KEY);
    assert_true(s.have_ts && s.boot_seq == 0 && s.boot_ts == t0);
    /* at least the save interval (10 us units) plus the 8 ticks a record takes */
    assert_true(sign_store_start_timestamp(&s) == t0 + SIGN_STORE_SAVE_INTERVAL_US / 10u + 8000u);
    assert_int_equal(s.next_seq, 1);
}

static void test_saves_come_every_interval_and_at_every_disarm_one_byte_at_a_time(void **state) {
    (void)state;
    static uint8_t ee[EE_SIZE];
    uint8_t key[SIGN_STORE_KEY_LEN];
    sign_store s;
    ee_erase(ee);
    sign_store_boot(&s, ee_read, ee, key, 5000u);
    uint32_t now = 5000u;
    unsigned due = 0;
    for (; now < 5000u + SIGN_STORE_SAVE_INTERVAL_US; now += 10000u) due += sign_store_due(&s, now, 0);
    assert_int_equal(due, 0); /* none before the interval */
    assert_true(sign_store_due(&s, now, 0));
    sign_store_save(&s, 1000, now);
    assert_true(sign_store_busy(&s));
    assert_false(sign_store_due(&s, now + 10000u, 0));
    /* one byte per call, 8 calls, each an address of slot 0 in write order */
    for (uint8_t k = 0; k < SIGN_STORE_SLOT_LEN; ++k) {
        uint16_t a;
        uint8_t v;
        assert_true(sign_store_next_write(&s, &a, &v));
        assert_int_equal(a, SIGN_STORE_RING_ADDR + k);
        ee[a] = v;
        sign_store_written(&s);
    }
    assert_false(sign_store_busy(&s));
    assert_int_equal(s.saves, 1);
    assert_true(s.saved_ts == 1000);
    /* armed, then disarmed: due at once (the interval has not passed) */
    now += 10000u;
    assert_false(sign_store_due(&s, now, 1));
    now += 10000u;
    assert_false(sign_store_due(&s, now, 1));
    now += 10000u;
    assert_true(sign_store_due(&s, now, 0));
    sign_store_save(&s, 2000, now);
    /* a disarm while a record is being written: the next save waits for it, then comes */
    assert_false(sign_store_due(&s, now + 10000u, 1));
    assert_false(sign_store_due(&s, now + 20000u, 0));
    assert_int_equal(run_save(&s, ee), SIGN_STORE_SLOT_LEN);
    assert_true(sign_store_due(&s, now + 30000u, 0));
    /* a timestamp not newer than the last record is not written */
    sign_store_save(&s, 2000, now + 30000u);
    assert_false(sign_store_busy(&s));
    assert_false(sign_store_due(&s, now + 40000u, 0));
    sign_store_boot(&s, ee_read, ee, key, 0);
    assert_true(s.boot_seq == 1 && s.boot_ts == 2000);
}

static void test_the_interval_survives_the_tick_clock_wrapping(void **state) {
    (void)state;
    static uint8_t ee[EE_SIZE];
    uint8_t key[SIGN_STORE_KEY_LEN];
    sign_store s;
    ee_erase(ee);
    const uint32_t start = 0xFFFFFFFFu - 3000000u; /* 3 s before t_us wraps */
    sign_store_boot(&s, ee_read, ee, key, start);
    assert_false(sign_store_due(&s, (uint32_t)(start + 9990000u), 0));
    assert_true(sign_store_due(&s, (uint32_t)(start + (uint32_t)SIGN_STORE_SAVE_INTERVAL_US), 0));
}

/* What the boot finds after a write of record `seq` = ts that lost power after `n` bytes
 * (n = 8: complete), byte n (when n < 8) holding `junk` (a half-written byte) if junk_on. */
static void torn_boot(const uint8_t *ee_before, const sign_store *saver, unsigned n, int junk_on,
                      uint8_t junk, sign_store *after) {
    static uint8_t ee[EE_SIZE];
    uint8_t key[SIGN_STORE_KEY_LEN];
    memcpy(ee, ee_before, EE_SIZE);
    sign_store w = *saver;
    uint16_t a;
    uint8_t v;
    for (unsigned k = 0; k < n && sign_store_next_write(&w, &a, &v); ++k) {
        ee[a] = v;
        sign_store_written(&w);
    }
    if (junk_on && n < SIGN_STORE_SLOT_LEN && sign_store_next_write(&w, &a, &v)) ee[a] = junk;
    boot(after, ee, key);
}

static void test_power_lost_at_any_byte_never_boots_a_wrong_or_older_timestamp(void **state) {
    (void)state;
    static uint8_t ee[EE_SIZE];
    uint8_t key[SIGN_STORE_KEY_LEN];
    sign_store s, after;
    ee_erase(ee);
    sign_store_key_record(KEY, ee);
    boot(&s, ee, key);
    /* 300 saves: the ring (128 slots) wraps twice and the sequence number (256) once; the
     * timestamps cross 2^32 and steps vary */
    uint64_t ts = 0xFFFF0000ull, prev = 0;
    int have_prev = 0;
    for (unsigned i = 0; i < 300u; ++i) {
        ts += 1000u + (i * 7919u) % 100000u;
        sign_store_save(&s, ts, i * SIGN_STORE_SAVE_INTERVAL_US);
        assert_true(sign_store_busy(&s));
        for (unsigned n = 0; n <= SIGN_STORE_SLOT_LEN; ++n) {
            torn_boot(ee, &s, n, 0, 0, &after);
            assert_int_equal(after.key_state, SIGN_KEY_OK);
            if (n == SIGN_STORE_SLOT_LEN) {
                assert_true(after.have_ts && after.boot_ts == ts);
                assert_int_equal(after.boot_seq, (uint8_t)i);
            } else if (have_prev) {
                assert_true(after.have_ts && after.boot_ts == prev);
                assert_int_equal(after.boot_seq, (uint8_t)(i - 1u));
            } else {
                assert_false(after.have_ts);
            }
            /* the rebooted saver writes its next record into the slot after the newest */
            assert_int_equal(after.next_seq, (uint8_t)(after.have_ts ? after.boot_seq + 1u : 0u));
        }
        /* a byte half written when the power went: any value at any position; around the
         * first ring wrap and the sequence number's wrap (every value, 8 positions, costly) */
        if (i < 3u || (i >= 126u && i <= 130u) || (i >= 254u && i <= 258u)) {
            for (unsigned n = 0; n < SIGN_STORE_SLOT_LEN; ++n) {
                for (unsigned junk = 0; junk < 256u; ++junk) {
                    torn_boot(ee, &s, n, 1, (uint8_t)junk, &after);
                    if (after.have_ts && after.boot_ts == ts) {
                        /* only the complete record can give the new value */
                        assert_int_equal(n, SIGN_STORE_SLOT_LEN - 1u);
                        assert_int_equal(junk, s.rec[SIGN_STORE_SLOT_LEN - 1u]);
                    } else if (have_prev) {
                        assert_true(after.have_ts && after.boot_ts == prev);
                    } else {
                        assert_false(after.have_ts);
                    }
                }
            }
        }
        assert_int_equal(run_save(&s, ee), SIGN_STORE_SLOT_LEN);
        prev = ts;
        have_prev = 1;
    }
    assert_int_equal(s.saves, 300);
}

static void test_a_reboot_continues_the_ring_after_its_newest_record(void **state) {
    (void)state;
    static uint8_t ee[EE_SIZE];
    uint8_t key[SIGN_STORE_KEY_LEN];
    sign_store s;
    ee_erase(ee);
    uint64_t ts = 1000;
    for (unsigned power_cycle = 0; power_cycle < 40u; ++power_cycle) {
        boot(&s, ee, key);
        if (power_cycle) assert_true(s.have_ts && s.boot_ts == ts);
        for (unsigned k = 0; k < 7u; ++k) { /* 7 saves a power cycle: 280 in all */
            ts += 100;
            sign_store_save(&s, ts, k);
            run_save(&s, ee);
        }
    }
    boot(&s, ee, key);
    assert_int_equal(s.boot_seq, (uint8_t)(40u * 7u - 1u));
    assert_true(s.boot_ts == ts);
    /* the ring holds the last 128 records, one a slot */
    unsigned valid = 0;
    for (uint8_t slot = 0; slot < SIGN_STORE_SLOTS; ++slot) {
        uint8_t seq;
        uint64_t t;
        valid += sign_store_slot_parse(ee + SIGN_STORE_RING_ADDR + slot * SIGN_STORE_SLOT_LEN,
                                       slot, &seq, &t);
    }
    assert_int_equal(valid, SIGN_STORE_SLOTS);
}

int main(void) {
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_crcs_match_the_catalogues_check_values),
        cmocka_unit_test(test_the_key_record_is_magic_key_and_crc_little_endian),
        cmocka_unit_test(test_an_erased_key_record_is_no_key_and_any_damage_a_bad_one),
        cmocka_unit_test(test_a_timestamp_record_round_trips_and_refuses_every_single_byte_change),
        cmocka_unit_test(test_an_erased_eeprom_boots_without_key_or_timestamp),
        cmocka_unit_test(test_a_provisioned_eeprom_gives_the_key_and_starts_a_save_interval_ahead),
        cmocka_unit_test(test_saves_come_every_interval_and_at_every_disarm_one_byte_at_a_time),
        cmocka_unit_test(test_the_interval_survives_the_tick_clock_wrapping),
        cmocka_unit_test(test_power_lost_at_any_byte_never_boots_a_wrong_or_older_timestamp),
        cmocka_unit_test(test_a_reboot_continues_the_ring_after_its_newest_record),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
