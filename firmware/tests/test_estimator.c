/* Estimator: boot calibration at rest on any tilt (and what makes it wait), stored
 * accelerometer offsets, the tilt's recovery from a wrong start, forward angle from the accelerometer and the
 * gyro, encoder speed and lateral joint angle, pack voltage and current from the ADC codes.
 * The core runs disarmed here: the estimator runs in every mode after calibration. */
#include "rc_test_util.h"

static double gyro_rad_s_per_lsb(const rc_params *p) {
    return (TEST_PI / 180.0) / p->gyro_lsb_per_dps;
}

/* ---- calibration ----------------------------------------------------------------------- */

static void test_gyro_offset_removed_after_calibration(void **state) {
    (void)state;
    const int16_t off_diff[3] = {37, -52, 18}, off_pend[3] = {-11, 25, 7};
    rig r;
    rig_init(&r, NULL);
    memcpy(r.in.gyro_diff, off_diff, sizeof off_diff);
    memcpy(r.in.gyro_pend, off_pend, sizeof off_pend);
    rig_calibrate(&r);
    const double s = gyro_rad_s_per_lsb(&r.p);
    for (int k = 0; k < 3; ++k) {
        assert_near(r.ctx.gyro_bias_diff[k], off_diff[k] * s, 1e-7);
        assert_near(r.ctx.gyro_bias_pend[k], off_pend[k] * s, 1e-7);
    }
    /* the same raw offsets afterwards read as a box at rest */
    rig_run(&r, rig_ticks_for(&r, 2.0));
    assert_near(r.out.forward_rate_rad_s, 0.0, 1e-6);
    assert_near(r.out.shell_roll_rate, 0.0, 1e-6);
    assert_near(r.out.forward_rad, 0.0, 1e-6);
    assert_near(r.out.lateral_rad, 0.0, 1e-6);
    assert_near(r.out.speed_mps, 0.0, 1e-6);
}

static void test_gyro_rate_on_top_of_offset_integrates_to_forward_angle(void **state) {
    (void)state;
    rc_params p;
    rc_params_default(&p);
    p.accel_gate_g = 0.0f; /* no accelerometer correction: the gyro alone moves the angle */
    const int16_t off[3] = {37, -52, 18};
    const int16_t rate_lsb = 131; /* about the shaft (y) */
    rig r;
    rig_init(&r, &p);
    memcpy(r.in.gyro_diff, off, sizeof off);
    rig_calibrate(&r);
    r.in.gyro_diff[1] = (int16_t)(off[1] + rate_lsb);
    const double w = rate_lsb * gyro_rad_s_per_lsb(&p); /* box rate about +y, rad/s */
    const double dt = r.tick_us * 1e-6;
    const int n = 50;
    for (int k = 1; k <= n; ++k) {
        rig_tick(&r);
        /* a turn about +y swings the box backwards: forward rate = -w */
        assert_near(r.out.forward_rate_rad_s, -w, 1e-6);
        /* one gyro step on the unit up vector turns it by atan(w dt) exactly */
        assert_near(r.out.forward_rad, -k * atan(w * dt), 1e-5);
    }
}

static void test_stored_accelerometer_offsets_are_removed(void **state) {
    (void)state;
    const int16_t err[3] = {150, -90, 70}; /* LSB: the unit's zero-g errors */
    rc_params p;
    rc_params_default(&p);
    const double a = TEST_G0 / p.accel_lsb_per_g;
    p.accel_off_x = (float)(err[0] * a); /* what its six-position calibration stored */
    p.accel_off_y = (float)(err[1] * a);
    p.accel_off_z = (float)(err[2] * a);
    rig r;
    rig_init(&r, &p);
    for (int k = 0; k < 3; ++k) r.in.accel_diff[k] = (int16_t)(r.in.accel_diff[k] + err[k]);
    rig_calibrate(&r);
    assert_near(r.out.forward_rad, 0.0, 1e-5);
    rig_run(&r, rig_ticks_for(&r, 5.0));
    assert_near(r.out.forward_rad, 0.0, 1e-5);
    assert_near(r.out.lateral_rad, 0.0, 1e-5);
}

