/* SHA-256 (FIPS 180-4) compression of one 64-byte block on the AVR (ATmega2560), for
 * rc_link's MAVLink signing (src/rc_link_sha256.h calls it on __AVR__; the host builds use the
 * portable C block function there).
 *
 *   void rc_sha256_block_avr(uint32_t h[8], const uint8_t block[64]);
 *
 * h: the 8 chaining words, native (little-endian) uint32_t, updated in place;
 * block: the 64 message bytes, big-endian words as FIPS 180-4 reads them.
 *
 * Why assembly: avr-gcc keeps almost nothing of a SHA-256 round in registers and spills the
 * 32-bit temporaries (the unrolled, renamed C of rc_link_sha256.h is ~43 k cycles a block); a
 * signature check is two blocks, and one check plus the armed tick must fit in 10 ms
 * (docs/signing.md). Here, per round: T1 and the sigma temporaries live in registers, every
 * addition is one carry chain of add/adc interleaved with the loads (ldd, lpm, eor and and
 * leave the carry alone), 32-bit rotations are byte renamings plus at most three 1-bit steps,
 * and the working variables are renamed, not moved (8 rounds unrolled).
 *
 * Stack frame (Y, 288 bytes): the working variables a..h at Y+0..31 (slot s at Y+4s, renamed
 * each round: variable v of round j sits in slot (v - j) mod 8), the 64-word message schedule
 * W[0..63] at Y+32..Y+287 (little-endian words), all computed before the rounds. Plus 18
 * pushed registers and the 3-byte return address: 309 bytes of stack.
 *
 * Registers: T1/T2 accumulator r2..r5, the 32-bit input of a sigma E r6..r9, two scratch
 * copies S r10..r13 and U r14..r17, byte temporaries r18..r21, h pointer r22:r23, loop counter
 * r24, X -> W[i], Y -> frame, Z -> K[i] (lpm) or the block / h. r1 stays 0 (rol's carry-in). */

#include <avr/io.h>

/* ---- 32-bit steps on a value whose bytes (LSB first) are the registers b0, b1, b2, b3 ---- */

.macro ROR1 b0, b1, b2, b3          /* rotate right by 1: 6 cycles */
    bst \b0, 0
    lsr \b3
    ror \b2
    ror \b1
    ror \b0
    bld \b3, 7
.endm

.macro ROL1 b0, b1, b2, b3          /* rotate left by 1: 5 cycles (r1 = 0) */
    lsl \b0
    rol \b1
    rol \b2
    rol \b3
    adc \b0, r1
.endm

.macro SHR1 b0, b1, b2, b3          /* shift right by 1: 4 cycles */
    lsr \b3
    ror \b2
    ror \b1
    ror \b0
.endm

.macro XOR4 d0, d1, d2, d3, s0, s1, s2, s3
    eor \d0, \s0
    eor \d1, \s1
    eor \d2, \s2
    eor \d3, \s3
.endm

.macro ADD_T s0, s1, s2, s3         /* T (r2..r5) += the value s */
    add r2, \s0
    adc r3, \s1
    adc r4, \s2
    adc r5, \s3
.endm

.macro COPY_E_TO_S_U                /* S = U = E */
    movw r10, r6
    movw r12, r8
    movw r14, r6
    movw r16, r8
.endm

/* ---- SHA-256's four functions of one word (in E), added into T ---- */

.macro BIG_SIGMA1_E                 /* T += ror6(e) ^ ror11(e) ^ ror25(e) */
    COPY_E_TO_S_U
    ROL1 r11, r12, r13, r10         /* S: ror8, then rol 2: ror6 */
    ROL1 r11, r12, r13, r10
    ROR1 r15, r16, r17, r14         /* U: ror8, then ror 3: ror11 */
    ROR1 r15, r16, r17, r14
    ROR1 r15, r16, r17, r14
    XOR4 r11, r12, r13, r10, r15, r16, r17, r14
    ROL1 r17, r14, r15, r16         /* U: ror11 -> ror16 -> rol 2: ror25 */
    ROL1 r17, r14, r15, r16
    XOR4 r11, r12, r13, r10, r17, r14, r15, r16
    ADD_T r11, r12, r13, r10
.endm

