/*
 * Quadrature decoder for the two HEDL 5540 encoders (500 lines, channels A and B 90 deg
 * apart): 4x decoding, every edge of either channel is one count, 2000 counts per motor turn,
 * as rc_params.counts_per_turn and the twin's encoder model (sim/sensors.py) count.
 *
 * Pure: quad_step takes the two line levels sampled at an edge interrupt and moves the count
 * by the Gray-code transition table. A transition in which both lines changed cannot come
 * from one edge: an edge was missed (the shaft moved two counts between samples, direction
 * unknown). It is counted in errors, not in the position, so the position is off by two counts
 * per error and the core sees errors only through telemetry, never as a jump. Three or more
 * counts between two samples alias to one count the other way and cannot be detected: the
 * interrupt must keep up (docs/drivers.md: the speed limit).
 *
 * Direction: A leading B (A rises while B is low) counts up. Swap A and B at the connector
 * to reverse a motor's sign. The count is an int32 that wraps (modulo 2^32) like the core's
 * wrap_diff expects: a rover never notices the wrap, the core differences counts.
 */
#ifndef DRV_QUAD_H
#define DRV_QUAD_H

#include <stdint.h>

typedef struct {
    uint32_t count;  /* position, counts, modulo 2^32 (read as int32 through quad_count) */
    uint16_t errors; /* impossible transitions (missed edges), saturating at 65535 */
    uint8_t ab;      /* last sampled lines: A << 1 | B */
    uint8_t pad;
} quad_state;

/* Start at count 0 with the lines as they are now (a, b: 0 or non-zero). */
void quad_init(quad_state *q, uint8_t a, uint8_t b);

#define QUAD_ERROR 2 /* quad_step's result for an impossible transition */

/* Count change by transition, indexed by previous A B << 2 | current A B (drv_quad.c). */
extern const int8_t quad_transition[16];

/* One sample of the lines (a, b: 0 or non-zero): count +1, -1, 0 (no change on this
 * channel pair), or an error (both changed). Returns the count change (-1, 0, +1), or
 * QUAD_ERROR. Inline, a table look-up: fit for the pin-change interrupt handler. */
static inline __attribute__((always_inline)) int8_t quad_step(quad_state *q, uint8_t a,
                                                             uint8_t b) {
    const uint8_t ab = (uint8_t)((a ? 2u : 0u) | (b ? 1u : 0u));
    const int8_t d = quad_transition[(uint8_t)(q->ab << 2) | ab];
    q->ab = ab;
    if (d == QUAD_ERROR) {
        if (q->errors != 0xFFFFu) ++q->errors;
    } else {
        q->count += (uint32_t)(int32_t)d; /* modulo 2^32: no signed overflow */
    }
    return d;
}

/* The position as rc_inputs.encoder holds it (two's complement of the wrapped count). */
int32_t quad_count(const quad_state *q);

#endif /* DRV_QUAD_H */
