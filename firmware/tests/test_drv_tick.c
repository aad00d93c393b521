/* Control tick accounting (avr/drivers/drv_tick): overruns and skipped periods from snapshots
 * of the timer interrupt's counter, against a simulated loop whose work times are known, and
 * the Timer4 compare value for the 10 ms period. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>

#include <cmocka.h>

#define F_CPU 16000000UL /* the Mega's clock, for the timer constants below */
#include "drv_tick.h"
#include "drv_tick_avr.h"
#include "rc_test_util.h"

static void test_timer4_compare_value_gives_the_cores_tick(void **state) {
    (void)state;
    /* CTC: f = F_CPU / (N (1 + OCR4A)), datasheet 17.9.2 */
    const double period_s = TICK_AVR_PRESCALE * (1.0 + TICK_AVR_OCR) / (double)F_CPU;
    rc_params p;
    rc_params_default(&p);
    assert_near(period_s, p.tick_s, 1e-9);
    assert_near(period_s * 1e6, TICK_AVR_PERIOD_US, 1e-6);
    assert_int_equal(TICK_AVR_OCR, 2499);
}

static void test_on_time_ticks_count_no_overrun_and_no_skip(void **state) {
    (void)state;
    tick_account a;
    tick_account_init(&a, 500);
    assert_false(tick_due(&a, 500));
    assert_int_equal(tick_account_begin(&a, 500), 0); /* early: nothing counted */
    assert_int_equal(a.ticks, 0);
    for (uint16_t c = 501; c < 601; ++c) {
        assert_true(tick_due(&a, c));
        assert_int_equal(tick_account_begin(&a, c), 1);
        assert_int_equal(tick_account_end(&a, c), 0);
    }
    assert_int_equal(a.ticks, 100);
    assert_int_equal(a.periods, 100);
    assert_int_equal(a.overruns, 0);
    assert_int_equal(a.skipped, 0);
}

static void test_work_past_the_next_tick_is_an_overrun_and_lost_periods_are_skips(void **state) {
    (void)state;
    tick_account a;
    tick_account_init(&a, 0);
    tick_account_begin(&a, 1);
    assert_int_equal(tick_account_end(&a, 2), 1); /* the counter moved during the work */
    assert_int_equal(tick_account_begin(&a, 2), 1); /* next tick starts late, none lost */
    tick_account_end(&a, 2);
    assert_int_equal(tick_account_begin(&a, 5), 3); /* two periods without a tick */
    assert_int_equal(a.overruns, 1);
    assert_int_equal(a.skipped, 2);
    assert_int_equal(a.ticks, 3);
    assert_int_equal(a.periods, 5);
}

static void test_counter_wrap_is_one_period(void **state) {
    (void)state;
    tick_account a;
    tick_account_init(&a, 65534);
    assert_int_equal(tick_account_begin(&a, 65535), 1);
    assert_int_equal(tick_account_begin(&a, 0), 1);
    assert_int_equal(tick_account_begin(&a, 2), 2);
    assert_int_equal(a.skipped, 1);
    assert_int_equal(a.periods, 4);
}

static void test_tick_time_is_jitter_free_and_wraps_like_t_us(void **state) {
    (void)state;
    tick_account a;
    tick_account_init(&a, 0);
    a.periods = 429496u; /* 2^32 us = 429496.7296 periods of 10 ms */
    const uint32_t t0 = tick_time_us(&a, 10000u);
    assert_int_equal(t0, 4294960000u);
    tick_account_begin(&a, 1);
    const uint32_t t1 = tick_time_us(&a, 10000u);
    assert_int_equal(t1, (uint32_t)(4294960000ull + 10000ull - 4294967296ull));
    assert_int_equal((uint32_t)(t1 - t0), 10000u); /* the core's wrap-safe dt */
}

/* A loop simulated in units of periods: the interrupt's counter is floor(t); the loop waits for
 * it to move, begins, works w, ends. Expected overruns and skips follow from the work times
 * alone: an overrun when floor(start + w) > floor(start), and every period that began without a
 * tick of its own is a skip. */
static void test_simulated_loop_with_random_work_times(void **state) {
    (void)state;
    uint32_t x = 12345u;
    tick_account a;
    tick_account_init(&a, 0);
    double t = 0.0;
    uint32_t want_overruns = 0, ticks = 0, last_c = 0;
    for (int k = 0; k < 5000; ++k) {
        uint16_t c = (uint16_t)(uint32_t)floor(t);
        if (!tick_due(&a, c)) { /* wait for the next tick */
            t = floor(t) + 1.0;
            c = (uint16_t)(uint32_t)t;
        }
        assert_true(tick_account_begin(&a, c) >= 1);
        ++ticks;
        last_c = (uint32_t)floor(t); /* the period this tick began in (no 16-bit wrap here) */
        x = x * 1664525u + 1013904223u;
        const double w = 0.05 + 1.6 * (x >> 8) / 16777216.0; /* 0.05..1.65 periods of work */
        const double start = t;
        t += w;
        if (floor(t) > floor(start)) ++want_overruns;
        tick_account_end(&a, (uint16_t)(uint32_t)floor(t));
    }
    assert_int_equal(a.ticks, ticks);
    assert_int_equal(a.overruns, want_overruns);
    assert_int_equal(a.periods, last_c);
    assert_int_equal(a.skipped, last_c - ticks); /* periods that had no tick begin in them */
    assert_true(a.overruns > 100 && a.skipped > 10); /* the work times did overrun */
}

int main(void) {
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_timer4_compare_value_gives_the_cores_tick),
        cmocka_unit_test(test_on_time_ticks_count_no_overrun_and_no_skip),
        cmocka_unit_test(test_work_past_the_next_tick_is_an_overrun_and_lost_periods_are_skips),
        cmocka_unit_test(test_counter_wrap_is_one_period),
        cmocka_unit_test(test_tick_time_is_jitter_free_and_wraps_like_t_us),
        cmocka_unit_test(test_simulated_loop_with_random_work_times),
    };
    return cmocka_run_group_tests_name("drv_tick", tests, NULL, NULL);
}
