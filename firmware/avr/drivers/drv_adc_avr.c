/* Pack ADC on the ATmega2560 (datasheet 2549Q section 26), interrupt-chained conversions. */
#ifdef __AVR__

#include "drv_adc_avr.h"

#include <avr/interrupt.h>
#include <avr/io.h>
#include <util/atomic.h>

#include "drv_adc.h"

static volatile adc_pair pair;

static void convert(uint8_t channel) {
    ADMUX = adc_admux(channel);
    ADCSRB = (uint8_t)((ADCSRB & (uint8_t)~_BV(MUX5)) | adc_mux5(channel));
    ADCSRA |= _BV(ADSC);
}

ISR(ADC_vect) {
    const uint8_t next = adc_pair_done((adc_pair *)&pair, ADC);
    if (next != ADC_PAIR_IDLE) convert(next);
}

void adc_avr_init(void) {
    adc_pair_init((adc_pair *)&pair, ADC_CH_PACK_V, ADC_CH_PACK_I, ADC_AVR_AVG);
    DIDR0 |= _BV(ADC0D) | _BV(ADC1D); /* analog pins: digital input buffers off */
    ADMUX = adc_admux(ADC_CH_PACK_V);
    ADCSRA = _BV(ADEN) | _BV(ADIE) | _BV(ADPS2) | _BV(ADPS1) | _BV(ADPS0); /* clk/128 */
}

void adc_avr_start(void) {
    uint8_t first;
    ATOMIC_BLOCK(ATOMIC_RESTORESTATE) { first = adc_pair_start((adc_pair *)&pair); }
    if (first != ADC_PAIR_BUSY) convert(first);
}

uint8_t adc_avr_take(uint16_t *v_code, uint16_t *i_code) {
    uint8_t fresh;
    ATOMIC_BLOCK(ATOMIC_RESTORESTATE) { fresh = adc_pair_take((adc_pair *)&pair, v_code, i_code); }
    return fresh;
}

uint16_t adc_avr_overruns(void) {
    uint16_t n;
    ATOMIC_BLOCK(ATOMIC_RESTORESTATE) { n = pair.overruns; }
    return n;
}

#else
typedef int drv_adc_avr_host_unit; /* ISO C: a translation unit must declare something */
#endif /* __AVR__ */
