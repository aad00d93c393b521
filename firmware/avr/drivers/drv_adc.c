/* Pack ADC, pure part: the conversion sequence of one V/I set and its averaging. */
#include "drv_adc.h"

#define ADMUX_REFS0 0x40u /* REFS1:0 = 01, AVcc with a capacitor on AREF (table 26-3) */
#define ADCSRB_MUX5 0x08u

void adc_pair_init(adc_pair *s, uint8_t ch_v, uint8_t ch_i, uint8_t n_avg) {
    s->sum[0] = s->sum[1] = 0;
    s->code[0] = s->code[1] = 0;
    s->channel[0] = ch_v & 0x0Fu;
    s->channel[1] = ch_i & 0x0Fu;
    s->n_avg = n_avg < 1u ? 1u : (n_avg > ADC_AVG_MAX ? ADC_AVG_MAX : n_avg);
    s->next = 0;
    s->busy = 0;
    s->fresh = 0;
    s->overruns = 0;
}

uint8_t adc_pair_start(adc_pair *s) {
    if (s->busy) {
        if (s->overruns != 0xFFFFu) ++s->overruns;
        return ADC_PAIR_BUSY;
    }
    s->sum[0] = s->sum[1] = 0;
    s->next = 0;
    s->busy = 1;
    return s->channel[0];
}

uint8_t adc_pair_done(adc_pair *s, uint16_t code) {
    if (!s->busy) return ADC_PAIR_IDLE;
    s->sum[s->next & 1u] = (uint16_t)(s->sum[s->next & 1u] + (code & 0x3FFu));
    ++s->next;
    if (s->next < (uint8_t)(2u * s->n_avg)) return s->channel[s->next & 1u];
    for (uint8_t k = 0; k < 2u; ++k) {
        s->code[k] = (uint16_t)((s->sum[k] + s->n_avg / 2u) / s->n_avg);
    }
    s->busy = 0;
    s->fresh = 1;
    return ADC_PAIR_IDLE;
}

uint8_t adc_pair_take(adc_pair *s, uint16_t *v_code, uint16_t *i_code) {
    const uint8_t fresh = s->fresh;
    *v_code = s->code[0];
    *i_code = s->code[1];
    s->fresh = 0;
    return fresh;
}

uint8_t adc_admux(uint8_t channel) { return (uint8_t)(ADMUX_REFS0 | (channel & 0x07u)); }

uint8_t adc_mux5(uint8_t channel) { return (channel & 0x08u) ? ADCSRB_MUX5 : 0u; }
