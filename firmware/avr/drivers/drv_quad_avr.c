/* HEDL encoders on PCINT16..19 (ATmega2560 datasheet 2549Q section 15.2.7). */
#if defined(__AVR__) && (defined(RC_ENCODERS_PCINT) || defined(DRV_EXAMPLE_MAIN))
/* Only in the images that decode the encoders by pin change: its PCINT2 handler would be linked
 * (vectors are never garbage-collected) into the LS7366R flight image otherwise. */

#include "drv_quad_avr.h"

#include <avr/interrupt.h>
#include <avr/io.h>
#include <util/atomic.h>

#include "drv_quad.h"

#define QUAD_PINS (_BV(PK0) | _BV(PK1) | _BV(PK2) | _BV(PK3))

static volatile quad_state enc[2];

ISR(PCINT2_vect) {
    const uint8_t p = PINK; /* one read: both encoders' lines at the same instant */
    quad_step((quad_state *)&enc[0], p & _BV(PK0), p & _BV(PK1));
    quad_step((quad_state *)&enc[1], p & _BV(PK2), p & _BV(PK3));
}

void quad_avr_init(void) {
    DDRK &= (uint8_t)~QUAD_PINS;
    PORTK &= (uint8_t)~QUAD_PINS; /* the receiver drives the lines: no pull-ups */
    const uint8_t p = PINK;
    quad_init((quad_state *)&enc[0], p & _BV(PK0), p & _BV(PK1));
    quad_init((quad_state *)&enc[1], p & _BV(PK2), p & _BV(PK3));
    PCMSK2 = QUAD_PINS;
    PCIFR = _BV(PCIF2); /* drop an edge latched before the decoders knew the lines */
    PCICR |= _BV(PCIE2);
}

void quad_avr_read(int32_t counts[2]) {
    quad_state s[2];
    ATOMIC_BLOCK(ATOMIC_RESTORESTATE) {
        s[0] = *(const quad_state *)&enc[0];
        s[1] = *(const quad_state *)&enc[1];
    }
    counts[0] = quad_count(&s[0]);
    counts[1] = quad_count(&s[1]);
}

void quad_avr_errors(uint16_t errors[2]) {
    ATOMIC_BLOCK(ATOMIC_RESTORESTATE) {
        errors[0] = enc[0].errors;
        errors[1] = enc[1].errors;
    }
}

#else
typedef int drv_quad_avr_host_unit; /* ISO C: a translation unit must declare something */
#endif /* __AVR__ and a pin-change image */