/* ---- boot calibration anywhere: at rest, on any tilt ------------------------------------ */

static void test_boot_on_a_tilt_starts_at_that_tilt(void **state) {
    (void)state;
    const double degs[] = {8.0, 31.5, -45.0};
    for (size_t i = 0; i < sizeof degs / sizeof degs[0]; ++i) {
        rig r;
        rig_init(&r, NULL);
        rig_set_box_tilt(&r, degs[i] * TEST_PI / 180.0); /* a held rover resting on a slope */
        rig_calibrate(&r);
        const double expected = atan2(r.in.accel_diff[0], r.in.accel_diff[2]);
        assert_near(r.out.forward_rad, expected, 1e-5); /* the very first estimate */
        rig_run(&r, rig_ticks_for(&r, 10.0));
        assert_near(r.out.forward_rad, expected, 1e-4);
        assert_int_equal(r.out.calib_state, RC_CAL_DONE);
    }
}

/* Runs n ticks, each with the box gyro's y sample from rate_lsb(k); returns the mode. */
static int run_with_gyro(rig *r, int n, int16_t base, int16_t swing) {
    for (int k = 0; k < n; ++k) {
        r->in.gyro_diff[1] = (int16_t)(base + ((k / 5) % 2 ? swing : 0));
        rig_tick(r);
    }
    return r->out.mode;
}

static void test_calibration_waits_while_the_gyro_moves_and_says_why(void **state) {
    (void)state;
    rig r;
    rig_init(&r, NULL);
    /* rocking: the rate steps by 2x the tolerance every 5 ticks, for 3 calibration times */
    const int16_t swing = (int16_t)lround(2.0 * r.p.calib_gyro_tol_dps * r.p.gyro_lsb_per_dps);
    const int n_cal = rig_ticks_for(&r, r.p.calibration_s);
    assert_int_equal(run_with_gyro(&r, 3 * n_cal, -40, swing), RC_MODE_CALIBRATING);
    assert_int_equal(r.out.calib_state, RC_CAL_GYRO_MOVED);
    assert_int_equal(rig_command(&r, 0.0f, 0.0f, 1), RC_CMD_NOT_CALIBRATED);
    /* then at rest (offset -40 LSB): done one calibration time after the last motion */
    r.in.gyro_diff[1] = -40;
    int n = 0;
    while (r.out.mode == RC_MODE_CALIBRATING) {
        rig_tick(&r);
        assert_true(++n <= n_cal + 1);
    }
    assert_true(n >= n_cal - 1);
    assert_int_equal(r.out.calib_state, RC_CAL_DONE);
    assert_near(r.ctx.gyro_bias_diff[1], -40 * gyro_rad_s_per_lsb(&r.p), 1e-7);
}

static void test_calibration_restarts_on_accelerometer_and_joint_motion(void **state) {
    (void)state;
    rig r;
    rig_init(&r, NULL);
    const int half = rig_ticks_for(&r, 0.5 * r.p.calibration_s);
    rig_run(&r, half);
    r.in.accel_diff[0] = (int16_t)lround(2.0 * r.p.calib_accel_tol_g * r.p.accel_lsb_per_g);
    rig_run(&r, half + 2); /* the restart at the step makes this window too short */
    assert_int_equal(r.out.mode, RC_MODE_CALIBRATING);
    assert_int_equal(r.out.calib_state, RC_CAL_ACCEL_MOVED);
    /* the forward joint turns by twice the tolerance (both motors together) */
    const double counts_per_rad = r.p.counts_per_turn * r.p.gear_ratio / (2.0 * TEST_PI);
    rig_roll(&r, (int32_t)lround(2.0 * r.p.calib_joint_tol_rad * counts_per_rad));
    rig_run(&r, half + 2);
    assert_int_equal(r.out.mode, RC_MODE_CALIBRATING);
    assert_int_equal(r.out.calib_state, RC_CAL_JOINT_MOVED);
}

