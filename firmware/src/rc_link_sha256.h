/* SHA-256 (FIPS 180-4) for rc_link's MAVLink signing, included by rc_link.c only.
 *
 * The generated library has one (mavlink_sha256.h), but its 256-byte constant table is a
 * plain `static const`, which avr-gcc keeps in RAM: that alone put the HIL build over its RAM
 * budget; and in simavr it gives wrong digests on the ATmega2560 (62 zero bytes: 57f604c8f795..,
 * FIPS 180-4: 1ebb2bdc5ce0..). Here the table is in flash on the AVR (PROGMEM, read with
 * pgm_read_dword), in ordinary const data elsewhere. Checked against pymavlink's signatures by
 * tests/test_link_signing.c (host) and in simavr. */
#ifndef RC_LINK_SHA256_H
#define RC_LINK_SHA256_H

#include <stdint.h>
#include <string.h>

#ifdef __AVR__
/* On the AVR the block function is avr/rc_sha256_avr.S (about half the cycles of the C below,
 * which avr-gcc spills; docs/signing.md has the figures); the C is the host's and the reference the
 * assembly is tested against (tests/test_avr_sha256.py). RC_SHA256_PORTABLE_C keeps the C on
 * the AVR too (the comparison build of that test). */
#include <avr/pgmspace.h>
#define RC_SHA_K(i) pgm_read_dword(&RC_SHA256_K[i])
#define RC_SHA_FLASH PROGMEM
/* the block function at -O2 inside the -Os build: 15 % fewer cycles (simavr) */
#define RC_SHA_OPT __attribute__((optimize("O2")))
#ifndef RC_SHA256_PORTABLE_C
#define RC_SHA256_ASM 1
#endif
#else
#define RC_SHA_OPT
#define RC_SHA_K(i) RC_SHA256_K[i]
#define RC_SHA_FLASH
#endif

typedef struct {
    uint32_t h[8];
    uint8_t block[64];
    uint32_t len; /* bytes hashed so far */
} rc_sha256;

#ifdef RC_SHA256_ASM
/* avr/rc_sha256_avr.S: h (native words) updated with one block (big-endian words). */
void rc_sha256_block_avr(uint32_t h[8], const uint8_t block[64]);
static inline void rc_sha256_block(rc_sha256 *s) { rc_sha256_block_avr(s->h, s->block); }
#else
static const uint32_t RC_SHA256_K[64] RC_SHA_FLASH = {
    0x428a2f98, 0x71374491, 0xb5c0fbcf, 0xe9b5dba5, 0x3956c25b, 0x59f111f1, 0x923f82a4,
    0xab1c5ed5, 0xd807aa98, 0x12835b01, 0x243185be, 0x550c7dc3, 0x72be5d74, 0x80deb1fe,
    0x9bdc06a7, 0xc19bf174, 0xe49b69c1, 0xefbe4786, 0x0fc19dc6, 0x240ca1cc, 0x2de92c6f,
    0x4a7484aa, 0x5cb0a9dc, 0x76f988da, 0x983e5152, 0xa831c66d, 0xb00327c8, 0xbf597fc7,
    0xc6e00bf3, 0xd5a79147, 0x06ca6351, 0x14292967, 0x27b70a85, 0x2e1b2138, 0x4d2c6dfc,
    0x53380d13, 0x650a7354, 0x766a0abb, 0x81c2c92e, 0x92722c85, 0xa2bfe8a1, 0xa81a664b,
    0xc24b8b70, 0xc76c51a3, 0xd192e819, 0xd6990624, 0xf40e3585, 0x106aa070, 0x19a4c116,
    0x1e376c08, 0x2748774c, 0x34b0bcb5, 0x391c0cb3, 0x4ed8aa4a, 0x5b9cca4f, 0x682e6ff3,
    0x748f82ee, 0x78a5636f, 0x84c87814, 0x8cc70208, 0x90befffa, 0xa4506ceb, 0xbef9a3f7,
    0xc67178f2,
};