.macro BIG_SIGMA0_E                 /* T += ror2(a) ^ ror13(a) ^ ror22(a) */
    COPY_E_TO_S_U
    ROR1 r10, r11, r12, r13         /* S: ror2 */
    ROR1 r10, r11, r12, r13
    ROL1 r16, r17, r14, r15         /* U: ror16, then rol 3: ror13 */
    ROL1 r16, r17, r14, r15
    ROL1 r16, r17, r14, r15
    XOR4 r10, r11, r12, r13, r16, r17, r14, r15
    ROR1 r17, r14, r15, r16         /* U: ror13 -> ror8 -> ror 1: ror22 */
    XOR4 r10, r11, r12, r13, r17, r14, r15, r16
    ADD_T r10, r11, r12, r13
.endm

.macro SMALL_SIGMA0_E               /* T += ror7(x) ^ ror18(x) ^ shr3(x); E is destroyed */
    COPY_E_TO_S_U
    ROL1 r11, r12, r13, r10         /* S: ror8, then rol 1: ror7 */
    ROR1 r16, r17, r14, r15         /* U: ror16, then ror 2: ror18 */
    ROR1 r16, r17, r14, r15
    XOR4 r11, r12, r13, r10, r16, r17, r14, r15
    SHR1 r6, r7, r8, r9             /* E: shr3 */
    SHR1 r6, r7, r8, r9
    SHR1 r6, r7, r8, r9
    XOR4 r11, r12, r13, r10, r6, r7, r8, r9
    ADD_T r11, r12, r13, r10
.endm

.macro SMALL_SIGMA1_E               /* T += ror17(x) ^ ror19(x) ^ shr10(x); E is destroyed */
    movw r10, r6
    movw r12, r8
    ROR1 r12, r13, r10, r11         /* S: ror16, then ror 1: ror17 */
    movw r14, r10
    movw r16, r12
    ROR1 r16, r17, r14, r15         /* U = S, then ror 2: ror19 */
    ROR1 r16, r17, r14, r15
    XOR4 r12, r13, r10, r11, r16, r17, r14, r15
    lsr r9                          /* E: shr8 (bytes r7, r8, r9, 0), then shr 2: shr10 */
    ror r8
    ror r7
    lsr r9
    ror r8
    ror r7
    eor r12, r7
    eor r13, r8
    eor r10, r9
    ADD_T r12, r13, r10, r11
.endm

/* ---- one round; A..H are the byte offsets from Y of the slots holding a..h ---- */

.macro ROUND A, B, C, D, E, F, G, H
    ldd r2, Y+\H+0                  /* T = h */
    ldd r3, Y+\H+1
    ldd r4, Y+\H+2
    ldd r5, Y+\H+3
    ld r18, X+                      /* T += W[i] */
    add r2, r18
    ld r18, X+
    adc r3, r18
    ld r18, X+
    adc r4, r18
    ld r18, X+
    adc r5, r18
    lpm r18, Z+                     /* T += K[i] */
    add r2, r18
    lpm r18, Z+
    adc r3, r18
    lpm r18, Z+
    adc r4, r18
    lpm r18, Z+
    adc r5, r18
    ldd r6, Y+\E+0                  /* E = e */
    ldd r7, Y+\E+1
    ldd r8, Y+\E+2
    ldd r9, Y+\E+3
    BIG_SIGMA1_E
    /* T += Ch(e, f, g) = ((f ^ g) & e) ^ g, a byte at a time in one carry chain */
    ldd r18, Y+\F+0
    ldd r19, Y+\G+0
    eor r18, r19
    and r18, r6
    eor r18, r19
    add r2, r18
    ldd r18, Y+\F+1
    ldd r19, Y+\G+1
    eor r18, r19
    and r18, r7
    eor r18, r19
    adc r3, r18
    ldd r18, Y+\F+2
    ldd r19, Y+\G+2
    eor r18, r19
    and r18, r8
    eor r18, r19
    adc r4, r18
    ldd r18, Y+\F+3
    ldd r19, Y+\G+3
    eor r18, r19
    and r18, r9
    eor r18, r19
    adc r5, r18
    /* d += T1 (d's slot holds the next round's e) */
    ldd r18, Y+\D+0
    add r18, r2
    std Y+\D+0, r18
    ldd r18, Y+\D+1
    adc r18, r3
    std Y+\D+1, r18
    ldd r18, Y+\D+2
    adc r18, r4
    std Y+\D+2, r18
    ldd r18, Y+\D+3
    adc r18, r5
    std Y+\D+3, r18
    ldd r6, Y+\A+0                  /* E = a */
    ldd r7, Y+\A+1
    ldd r8, Y+\A+2
    ldd r9, Y+\A+3
    BIG_SIGMA0_E
    /* T += Maj(a, b, c) = ((a ^ b) & (b ^ c)) ^ b */
    ldd r18, Y+\B+0
    ldd r19, Y+\C+0
    eor r19, r18
    mov r20, r6
    eor r20, r18
    and r20, r19
    eor r20, r18
    add r2, r20
    ldd r18, Y+\B+1
    ldd r19, Y+\C+1
    eor r19, r18
    mov r20, r7
    eor r20, r18
    and r20, r19
    eor r20, r18
    adc r3, r20
    ldd r18, Y+\B+2
    ldd r19, Y+\C+2
    eor r19, r18
    mov r20, r8
    eor r20, r18
    and r20, r19
    eor r20, r18
    adc r4, r20
    ldd r18, Y+\B+3
    ldd r19, Y+\C+3
    eor r19, r18
    mov r20, r9
    eor r20, r18
    and r20, r19
    eor r20, r18
    adc r5, r20
    std Y+\H+0, r2                  /* h's slot holds the next round's a = T1 + T2 */
    std Y+\H+1, r3
    std Y+\H+2, r4
    std Y+\H+3, r5