static void test_motors_hold_the_joints_while_calibrating(void **state) {
    (void)state;
    rig r;
    rig_init(&r, NULL);
    rig_tick(&r);
    assert_near(r.out.current_a[0], 0.0, 1e-6); /* at the boot angle: nothing to do */
    /* the pendulum pushed forward by 0.1 deg relative to the shell: both motors push back */
    const double counts_per_rad = r.p.counts_per_turn * r.p.gear_ratio / (2.0 * TEST_PI);
    rig_roll(&r, (int32_t)lround(0.1 * TEST_PI / 180.0 * counts_per_rad));
    rig_tick(&r);
    assert_true(r.out.current_a[0] < 0.0f && r.out.current_a[1] < 0.0f);
    assert_near(r.out.current_a[0], r.out.current_a[1], 1e-6);
    /* a lateral offset (motor 1 ahead of motor 2) gets opposite currents */
    rig r2;
    rig_init(&r2, NULL);
    rig_tick(&r2);
    r2.in.encoder[0] += 200;
    r2.in.encoder[1] -= 200;
    rig_tick(&r2);
    assert_true(r2.out.current_a[0] < 0.0f && r2.out.current_a[1] > 0.0f);
    assert_int_equal(r2.out.mode, RC_MODE_CALIBRATING);
}

static void test_tilt_recovers_from_a_wrong_start(void **state) {
    (void)state;
    rig r;
    rig_init(&r, NULL);
    const double theta = 20.0 * TEST_PI / 180.0;
    rig_set_box_tilt(&r, theta);
    rig_calibrate(&r);
    /* knock the estimate 40 deg off (as a bad start would), box still at rest */
    const float wrong = (float)(theta - 40.0 * TEST_PI / 180.0);
    r.ctx.up[0] = sinf(wrong);
    r.ctx.up[1] = 0.0f;
    r.ctx.up[2] = cosf(wrong);
    rig_run(&r, rig_ticks_for(&r, 1.0));
    const double e1 = fabs(r.out.forward_rad - theta);
    assert_true(e1 < 40.0 * TEST_PI / 180.0); /* moving back, not away */
    rig_run(&r, rig_ticks_for(&r, 8.0 * r.p.tilt_tau_s));
    assert_near(r.out.forward_rad, theta, 40.0 * TEST_PI / 180.0 * exp(-7.0) + 2e-4);
}

/* ---- forward angle from the accelerometer ------------------------------------------------ */

static void test_level_box_reads_forward_angle_zero(void **state) {
    (void)state;
    rig r;
    rig_init(&r, NULL);
    rig_calibrate(&r);
    assert_near(r.out.forward_rad, 0.0, 1e-7); /* the very first estimate */
    rig_run(&r, rig_ticks_for(&r, 3.0));
    assert_near(r.out.forward_rad, 0.0, 1e-7);
    assert_near(r.out.lateral_rad, 0.0, 1e-7);
}

static void test_tilted_box_reads_its_forward_angle(void **state) {
    (void)state;
    const double degs[] = {10.0, -25.0, 40.0};
    for (size_t i = 0; i < sizeof degs / sizeof degs[0]; ++i) {
        rig r;
        rig_init(&r, NULL);
        rig_calibrate(&r); /* calibrated level (the pendulum hangs straight at boot) */
        const double theta = degs[i] * TEST_PI / 180.0;
        rig_set_box_tilt(&r, theta);
        /* the angle the raw counts describe */
        const double expected = atan2(r.in.accel_diff[0], r.in.accel_diff[2]);
        assert_near(expected, theta, 2e-4); /* counts quantise the tilt */
        /* the complementary filter pulls towards it with tilt_tau_s: 20 time constants.
         * In float the pull k (fc - u), k = dt / (tau + dt), stops moving u once it is below
         * half an ulp of u, so the filter settles within about FLT_EPSILON / k of the target
         * (6e-5 rad, 0.003 deg, at 10 ms and 5 s; 2e-5 rad seen at 40 deg). */
        const double dt = r.tick_us * 1e-6, k = dt / (r.p.tilt_tau_s + dt);
        rig_run(&r, rig_ticks_for(&r, 20.0 * r.p.tilt_tau_s));
        assert_near(r.out.forward_rad, expected, 1e-6 + 2.0 * FLT_EPSILON / k);
        assert_near(r.out.lateral_rad, 0.0, 1e-6);
        assert_near(r.out.forward_rate_rad_s, 0.0, 1e-9);
    }
}

