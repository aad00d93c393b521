/* Quadrature decoder, pure part: a 16-entry transition table on (previous AB, current AB). */
#include "drv_quad.h"

#define QE QUAD_ERROR /* impossible transition: both lines changed */

/* Index: previous A B << 2 | current A B. Forward (A leads B) is 00 -> 10 -> 11 -> 01 -> 00. */
const int8_t quad_transition[16] = {
    /* prev 00 */ 0, -1, +1, QE,
    /* prev 01 */ +1, 0, QE, -1,
    /* prev 10 */ -1, QE, 0, +1,
    /* prev 11 */ QE, +1, -1, 0,
};

void quad_init(quad_state *q, uint8_t a, uint8_t b) {
    q->count = 0;
    q->errors = 0;
    q->ab = (uint8_t)((a ? 2u : 0u) | (b ? 1u : 0u));
    q->pad = 0;
}

int32_t quad_count(const quad_state *q) {
    const uint32_t c = q->count;
    /* two's complement without implementation-defined conversion of values >= 2^31 */
    return c <= 0x7FFFFFFFu ? (int32_t)c : -(int32_t)(~c) - 1;
}