.endm

#define FRAME 288

    .section .text.rc_sha256_block_avr, "ax", @progbits
    .global rc_sha256_block_avr
    .type rc_sha256_block_avr, @function
rc_sha256_block_avr:
    push r2
    push r3
    push r4
    push r5
    push r6
    push r7
    push r8
    push r9
    push r10
    push r11
    push r12
    push r13
    push r14
    push r15
    push r16
    push r17
    push r28
    push r29
    in r28, _SFR_IO_ADDR(SPL)
    in r29, _SFR_IO_ADDR(SPH)
    subi r28, lo8(FRAME)
    sbci r29, hi8(FRAME)
    in r0, _SFR_IO_ADDR(SREG)
    cli
    out _SFR_IO_ADDR(SPH), r29
    out _SFR_IO_ADDR(SREG), r0
    out _SFR_IO_ADDR(SPL), r28
    adiw r28, 1                     /* Y -> the frame's first byte (SP points below it) */
    movw r30, r22                   /* Z -> block */
    movw r22, r24                   /* h pointer kept in r22:r23 */

    /* W[0..15] from the block's big-endian words */
    movw r26, r28
    adiw r26, 32
    ldi r24, 16
1:  ld r21, Z+
    ld r20, Z+
    ld r19, Z+
    ld r18, Z+
    st X+, r18
    st X+, r19
    st X+, r20
    st X+, r21
    dec r24
    brne 1b

    /* the working variables a..h = h[0..7] */
    movw r30, r22
    movw r26, r28
    ldi r24, 32
2:  ld r18, Z+
    st X+, r18
    dec r24
    brne 2b

    /* W[16..63]: W[i] = s1(W[i-2]) + W[i-7] + s0(W[i-15]) + W[i-16], Y -> W[i-16], X -> W[i] */
    adiw r28, 32
    movw r26, r28
    subi r26, lo8(-64)
    sbci r27, hi8(-64)
    ldi r24, 48
3:  ldd r2, Y+0                     /* T = W[i-16] */
    ldd r3, Y+1
    ldd r4, Y+2
    ldd r5, Y+3
    ldd r18, Y+36                   /* T += W[i-7] */
    add r2, r18
    ldd r18, Y+37
    adc r3, r18
    ldd r18, Y+38
    adc r4, r18
    ldd r18, Y+39
    adc r5, r18
    ldd r6, Y+4                     /* T += s0(W[i-15]) */
    ldd r7, Y+5
    ldd r8, Y+6
    ldd r9, Y+7
    SMALL_SIGMA0_E
    ldd r6, Y+56                    /* T += s1(W[i-2]) */
    ldd r7, Y+57
    ldd r8, Y+58
    ldd r9, Y+59
    SMALL_SIGMA1_E
    st X+, r2
    st X+, r3
    st X+, r4
    st X+, r5
    adiw r28, 4
    dec r24
    breq 4f
    rjmp 3b
