/*
 * Pack voltage (ADC0, pin A0) and current (ADC1, pin A1) converted from the ADC interrupt:
 * adc_avr_start begins one set (drv_adc.h: ADC_AVR_AVG conversions of each, ~0.85 ms), the
 * next tick's adc_avr_take hands its averages to rc_inputs.
 */
#ifndef DRV_ADC_AVR_H
#define DRV_ADC_AVR_H

#include <stdint.h>

#define ADC_AVR_AVG 4u /* conversions per channel per set */

/* ADC on, clk/128, digital inputs of A0/A1 off; no conversion yet. */
void adc_avr_init(void);

/* Start a set (no effect, counted, while the last one runs). */
void adc_avr_start(void);

/* The last set's codes; returns rc_inputs.adc_fresh (1 when new since the last take). */
uint8_t adc_avr_take(uint16_t *v_code, uint16_t *i_code);

/* adc_avr_start calls that found the previous set still running. */
uint16_t adc_avr_overruns(void);

#endif /* DRV_ADC_AVR_H */
