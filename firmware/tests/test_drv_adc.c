/* Pack ADC (avr/drivers/drv_adc): the conversion sequence of one voltage/current set, its
 * averaging, the ADMUX values (ATmega2560 datasheet 2549Q tables 26-3 and 26-4), and the codes
 * it hands over read by the core as the pack's volts and amps. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>

#include <cmocka.h>

#include "drv_adc.h"
#include "rc_test_util.h"

static void test_admux_selects_avcc_and_the_single_ended_channel(void **state) {
    (void)state;
    /* REFS1:0 = 01 (AVcc, bit 6), MUX4:0 = channel for ADC0..7; ADC8..15 add MUX5 (ADCSRB 3) */
    assert_int_equal(adc_admux(ADC_CH_PACK_V), 0x40);
    assert_int_equal(adc_admux(ADC_CH_PACK_I), 0x41);
    assert_int_equal(adc_mux5(ADC_CH_PACK_V), 0);
    assert_int_equal(adc_admux(9), 0x41);
    assert_int_equal(adc_mux5(9), 0x08);
}

static void test_a_set_alternates_the_channels_and_rounds_the_mean(void **state) {
    (void)state;
    adc_pair s;
    adc_pair_init(&s, ADC_CH_PACK_V, ADC_CH_PACK_I, 4);
    const uint16_t v[4] = {716, 717, 716, 717}, i[4] = {647, 649, 650, 650};
    assert_int_equal(adc_pair_start(&s), ADC_CH_PACK_V);
    for (int k = 0; k < 4; ++k) {
        assert_int_equal(adc_pair_done(&s, v[k]), ADC_CH_PACK_I);
        assert_int_equal(adc_pair_done(&s, i[k]), k < 3 ? ADC_CH_PACK_V : ADC_PAIR_IDLE);
    }
    uint16_t vc = 0, ic = 0;
    assert_int_equal(adc_pair_take(&s, &vc, &ic), 1);
    assert_int_equal(vc, lround((716 + 717 + 716 + 717) / 4.0)); /* 716.5 -> 717 */
    assert_int_equal(ic, lround((647 + 649 + 650 + 650) / 4.0)); /* 649.0 */
    /* taken: the same codes again, not fresh */
    assert_int_equal(adc_pair_take(&s, &vc, &ic), 0);
    assert_int_equal(vc, 717);
}

static void test_starting_while_a_set_runs_is_an_overrun_that_does_not_disturb_it(void **state) {
    (void)state;
    adc_pair s;
    adc_pair_init(&s, ADC_CH_PACK_V, ADC_CH_PACK_I, 1);
    assert_int_equal(adc_pair_start(&s), ADC_CH_PACK_V);
    assert_int_equal(adc_pair_done(&s, 100), ADC_CH_PACK_I);
    assert_int_equal(adc_pair_start(&s), ADC_PAIR_BUSY);
    assert_int_equal(s.overruns, 1);
    assert_int_equal(adc_pair_done(&s, 200), ADC_PAIR_IDLE);
    uint16_t vc, ic;
    assert_int_equal(adc_pair_take(&s, &vc, &ic), 1);
    assert_int_equal(vc, 100);
    assert_int_equal(ic, 200);
    /* a stray completion while idle changes nothing */
    assert_int_equal(adc_pair_done(&s, 999), ADC_PAIR_IDLE);
    assert_int_equal(adc_pair_take(&s, &vc, &ic), 0);
    assert_int_equal(vc, 100);
}

static void test_full_scale_codes_and_averaging_limits_hold(void **state) {
    (void)state;
    adc_pair s;
    adc_pair_init(&s, 0, 1, 200); /* clamped to ADC_AVG_MAX */
    assert_int_equal(s.n_avg, ADC_AVG_MAX);
    adc_pair_start(&s);
    uint8_t next = 0;
    for (unsigned k = 0; k < 2u * ADC_AVG_MAX; ++k) next = adc_pair_done(&s, 0xFFFFu); /* 10 bit */
    assert_int_equal(next, ADC_PAIR_IDLE);
    uint16_t vc, ic;
    adc_pair_take(&s, &vc, &ic);
    assert_int_equal(vc, 1023);
    assert_int_equal(ic, 1023);
    adc_pair_init(&s, 0, 1, 0);
    assert_int_equal(s.n_avg, 1);
}

/* The ATmega2560 converts Vin to floor(Vin 1024 / Vref) (datasheet 26.7); the core reads a
 * code as code Vref / 1023 (rc_params.adc_v_per_code, as the twin's ADC model): the two differ
 * by 0.1 %, which bounds the error together with one code. */
static void test_codes_of_a_known_pack_read_back_as_its_volts_and_amps_in_the_core(void **state) {
    (void)state;
    const double pack_v = 28.0, pack_a = 10.0, vref = 5.0;
    rig r;
    rig_init(&r, NULL);
    const double pin_v = pack_v * r.p.pack_divider;
    const double pin_i = r.p.current_zero_v + r.p.current_v_per_a * pack_a;
    adc_pair s;
    adc_pair_init(&s, ADC_CH_PACK_V, ADC_CH_PACK_I, 1);
    adc_pair_start(&s);
    adc_pair_done(&s, (uint16_t)floor(pin_v * 1024.0 / vref));
    adc_pair_done(&s, (uint16_t)floor(pin_i * 1024.0 / vref));
    r.in.adc_fresh = adc_pair_take(&s, &r.in.adc_pack_v, &r.in.adc_pack_i);
    rig_tick(&r);
    const double lsb = vref / 1024.0;
    assert_near(r.out.pack_v, pack_v, (lsb + pin_v / 1023.0) / r.p.pack_divider);
    assert_near(r.out.pack_a, pack_a, (lsb + pin_i / 1023.0) / r.p.current_v_per_a);
}

int main(void) {
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_admux_selects_avcc_and_the_single_ended_channel),
        cmocka_unit_test(test_a_set_alternates_the_channels_and_rounds_the_mean),
        cmocka_unit_test(test_starting_while_a_set_runs_is_an_overrun_that_does_not_disturb_it),
        cmocka_unit_test(test_full_scale_codes_and_averaging_limits_hold),
        cmocka_unit_test(test_codes_of_a_known_pack_read_back_as_its_volts_and_amps_in_the_core),
    };
    return cmocka_run_group_tests_name("drv_adc", tests, NULL, NULL);
}