4:  subi r28, lo8(32 + 4 * 48)      /* Y -> the frame again */
    sbci r29, hi8(32 + 4 * 48)

    /* 64 rounds, 8 at a time with the variables renamed */
    movw r26, r28
    adiw r26, 32                    /* X -> W[0] */
    ldi r30, lo8(rc_sha256_k_avr)
    ldi r31, hi8(rc_sha256_k_avr)
    ldi r24, 8
5:  ROUND  0,  4,  8, 12, 16, 20, 24, 28
    ROUND 28,  0,  4,  8, 12, 16, 20, 24
    ROUND 24, 28,  0,  4,  8, 12, 16, 20
    ROUND 20, 24, 28,  0,  4,  8, 12, 16
    ROUND 16, 20, 24, 28,  0,  4,  8, 12
    ROUND 12, 16, 20, 24, 28,  0,  4,  8
    ROUND  8, 12, 16, 20, 24, 28,  0,  4
    ROUND  4,  8, 12, 16, 20, 24, 28,  0
    dec r24
    breq 6f
    jmp 5b

    /* h[k] += slot k (8 renamings make a full turn: slot k holds variable k again) */
6:  movw r30, r22
    movw r26, r28
    ldi r24, 8
7:  ldd r10, Z+0
    ldd r11, Z+1
    ldd r12, Z+2
    ldd r13, Z+3
    ld r18, X+
    ld r19, X+
    ld r20, X+
    ld r21, X+
    add r10, r18
    adc r11, r19
    adc r12, r20
    adc r13, r21
    st Z+, r10
    st Z+, r11
    st Z+, r12
    st Z+, r13
    dec r24
    brne 7b

    subi r28, lo8(-(FRAME - 1))     /* Y -> SP's value at entry, minus the frame */
    sbci r29, hi8(-(FRAME - 1))
    in r0, _SFR_IO_ADDR(SREG)
    cli
    out _SFR_IO_ADDR(SPH), r29
    out _SFR_IO_ADDR(SREG), r0
    out _SFR_IO_ADDR(SPL), r28
    pop r29
    pop r28
    pop r17
    pop r16
    pop r15
    pop r14
    pop r13
    pop r12
    pop r11
    pop r10
    pop r9
    pop r8
    pop r7
    pop r6
    pop r5
    pop r4
    pop r3
    pop r2
    ret
    .size rc_sha256_block_avr, . - rc_sha256_block_avr

/* FIPS 180-4 section 4.2.2, little-endian words in flash (lpm reads them LSB first); in
 * .progmem.data, which the linker places in the first 64 KB, where lpm reaches. */
    .section .progmem.data.rc_sha256_k_avr, "a", @progbits
    .type rc_sha256_k_avr, @object
rc_sha256_k_avr:
    .long 0x428a2f98, 0x71374491, 0xb5c0fbcf, 0xe9b5dba5, 0x3956c25b, 0x59f111f1, 0x923f82a4
    .long 0xab1c5ed5, 0xd807aa98, 0x12835b01, 0x243185be, 0x550c7dc3, 0x72be5d74, 0x80deb1fe
    .long 0x9bdc06a7, 0xc19bf174, 0xe49b69c1, 0xefbe4786, 0x0fc19dc6, 0x240ca1cc, 0x2de92c6f
    .long 0x4a7484aa, 0x5cb0a9dc, 0x76f988da, 0x983e5152, 0xa831c66d, 0xb00327c8, 0xbf597fc7
    .long 0xc6e00bf3, 0xd5a79147, 0x06ca6351, 0x14292967, 0x27b70a85, 0x2e1b2138, 0x4d2c6dfc
    .long 0x53380d13, 0x650a7354, 0x766a0abb, 0x81c2c92e, 0x92722c85, 0xa2bfe8a1, 0xa81a664b
    .long 0xc24b8b70, 0xc76c51a3, 0xd192e819, 0xd6990624, 0xf40e3585, 0x106aa070, 0x19a4c116
    .long 0x1e376c08, 0x2748774c, 0x34b0bcb5, 0x391c0cb3, 0x4ed8aa4a, 0x5b9cca4f, 0x682e6ff3
    .long 0x748f82ee, 0x78a5636f, 0x84c87814, 0x8cc70208, 0x90befffa, 0xa4506ceb, 0xbef9a3f7
    .long 0xc67178f2
    .size rc_sha256_k_avr, . - rc_sha256_k_avr
