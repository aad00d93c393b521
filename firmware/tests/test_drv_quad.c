/* Quadrature decoder (avr/drivers/drv_quad): a simulated HEDL shaft against the decoder.
 *
 * The shaft's lines are defined here from the encoder's waveform, independently of the
 * decoder's table: with the true position p in counts (4 per line period), channel A is high
 * for p mod 4 in {1, 2} and channel B, a quarter period behind, for p mod 4 in {2, 3}. Moving
 * forward A therefore leads B. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>

#include <cmocka.h>

#include "drv_quad.h"
#include "rc_test_util.h"

static uint8_t line_a(int64_t p) {
    const int64_t m = ((p % 4) + 4) % 4;
    return (uint8_t)(m == 1 || m == 2);
}

static uint8_t line_b(int64_t p) {
    const int64_t m = ((p % 4) + 4) % 4;
    return (uint8_t)(m == 2 || m == 3);
}

static void sample(quad_state *q, int64_t p) { quad_step(q, line_a(p), line_b(p)); }

/* xorshift32: a reproducible stream for the random walks */
static uint32_t rng_state = 0x9E3779B9u;
static uint32_t rng(void) {
    rng_state ^= rng_state << 13;
    rng_state ^= rng_state >> 17;
    rng_state ^= rng_state << 5;
    return rng_state;
}

static void test_one_motor_turn_forward_then_back_counts_2000_each_way(void **state) {
    (void)state;
    quad_state q;
    quad_init(&q, line_a(0), line_b(0));
    for (int64_t p = 1; p <= 2000; ++p) sample(&q, p);
    assert_int_equal(quad_count(&q), 2000);
    for (int64_t p = 1999; p >= -2000; --p) sample(&q, p);
    assert_int_equal(quad_count(&q), -2000);
    assert_int_equal(q.errors, 0);
}

static void test_each_single_edge_moves_the_count_by_one_with_its_sign(void **state) {
    (void)state;
    for (int64_t start = 0; start < 4; ++start) {
        quad_state q;
        quad_init(&q, line_a(start), line_b(start));
        assert_int_equal(quad_step(&q, line_a(start + 1), line_b(start + 1)), 1);
        assert_int_equal(quad_step(&q, line_a(start), line_b(start)), -1);
        assert_int_equal(quad_step(&q, line_a(start), line_b(start)), 0); /* no edge */
        assert_int_equal(quad_count(&q), 0);
        assert_int_equal(q.errors, 0);
    }
}

static void test_random_walk_with_reversals_tracks_the_true_position_exactly(void **state) {
    (void)state;
    int64_t p = 12345; /* the decoder starts from whatever the lines are at boot */
    quad_state q;
    quad_init(&q, line_a(p), line_b(p));
    const int64_t p0 = p;
    for (int k = 0; k < 200000; ++k) {
        p += (int64_t)(rng() % 3u) - 1; /* -1, 0 or +1 count between two samples */
        sample(&q, p);
    }
    assert_int_equal(quad_count(&q), (int32_t)(p - p0));
    assert_int_equal(q.errors, 0);
}

static void test_steady_speeds_below_one_count_per_sample_are_exact(void **state) {
    (void)state;
    const double speeds[] = {0.05, 0.37, 0.81, 0.999, -0.5, -0.93};
    for (size_t s = 0; s < sizeof speeds / sizeof speeds[0]; ++s) {
        quad_state q;
        quad_init(&q, line_a(0), line_b(0));
        int64_t p = 0;
        for (int k = 1; k <= 20000; ++k) {
            p = (int64_t)floor(speeds[s] * k); /* shaft position at the k-th sample */
            sample(&q, p);
        }
        assert_int_equal(quad_count(&q), (int32_t)p);
        assert_int_equal(q.errors, 0);
    }
}

/* The twin's encoder model (sim/sensors.py, EncoderModel.counts) reports
 * floor(angle / 2 pi * 2000) for a shaft that starts at 0 rad: the decoder, sampling the lines
 * of a swinging and drifting shaft often enough, hands the core the same number at every
 * control tick. */
static void test_counts_equal_the_twins_encoder_model_at_every_tick(void **state) {
    (void)state;
    const double cpt = 2000.0, dt = 2e-6; /* sample period: < 1 count at the top speed */
    quad_state q;
    quad_init(&q, line_a(0), line_b(0));
    for (int k = 1; k <= 500000; ++k) {
        const double t = k * dt;
        /* motor angle, rad: a 3 Hz swing of 2 turns on a 40 rad/s drift (peak 277 rad/s) */
        const double angle = 4.0 * TEST_PI * sin(2.0 * TEST_PI * 3.0 * t) + 40.0 * t;
        const int64_t twin = (int64_t)floor(angle / (2.0 * TEST_PI) * cpt);
        sample(&q, twin);
        if (k % 5000 == 0) assert_int_equal(quad_count(&q), (int32_t)twin); /* 10 ms tick */
    }
    assert_int_equal(q.errors, 0);
}

