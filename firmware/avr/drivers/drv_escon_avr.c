/* ESCON set values on Timer3 (ATmega2560 datasheet 2549Q section 17, fast PWM mode 14). */
#ifdef __AVR__

#include "drv_escon_avr.h"

#include <avr/io.h>

#include "drv_escon.h"

static float full_scale;

void escon_avr_init(float full_scale_a) {
    full_scale = full_scale_a;
    PORTA &= (uint8_t)~(_BV(PA0) | _BV(PA1)); /* disabled before they become outputs */
    DDRA |= _BV(PA0) | _BV(PA1);
    ICR3 = ESCON_AVR_PWM_TOP;
    OCR3A = OCR3B = escon_duty(0.0f, full_scale, ESCON_AVR_PWM_TOP);
    TCCR3A = _BV(COM3A1) | _BV(COM3B1) | _BV(WGM31); /* non-inverting, mode 14: TOP = ICR3 */
    TCCR3B = _BV(WGM33) | _BV(WGM32) | _BV(CS31);    /* clk/8 */
    DDRE |= _BV(PE3) | _BV(PE4);                     /* OC3A, OC3B */
}

void escon_avr_write(const float current_a[2], uint8_t mode) {
    OCR3A = escon_duty(current_a[0], full_scale, ESCON_AVR_PWM_TOP);
    OCR3B = escon_duty(current_a[1], full_scale, ESCON_AVR_PWM_TOP);
    if (escon_enabled(mode)) {
        PORTA |= _BV(PA0) | _BV(PA1);
    } else {
        PORTA &= (uint8_t)~(_BV(PA0) | _BV(PA1));
    }
}

#else
typedef int drv_escon_avr_host_unit; /* ISO C: a translation unit must declare something */
#endif /* __AVR__ */
