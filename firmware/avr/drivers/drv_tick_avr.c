/* Control tick on Timer4 (ATmega2560 datasheet 2549Q section 17, CTC mode 4). */
#ifdef __AVR__

#include "drv_tick_avr.h"

#include <avr/interrupt.h>
#include <avr/io.h>
#include <util/atomic.h>

#if F_CPU % (TICK_AVR_PRESCALE * (1000000UL / TICK_AVR_PERIOD_US)) != 0
#error "the tick period is not a whole number of Timer4 counts at this F_CPU"
#endif

static volatile uint16_t counter;

ISR(TIMER4_COMPA_vect) { ++counter; }

void tick_avr_init(void) {
    TCCR4A = 0;
    TCCR4B = 0;
    TCNT4 = 0;
    OCR4A = TICK_AVR_OCR;
    TIFR4 = _BV(OCF4A);
    TIMSK4 = _BV(OCIE4A);
    TCCR4B = _BV(WGM42) | _BV(CS41) | _BV(CS40); /* CTC (TOP = OCR4A), clk/64 */
}

uint16_t tick_avr_counter(void) {
    uint16_t c;
    ATOMIC_BLOCK(ATOMIC_RESTORESTATE) { c = counter; }
    return c;
}

#else
typedef int drv_tick_avr_host_unit; /* ISO C: a translation unit must declare something */
#endif /* __AVR__ */