/* Between one and two counts per sample the interrupt sees two edges at once now and then:
 * each such sample is one error, and the count falls behind by exactly two counts for each. */
static void test_too_fast_for_the_samples_missed_edges_counted_as_errors(void **state) {
    (void)state;
    const double speeds[] = {1.3, 1.75, -1.5};
    for (size_t s = 0; s < sizeof speeds / sizeof speeds[0]; ++s) {
        quad_state q;
        quad_init(&q, line_a(0), line_b(0));
        int64_t p = 0, prev = 0, doubles = 0, missed = 0;
        for (int k = 1; k <= 10000; ++k) {
            p = (int64_t)floor(speeds[s] * k);
            const int64_t d = p - prev;
            if (d == 2 || d == -2) {
                ++doubles;
                missed += d;
            }
            prev = p;
            sample(&q, p);
        }
        assert_true(doubles > 0);
        assert_int_equal(q.errors, doubles);
        assert_int_equal(quad_count(&q), (int32_t)(p - missed));
    }
}

static void test_random_dropped_samples_each_double_step_is_one_error(void **state) {
    (void)state;
    quad_state q;
    quad_init(&q, line_a(0), line_b(0));
    int64_t p = 0, missed = 0, doubles = 0;
    for (int k = 0; k < 100000; ++k) {
        const uint32_t r = rng() % 16u;
        int64_t d = (int64_t)(r % 3u) - 1;
        if (r == 15u) d = (rng() & 1u) ? 2 : -2; /* a sample lost: two edges between reads */
        if (d == 2 || d == -2) {
            ++doubles;
            missed += d;
        }
        p += d;
        sample(&q, p);
    }
    assert_true(doubles > 1000);
    assert_int_equal(q.errors, doubles);
    assert_int_equal(quad_count(&q), (int32_t)(p - missed));
}

/* Three counts between two samples look like one count the other way: not detectable from
 * the lines, which is why the interrupt must keep up (docs/drivers.md gives the speed limit). */
static void test_three_counts_between_samples_alias_to_one_back_undetected(void **state) {
    (void)state;
    quad_state q;
    quad_init(&q, line_a(0), line_b(0));
    sample(&q, 3);
    assert_int_equal(quad_count(&q), -1);
    assert_int_equal(q.errors, 0);
}

static void test_count_wraps_modulo_2_32_and_differences_stay_right(void **state) {
    (void)state;
    quad_state q;
    quad_init(&q, line_a(0), line_b(0));
    q.count = 0x7FFFFFFDu; /* INT32_MAX - 2, a position 1.07e6 motor turns out */
    const int32_t before = quad_count(&q);
    assert_int_equal(before, INT32_MAX - 2);
    for (int64_t p = 1; p <= 8; ++p) sample(&q, p);
    const int32_t after = quad_count(&q);
    assert_int_equal(after, INT32_MIN + 5);
    /* what the core's estimator takes: the difference modulo 2^32 */
    assert_int_equal((int32_t)((uint32_t)after - (uint32_t)before), 8);
    for (int64_t p = 7; p >= -8; --p) sample(&q, p);
    assert_int_equal(quad_count(&q), INT32_MAX - 2 - 8);
}

static void test_error_counter_saturates_instead_of_wrapping(void **state) {
    (void)state;
    quad_state q;
    quad_init(&q, 0, 0);
    for (uint32_t k = 0; k < 70000u; ++k) {
        const uint8_t level = (uint8_t)((k + 1u) & 1u); /* both lines toggle together */
        quad_step(&q, level, level);
    }
    assert_int_equal(q.errors, 0xFFFF);
    assert_int_equal(quad_count(&q), 0);
}

int main(void) {
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_one_motor_turn_forward_then_back_counts_2000_each_way),
        cmocka_unit_test(test_each_single_edge_moves_the_count_by_one_with_its_sign),
        cmocka_unit_test(test_random_walk_with_reversals_tracks_the_true_position_exactly),
        cmocka_unit_test(test_steady_speeds_below_one_count_per_sample_are_exact),
        cmocka_unit_test(test_counts_equal_the_twins_encoder_model_at_every_tick),
        cmocka_unit_test(test_too_fast_for_the_samples_missed_edges_counted_as_errors),
        cmocka_unit_test(test_random_dropped_samples_each_double_step_is_one_error),
        cmocka_unit_test(test_three_counts_between_samples_alias_to_one_back_undetected),
        cmocka_unit_test(test_count_wraps_modulo_2_32_and_differences_stay_right),
        cmocka_unit_test(test_error_counter_saturates_instead_of_wrapping),
    };
    return cmocka_run_group_tests_name("drv_quad", tests, NULL, NULL);
}
