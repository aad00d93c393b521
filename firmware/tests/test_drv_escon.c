/* ESCON set values (avr/drivers/drv_escon): the PWM duty of the ESCON 50/5's "PWM set value"
 * input, 10 % = -I_full, 50 % = 0 A, 90 % = +I_full (ESCON 50/5 hardware reference), against
 * that closed form, and the enable logic by core mode. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdlib.h>

#include <cmocka.h>

#include "drv_escon.h"
#include "rc_test_util.h"

#define TOP 1023u
#define FULL 5.0f /* A: the boot table's current limit, the drives' I_full */

/* The closed form, in double: round(top (0.1 + 0.8 (I + I_full) / (2 I_full))). */
static long duty_expected(double amps, double full) {
    return lround(TOP * (0.1 + 0.8 * (amps + full) / (2.0 * full)));
}

static void test_end_points_and_zero_are_10_50_and_90_percent(void **state) {
    (void)state;
    assert_int_equal(escon_duty(-FULL, FULL, TOP), lround(0.1 * TOP));
    assert_int_equal(escon_duty(0.0f, FULL, TOP), lround(0.5 * TOP));
    assert_int_equal(escon_duty(FULL, FULL, TOP), lround(0.9 * TOP));
}

static void test_linear_in_between_to_within_rounding(void **state) {
    (void)state;
    for (int k = -500; k <= 500; ++k) {
        const double amps = FULL * k / 500.0;
        const long d = escon_duty((float)amps, FULL, TOP);
        assert_true(labs(d - duty_expected(amps, FULL)) <= 1); /* float vs double rounding */
        /* and back: within half a step of the PWM (0.8 * top steps span 2 I_full) */
        assert_near(escon_current((uint16_t)d, FULL, TOP), amps, FULL / (0.8 * TOP) + 1e-5);
    }
}

static void test_beyond_the_limit_clamps_to_10_or_90_percent(void **state) {
    (void)state;
    const float over[] = {5.0001f, 7.5f, 1e6f, INFINITY};
    for (size_t k = 0; k < sizeof over / sizeof over[0]; ++k) {
        assert_int_equal(escon_duty(over[k], FULL, TOP), escon_duty(FULL, FULL, TOP));
        assert_int_equal(escon_duty(-over[k], FULL, TOP), escon_duty(-FULL, FULL, TOP));
    }
}

static void test_nan_or_an_unusable_full_scale_commands_zero_current(void **state) {
    (void)state;
    const uint16_t zero = escon_duty(0.0f, FULL, TOP);
    assert_int_equal(escon_duty(NAN, FULL, TOP), zero);
    assert_int_equal(escon_duty(2.0f, 0.0f, TOP), zero);
    assert_int_equal(escon_duty(2.0f, -5.0f, TOP), zero);
    assert_int_equal(escon_duty(2.0f, NAN, TOP), zero);
    assert_int_equal(escon_duty(INFINITY, INFINITY, TOP), zero);
}

static void test_motors_enabled_only_when_holding_armed_or_braking_in_failsafe(void **state) {
    (void)state;
    for (int mode = 0; mode < 256; ++mode) {
        const int want = mode == RC_MODE_ARMED || mode == RC_MODE_FAILSAFE ||
                         mode == RC_MODE_CALIBRATING;
        assert_int_equal(escon_enabled((uint8_t)mode), want);
    }
}

int main(void) {
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_end_points_and_zero_are_10_50_and_90_percent),
        cmocka_unit_test(test_linear_in_between_to_within_rounding),
        cmocka_unit_test(test_beyond_the_limit_clamps_to_10_or_90_percent),
        cmocka_unit_test(test_nan_or_an_unusable_full_scale_commands_zero_current),
        cmocka_unit_test(test_motors_enabled_only_when_holding_armed_or_braking_in_failsafe),
    };
    return cmocka_run_group_tests_name("drv_escon", tests, NULL, NULL);
}
