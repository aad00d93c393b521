/*
 * Pack voltage and current on the ATmega2560's ADC (datasheet 2549Q section 26): the raw
 * 10-bit codes rc_inputs.adc_pack_v / adc_pack_i carry; the core converts them
 * (rc_est_adc: code * adc_v_per_code, then the 1/8 divider or the ACS712's 2.5 V zero and
 * 66 mV/A), so the driver never scales, it converts and averages.
 *
 *   pack voltage: ADC0 (pin A0, PF0) through a 1/8 divider (33.6 V full pack -> 4.2 V)
 *   pack current: ADC1 (pin A1, PF1) from an ACS712-30A (2.5 V at 0 A, 66 mV/A, + = discharge)
 *   reference AVcc (5 V, 100 nF on AREF), clk/128 = 125 kHz: 13 ADC clocks = 104 us a
 *   conversion
 *
 * Pure: adc_pair is the sequence of one measurement set: n_avg conversions of each channel,
 * alternating V, I, V, I so both are sampled over the same interval, averaged with rounding;
 * the hardware part runs it from the conversion-complete interrupt.
 */
#ifndef DRV_ADC_H
#define DRV_ADC_H

#include <stdint.h>

#define ADC_CH_PACK_V 0u
#define ADC_CH_PACK_I 1u
#define ADC_PAIR_IDLE 0xFFu /* adc_pair_done: the set is complete, nothing more to convert */
#define ADC_PAIR_BUSY 0xFEu /* adc_pair_start: the previous set has not finished */
#define ADC_AVG_MAX 32u     /* 32 x 1023 fits the uint16_t sums */

typedef struct {
    uint16_t sum[2];  /* codes summed this set, [0] voltage, [1] current */
    uint16_t code[2]; /* the last complete set's averages, 0..1023 */
    uint8_t channel[2];
    uint8_t n_avg;    /* conversions per channel per set, 1..ADC_AVG_MAX */
    uint8_t next;     /* index of the conversion in progress, 0..2 n_avg - 1 */
    uint8_t busy;     /* a set is being converted */
    uint8_t fresh;    /* a set completed since the last adc_pair_take */
    uint16_t overruns; /* adc_pair_start called while busy */
} adc_pair;

/* Channels of the voltage and the current (0..15), conversions per channel (clamped to
 * 1..ADC_AVG_MAX). */
void adc_pair_init(adc_pair *s, uint8_t ch_v, uint8_t ch_i, uint8_t n_avg);

/* Begin a set: returns the channel to convert first, or ADC_PAIR_BUSY (counted in overruns)
 * when the previous set is still running. */
uint8_t adc_pair_start(adc_pair *s);

/* The conversion in progress finished with code (0..1023): returns the channel to convert
 * next, or ADC_PAIR_IDLE when the set is complete (the averages are then in code[]). */
uint8_t adc_pair_done(adc_pair *s, uint16_t code);

/* The last averages into v_code and i_code; returns 1 when they are new since the last take
 * (rc_inputs.adc_fresh), 0 otherwise (the previous values again). */
uint8_t adc_pair_take(adc_pair *s, uint16_t *v_code, uint16_t *i_code);

/* ADMUX for a single-ended channel with the AVcc reference (REFS0, right adjusted), and the
 * ADCSRB MUX5 bit (channels 8..15) that goes with it. */
uint8_t adc_admux(uint8_t channel);
uint8_t adc_mux5(uint8_t channel);

#endif /* DRV_ADC_H */