/* ---- encoders -------------------------------------------------------------------------- */

static void test_speed_is_radius_times_joint_rate_in_steady_rolling(void **state) {
    (void)state;
    const int32_t counts[] = {300, -450, 1000};
    const double tilt_deg[] = {0.0, 12.0, -8.0};
    for (size_t i = 0; i < 3; ++i) {
        for (size_t j = 0; j < 3; ++j) {
            rig r;
            rig_init(&r, NULL);
            rig_calibrate(&r);
            if (tilt_deg[j] != 0.0) {
                /* the box sits still at the forward angle that keeps the speed steady */
                rig_set_box_tilt(&r, tilt_deg[j] * TEST_PI / 180.0);
                rig_run(&r, rig_ticks_for(&r, 20.0 * r.p.tilt_tau_s));
            }
            const double v = r.p.shell_radius_m * rig_joint_rate_of_counts(&r, counts[i]);
            const int n = rig_ticks_for(&r, 1.0);
            for (int k = 0; k < n; ++k) {
                rig_roll(&r, counts[i]);
                rig_tick(&r);
                if (k >= n / 2) {
                    assert_near(r.out.speed_mps, v, 1e-4 * fabs(v));
                    /* the derivative of the speed sees the counts' float rounding */
                    assert_near(r.out.accel_mps2, 0.0, 1e-2);
                }
            }
        }
    }
}

/* Far from home and across the int32 wrap of the counters the speed stays encoder-exact
 * (the counts are differenced as integers, not as floats). */
static void test_speed_stays_exact_after_kilometres_and_across_the_counter_wrap(void **state) {
    (void)state;
    const int32_t starts[] = {40000000, INT32_MAX - 20000}; /* ~1.6 km rolled; just before wrap */
    for (size_t i = 0; i < 2; ++i) {
        rig r;
        rig_init(&r, NULL);
        r.in.encoder[0] = r.in.encoder[1] = starts[i];
        rig_calibrate(&r);
        const int32_t per_tick = 1033; /* about 1 m/s */
        const double v = r.p.shell_radius_m * rig_joint_rate_of_counts(&r, per_tick);
        for (int k = 0; k < rig_ticks_for(&r, 1.0); ++k) {
            r.in.encoder[0] = (int32_t)((uint32_t)r.in.encoder[0] + (uint32_t)per_tick);
            r.in.encoder[1] = (int32_t)((uint32_t)r.in.encoder[1] + (uint32_t)per_tick);
            rig_tick(&r);
            if (k > 20) assert_near(r.out.speed_mps, v, 1e-4 * v);
        }
    }
}

static void test_shell_spin_is_box_rate_plus_joint_rate(void **state) {
    (void)state;
    rig r;
    rig_init(&r, NULL);
    rig_calibrate(&r);
    const int16_t rate_lsb = 131;
    const int32_t N = 300;
    r.in.gyro_diff[1] = rate_lsb;
    const double w = rate_lsb * gyro_rad_s_per_lsb(&r.p);
    const double v = r.p.shell_radius_m * (w + rig_joint_rate_of_counts(&r, N));
    for (int k = 0; k < rig_ticks_for(&r, 0.5); ++k) {
        rig_roll(&r, N);
        rig_tick(&r);
    }
    assert_near(r.out.speed_mps, v, 1e-4 * fabs(v));
}

static void test_encoder_difference_is_lateral_joint_angle(void **state) {
    (void)state;
    rig r;
    rig_init(&r, NULL);
    rig_calibrate(&r);
    const int32_t d = 1500; /* motor 1 ahead, motor 2 behind by d counts */
    r.in.encoder[0] = d;
    r.in.encoder[1] = -d;
    rig_run(&r, rig_ticks_for(&r, 0.5));
    const double q = 2.0 * TEST_PI * d / (r.p.counts_per_turn * r.p.gear_ratio);
    assert_near(r.out.lateral_joint_rad, q, 1e-6);
    assert_near(r.out.lateral_joint_rate, 0.0, 1e-6);
    /* the box is level, so the pendulum's world lateral angle is the joint angle */
    assert_near(r.out.lateral_rad, q, 1e-5);
    assert_near(r.out.speed_mps, 0.0, 1e-6); /* a pure difference is no forward motion */
}