static uint32_t rc_sha_word(const uint8_t *p) {
    return (uint32_t)p[0] << 24 | (uint32_t)p[1] << 16 | (uint32_t)p[2] << 8 | p[3];
}

/* 32-bit rotations as byte moves plus at most three 1-bit steps: avr-gcc turns a rotation
 * by other amounts into two bit-shift loops (about 160 cycles instead of about 20). */
static inline uint32_t rc_r1(uint32_t x) { return (x >> 1) | (x << 31); }
static inline uint32_t rc_l1(uint32_t x) { return (x << 1) | (x >> 31); }
static inline uint32_t rc_r8(uint32_t x) { return (x >> 8) | (x << 24); }
static inline uint32_t rc_r16(uint32_t x) { return (x >> 16) | (x << 16); }
static inline uint32_t rc_r24(uint32_t x) { return (x << 8) | (x >> 24); }
static inline uint32_t rc_s1(uint32_t x) { return x >> 1; }

static inline uint32_t rc_big_sigma0(uint32_t a) { /* ror 2 ^ ror 13 ^ ror 22 */
    return rc_r1(rc_r1(a)) ^ rc_l1(rc_l1(rc_l1(rc_r16(a)))) ^ rc_l1(rc_l1(rc_r24(a)));
}
static inline uint32_t rc_big_sigma1(uint32_t e) { /* ror 6 ^ ror 11 ^ ror 25 */
    return rc_l1(rc_l1(rc_r8(e))) ^ rc_r1(rc_r1(rc_r1(rc_r8(e)))) ^ rc_r1(rc_r24(e));
}
static inline uint32_t rc_small_sigma0(uint32_t x) { /* ror 7 ^ ror 18 ^ shr 3 */
    return rc_l1(rc_r8(x)) ^ rc_r1(rc_r1(rc_r16(x))) ^ rc_s1(rc_s1(rc_s1(x)));
}
static inline uint32_t rc_small_sigma1(uint32_t x) { /* ror 17 ^ ror 19 ^ shr 10 */
    return rc_r1(rc_r16(x)) ^ rc_r1(rc_r1(rc_r1(rc_r16(x)))) ^ rc_s1(rc_s1(x >> 8));
}

/* The schedule's word for round i (the last 16 in w, a ring), computed in place from 16 on. */
static inline uint32_t rc_sha_w(uint32_t w[16], uint8_t i) {
    if (i < 16) return w[i];
    const uint32_t w15 = w[(i - 15u) & 15u], w2 = w[(i - 2u) & 15u];
    return w[i & 15u] += rc_small_sigma0(w15) + w[(i - 7u) & 15u] + rc_small_sigma1(w2);
}

/* One round with the working variables renamed instead of moved: 8 rounds make a full turn,
 * so the 7 32-bit moves per round (28 byte moves, mostly spills on the AVR) disappear. */
#define RC_SHA_ROUND(a, b, c, d, e, f, g, h, i)                                               \
    do {                                                                                       \
        const uint32_t t1_ = h + rc_big_sigma1(e) + ((e & f) ^ (~e & g)) + RC_SHA_K(i) +        \
                             rc_sha_w(w, (uint8_t)(i));                                        \
        d += t1_;                                                                              \
        h = t1_ + rc_big_sigma0(a) + ((a & b) ^ (a & c) ^ (b & c));                            \
    } while (0)