/* ---- pack ADC -------------------------------------------------------------------------- */

static void test_adc_codes_give_pack_volts_and_amps(void **state) {
    (void)state;
    rig r;
    rig_init(&r, NULL);
    rig_calibrate(&r);
    const rc_params *p = &r.p;
    const uint16_t codes[][2] = {{812, 590}, {0, 0}, {1023, 1023}, {640, 512}};
    for (size_t i = 0; i < sizeof codes / sizeof codes[0]; ++i) {
        r.in.adc_pack_v = codes[i][0];
        r.in.adc_pack_i = codes[i][1];
        r.in.adc_fresh = 1;
        rig_tick(&r);
        const double v = codes[i][0] * (double)p->adc_v_per_code / p->pack_divider;
        const double a =
            (codes[i][1] * (double)p->adc_v_per_code - p->current_zero_v) / p->current_v_per_a;
        assert_near(r.out.pack_v, v, 1e-5 * (1.0 + fabs(v)));
        assert_near(r.out.pack_a, a, 1e-5 * (1.0 + fabs(a)));
        /* codes that were not converted this tick are ignored: the last reading holds */
        r.in.adc_pack_v = 3;
        r.in.adc_pack_i = 1000;
        r.in.adc_fresh = 0;
        rig_run(&r, 3);
        assert_near(r.out.pack_v, v, 1e-5 * (1.0 + fabs(v)));
        assert_near(r.out.pack_a, a, 1e-5 * (1.0 + fabs(a)));
    }
}

static void test_adc_read_in_every_mode_including_calibration(void **state) {
    (void)state;
    rig r;
    rig_init(&r, NULL);
    const rc_params *p = &r.p;
    r.in.adc_pack_v = 745;
    r.in.adc_pack_i = 560;
    r.in.adc_fresh = 1;
    rig_tick(&r);
    assert_int_equal(r.out.mode, RC_MODE_CALIBRATING);
    assert_near(r.out.pack_v, 745 * (double)p->adc_v_per_code / p->pack_divider, 1e-4);
    assert_near(r.out.pack_a, (560 * (double)p->adc_v_per_code - p->current_zero_v) /
                                  p->current_v_per_a, 1e-4);
}

int main(void) {
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_gyro_offset_removed_after_calibration),
        cmocka_unit_test(test_gyro_rate_on_top_of_offset_integrates_to_forward_angle),
        cmocka_unit_test(test_stored_accelerometer_offsets_are_removed),
        cmocka_unit_test(test_boot_on_a_tilt_starts_at_that_tilt),
        cmocka_unit_test(test_calibration_waits_while_the_gyro_moves_and_says_why),
        cmocka_unit_test(test_calibration_restarts_on_accelerometer_and_joint_motion),
        cmocka_unit_test(test_motors_hold_the_joints_while_calibrating),
        cmocka_unit_test(test_tilt_recovers_from_a_wrong_start),
        cmocka_unit_test(test_level_box_reads_forward_angle_zero),
        cmocka_unit_test(test_tilted_box_reads_its_forward_angle),
        cmocka_unit_test(test_speed_is_radius_times_joint_rate_in_steady_rolling),
        cmocka_unit_test(test_speed_stays_exact_after_kilometres_and_across_the_counter_wrap),
        cmocka_unit_test(test_shell_spin_is_box_rate_plus_joint_rate),
        cmocka_unit_test(test_encoder_difference_is_lateral_joint_angle),
        cmocka_unit_test(test_adc_codes_give_pack_volts_and_amps),
        cmocka_unit_test(test_adc_read_in_every_mode_including_calibration),
    };
    return cmocka_run_group_tests_name("estimator", tests, NULL, NULL);
}