/* One 64-byte block. */
static void RC_SHA_OPT rc_sha256_block(rc_sha256 *s) {
    uint32_t w[16];
    for (uint8_t i = 0; i < 16; ++i) w[i] = rc_sha_word(&s->block[4u * i]);
    uint32_t a = s->h[0], b = s->h[1], c = s->h[2], d = s->h[3];
    uint32_t e = s->h[4], f = s->h[5], g = s->h[6], h = s->h[7];
    for (uint8_t i = 0; i < 64; i = (uint8_t)(i + 8u)) {
        RC_SHA_ROUND(a, b, c, d, e, f, g, h, i);
        RC_SHA_ROUND(h, a, b, c, d, e, f, g, i + 1u);
        RC_SHA_ROUND(g, h, a, b, c, d, e, f, i + 2u);
        RC_SHA_ROUND(f, g, h, a, b, c, d, e, i + 3u);
        RC_SHA_ROUND(e, f, g, h, a, b, c, d, i + 4u);
        RC_SHA_ROUND(d, e, f, g, h, a, b, c, i + 5u);
        RC_SHA_ROUND(c, d, e, f, g, h, a, b, i + 6u);
        RC_SHA_ROUND(b, c, d, e, f, g, h, a, i + 7u);
    }
    s->h[0] += a;
    s->h[1] += b;
    s->h[2] += c;
    s->h[3] += d;
    s->h[4] += e;
    s->h[5] += f;
    s->h[6] += g;
    s->h[7] += h;
}

#endif /* RC_SHA256_ASM */

static void rc_sha_put_word(uint8_t *p, uint32_t w) {
    p[0] = (uint8_t)(w >> 24);
    p[1] = (uint8_t)(w >> 16);
    p[2] = (uint8_t)(w >> 8);
    p[3] = (uint8_t)w;
}

static void rc_sha256_init(rc_sha256 *s) {
    /* assigned, not copied from a table: a table would be RAM on the AVR */
    s->h[0] = 0x6a09e667;
    s->h[1] = 0xbb67ae85;
    s->h[2] = 0x3c6ef372;
    s->h[3] = 0xa54ff53a;
    s->h[4] = 0x510e527f;
    s->h[5] = 0x9b05688c;
    s->h[6] = 0x1f83d9ab;
    s->h[7] = 0x5be0cd19;
    s->len = 0;
}

static void rc_sha256_update(rc_sha256 *s, const void *data, uint16_t n) {
    const uint8_t *p = (const uint8_t *)data;
    uint8_t at = (uint8_t)(s->len % 64u);
    s->len += n;
    while (n) {
        const uint8_t take = (uint8_t)(n < 64u - at ? n : 64u - at);
        memcpy(&s->block[at], p, take);
        p += take;
        n = (uint16_t)(n - take);
        at = (uint8_t)(at + take);
        if (at == 64u) {
            rc_sha256_block(s);
            at = 0;
        }
    }
}

/* One block into chaining words h (native words; rc_sha256_init's IV to start), for a caller
 * that pads its message itself and hashes it a block at a time (rc_link_signing_step). */
static inline void rc_sha256_block_into(uint32_t h[8], const uint8_t block[64]) {
#ifdef RC_SHA256_ASM
    rc_sha256_block_avr(h, block);
#else
    rc_sha256 s;
    memcpy(s.h, h, sizeof s.h);
    memcpy(s.block, block, 64);
    rc_sha256_block(&s);
    memcpy(h, s.h, sizeof s.h);
#endif
}

/* Finish and write the first 6 bytes of the digest (all MAVLink signing needs). */
static void rc_sha256_final48(rc_sha256 *s, uint8_t out[6]) {
    const uint32_t bits = s->len * 8u;
    uint8_t at = (uint8_t)(s->len % 64u);
    s->block[at++] = 0x80;
    if (at > 56) {
        memset(&s->block[at], 0, 64u - at);
        rc_sha256_block(s);
        at = 0;
    }
    memset(&s->block[at], 0, 60u - at); /* the length's high word is 0: messages < 512 MB */
    rc_sha_put_word(&s->block[60], bits);
    rc_sha256_block(s);
    rc_sha_put_word(out, s->h[0]);
    out[4] = (uint8_t)(s->h[1] >> 24);
    out[5] = (uint8_t)(s->h[1] >> 16);
}

#endif /* RC_LINK_SHA256_H */
