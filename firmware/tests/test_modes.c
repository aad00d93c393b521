/* Mode logic (calibrating -> disarmed <-> armed -> failsafe), command validation, tick timing,
 * rc_init parameter checks and the ABI sizes. */
#include "rc_test_util.h"

/* Ticks the boot calibration takes: it ends on the tick whose elapsed time reaches
 * calibration_s (to within half a tick), and always takes at least one sample. */
static int calibration_ticks(const rc_params *p) {
    const long n = lround(p->calibration_s / p->tick_s);
    return n < 1 ? 1 : (int)n;
}

static void assert_motors_off(const rig *r) {
    assert_true(r->out.current_a[0] == 0.0f);
    assert_true(r->out.current_a[1] == 0.0f);
    assert_int_equal(r->out.saturated, 0);
}

/* Runs ticks (rolling at counts_per_tick, no command) until the mode changes from `from`;
 * returns the number of ticks run, failing after max_ticks. */
static int ticks_until_mode_leaves(rig *r, uint8_t from, int32_t counts_per_tick, int max_ticks) {
    for (int k = 1; k <= max_ticks; ++k) {
        rig_roll(r, counts_per_tick);
        rig_tick(r);
        if (r->out.mode != from) return k;
    }
    fail_msg("mode %d did not change within %d ticks", from, max_ticks);
    return -1;
}

/* ---- boot calibration ---------------------------------------------------------------- */

static void test_boot_calibration_refuses_arming(void **state) {
    (void)state;
    rig r;
    rig_init(&r, NULL);
    assert_int_equal(r.ctx.mode, RC_MODE_CALIBRATING);
    const int n_cal = calibration_ticks(&r.p);
    for (int k = 1; k < n_cal; ++k) {
        assert_int_equal(rig_command(&r, 0.5f, 0.0f, 1), RC_CMD_NOT_CALIBRATED);
        rig_tick(&r);
        assert_int_equal(r.out.mode, RC_MODE_CALIBRATING);
        assert_int_equal(r.out.command_status, RC_CMD_NOT_CALIBRATED);
        assert_motors_off(&r);
    }
    /* the refused arm requests never counted as a link */
    assert_int_equal(r.ctx.have_command, 0);
    /* a disarmed command is fine while calibrating and does not end it early */
    assert_int_equal(rig_command(&r, 0.0f, 0.0f, 0), RC_CMD_OK);
    assert_int_equal(r.ctx.mode, RC_MODE_CALIBRATING);
    rig_tick(&r);
    assert_int_equal(r.out.mode, RC_MODE_DISARMED);
    assert_motors_off(&r);
}

static void test_calibration_lasts_calibration_s(void **state) {
    (void)state;
    const float durations[] = {1.0f, 0.37f, 0.25f, 0.0f};
    for (size_t i = 0; i < sizeof durations / sizeof durations[0]; ++i) {
        rc_params p;
        rc_params_default(&p);
        p.calibration_s = durations[i];
        rig r;
        rig_init(&r, &p);
        assert_int_equal(rig_calibrate(&r), calibration_ticks(&p));
    }
}

static void test_arming_after_calibration(void **state) {
    (void)state;
    rig r;
    rig_init(&r, NULL);
    rig_calibrate(&r);
    assert_int_equal(rig_command(&r, 0.0f, 0.0f, 1), RC_CMD_OK);
    assert_int_equal(r.ctx.mode, RC_MODE_ARMED);
    rig_tick(&r);
    assert_int_equal(r.out.mode, RC_MODE_ARMED);
    assert_int_equal(r.out.command_status, RC_CMD_OK);
}

static void drive_with_link(rig *r, float speed, float lateral, int32_t counts_per_tick,
                            double seconds);

/* ---- arming edges and disarm --------------------------------------------------------- */

static void test_disarm_command_then_arm_edge_rearms(void **state) {
    (void)state;
    rig r;
    rig_init(&r, NULL);
    rig_arm(&r);
    assert_int_equal(rig_command(&r, 0.0f, 0.0f, 0), RC_CMD_OK);
    assert_int_equal(r.ctx.mode, RC_MODE_FAILSAFE); /* a controlled stop: at rest already */
    rig_run(&r, rig_ticks_for(&r, r.p.still_time_s) + 1);
    assert_int_equal(r.out.mode, RC_MODE_DISARMED);
    /* the disarm command was the release: the next arm = 1 is a fresh edge */
    assert_int_equal(rig_command(&r, 0.0f, 0.0f, 1), RC_CMD_OK);
    rig_tick(&r);
    assert_int_equal(r.out.mode, RC_MODE_ARMED);
}

static void test_a_stop_on_a_slope_holds_armed_instead_of_letting_the_ball_roll(void **state) {
    (void)state;
    rig r;
    rig_init(&r, NULL);
    rig_set_box_tilt(&r, 12.0 * RC_DEG2RAD); /* resting on a 4 deg slope: held at 12 deg */
    rig_calibrate(&r);
    rig_arm(&r);
    rig_run(&r, rig_ticks_for(&r, 3.0)); /* the estimate settles on the tilt */
    assert_near(r.out.forward_rad, 12.0 * RC_DEG2RAD, 0.01);
    /* link lost: failsafe; still, but the pendulum holds the ball: no disarm, motors on */
    const int max_ticks = rig_ticks_for(&r, r.p.failsafe_timeout_s + r.p.still_time_s) + 10;
    ticks_until_mode_leaves(&r, RC_MODE_ARMED, 0, max_ticks);
    assert_int_equal(r.out.mode, RC_MODE_FAILSAFE);
    for (int k = 0; k < rig_ticks_for(&r, 10.0 * r.p.still_time_s); ++k) {
        rig_tick(&r);
        assert_int_equal(r.out.mode, RC_MODE_FAILSAFE);
    }
    assert_true(r.out.current_a[0] != 0.0f && r.out.current_a[1] != 0.0f);
    /* the link is back: the next arm resumes */
    assert_int_equal(rig_command(&r, 0.0f, 0.0f, 1), RC_CMD_OK);
    rig_tick(&r);
    assert_int_equal(r.out.mode, RC_MODE_ARMED);
    /* a disarm on the slope is the same controlled stop: it holds; a kill cuts the motors */
    assert_int_equal(rig_command(&r, 0.0f, 0.0f, 0), RC_CMD_OK);
    rig_run(&r, rig_ticks_for(&r, 3.0 * r.p.still_time_s));
    assert_int_equal(r.out.mode, RC_MODE_FAILSAFE);
    assert_int_equal(rig_kill(&r), RC_CMD_OK);
    rig_tick(&r);
    assert_int_equal(r.out.mode, RC_MODE_DISARMED);
    assert_motors_off(&r);
}

static void test_fresh_arm_edge_required_after_failsafe_disarm(void **state) {
    (void)state;
    rig r;
    rig_init(&r, NULL);
    rig_arm(&r);
    /* link lost with the rover still: failsafe, then disarmed once still for still_time_s */
    const int max_ticks = rig_ticks_for(&r, r.p.failsafe_timeout_s + r.p.still_time_s) + 10;
    ticks_until_mode_leaves(&r, RC_MODE_ARMED, 0, max_ticks);
    assert_int_equal(r.out.mode, RC_MODE_FAILSAFE);
    ticks_until_mode_leaves(&r, RC_MODE_FAILSAFE, 0, max_ticks);
    assert_int_equal(r.out.mode, RC_MODE_DISARMED);

    /* the link comes back with the operator's switch still at arm: no re-arm */
    for (int k = 0; k < 20; ++k) {
        assert_int_equal(rig_command(&r, 0.0f, 0.0f, 1), RC_CMD_OK);
        rig_tick(&r);
        assert_int_equal(r.out.mode, RC_MODE_DISARMED);
        assert_motors_off(&r);
    }
    /* release, then a fresh edge arms */
    assert_int_equal(rig_command(&r, 0.0f, 0.0f, 0), RC_CMD_OK);
    rig_tick(&r);
    assert_int_equal(r.out.mode, RC_MODE_DISARMED);
    assert_int_equal(rig_command(&r, 0.0f, 0.0f, 1), RC_CMD_OK);
    rig_tick(&r);
    assert_int_equal(r.out.mode, RC_MODE_ARMED);
}

static void test_forced_disarm_zeroes_currents_at_once(void **state) {
    (void)state;
    rig r;
    rig_init(&r, NULL);
    rig_arm(&r);
    const int n = rig_ticks_for(&r, 0.2);
    for (int k = 0; k < n; ++k) {
        assert_int_equal(rig_command(&r, 1.0f, 0.2f, 1), RC_CMD_OK);
        rig_tick(&r);
    }
    assert_int_equal(r.out.mode, RC_MODE_ARMED);
    assert_true(fabsf(r.out.current_a[0]) + fabsf(r.out.current_a[1]) > 0.01f);

    assert_int_equal(rig_kill(&r), RC_CMD_OK);
    for (int k = 0; k < 10; ++k) {
        rig_tick(&r);
        assert_int_equal(r.out.mode, RC_MODE_DISARMED);
        assert_motors_off(&r);
        assert_int_equal(rig_command(&r, 1.0f, 0.2f, 0), RC_CMD_OK);
    }
}

static void test_disarm_while_rolling_brakes_to_still_then_disarms(void **state) {
    (void)state;
    rig r;
    rig_init(&r, NULL);
    rig_arm(&r);
    const int32_t N = 400;
    drive_with_link(&r, 0.5f, 0.0f, N, 2.0);
    assert_int_equal(rig_command(&r, 0.5f, 0.0f, 0), RC_CMD_OK);
    for (int k = 0; k < rig_ticks_for(&r, 3.0); ++k) { /* the plant here keeps rolling */
        assert_int_equal(rig_command(&r, 0.5f, 0.0f, 0), RC_CMD_OK);
        rig_roll(&r, N);
        rig_tick(&r);
        assert_int_equal(r.out.mode, RC_MODE_FAILSAFE);
    }
    assert_near(r.out.speed_ref_mps, 0.0, 1e-3); /* braking towards 0 m/s, not the 0.5 */
    assert_true(r.out.current_a[0] < 0.0f);       /* and pushing against the roll */
    for (int k = 0; k < rig_ticks_for(&r, r.p.still_time_s + 0.1); ++k) rig_tick(&r);
    assert_int_equal(r.out.mode, RC_MODE_DISARMED); /* still for still_time_s: motors off */
}

/* ---- failsafe -------------------------------------------------------------------------- */

/* Armed and rolling at counts_per_tick with a fresh command every tick for `seconds`. */
static void drive_with_link(rig *r, float speed, float lateral, int32_t counts_per_tick,
                            double seconds) {
    const int n = rig_ticks_for(r, seconds);
    for (int k = 0; k < n; ++k) {
        assert_int_equal(rig_command(r, speed, lateral, 1), RC_CMD_OK);
        rig_roll(r, counts_per_tick);
        rig_tick(r);
        assert_int_equal(r->out.mode, RC_MODE_ARMED);
    }
}

/* The tick (counted from the last command) at which the core entered failsafe must be the
 * first whose command age exceeds failsafe_timeout_s (age == timeout may go either way). */
static void assert_failsafe_tick(const rig *r, int k) {
    const double tick = r->tick_us * 1e-6, timeout = r->p.failsafe_timeout_s;
    assert_true(k * tick >= timeout - 1e-6);
    assert_true((k - 1) * tick <= timeout + 1e-6);
}

static void test_failsafe_brakes_to_zero_then_disarms_once_still(void **state) {
    (void)state;
    rc_params p;
    rc_params_default(&p);
    p.steer_mode = (float)RC_STEER_LATERAL; /* the lateral reference's own slew to 0 */
    rig r;
    rig_init(&r, &p);
    rig_arm(&r);
    const int32_t N = 400; /* encoder counts per tick: rolling at R * joint rate */
    const double v_roll = r.p.shell_radius_m * rig_joint_rate_of_counts(&r, N);
    drive_with_link(&r, 0.5f, 0.2f, N, 3.0);
    assert_near(r.out.speed_mps, v_roll, 1e-3);

    /* the link goes silent; the last command is stamped with the last tick's time */
    const int k_fs = ticks_until_mode_leaves(&r, RC_MODE_ARMED, N, 1000);
    assert_int_equal(r.out.mode, RC_MODE_FAILSAFE);
    assert_failsafe_tick(&r, k_fs);

    /* still rolling: failsafe holds (well past still_time_s) while the references go to 0 at
     * no more than their slew limits */
    const double dt = r.tick_us * 1e-6;
    float v_prev = r.out.speed_ref_mps, lat_prev = r.out.lateral_ref_rad;
    const int n_brake = rig_ticks_for(&r, 6.0 + r.p.still_time_s);
    for (int k = 0; k < n_brake; ++k) {
        rig_roll(&r, N);
        rig_tick(&r);
        assert_int_equal(r.out.mode, RC_MODE_FAILSAFE);
        assert_true(fabsf(r.out.speed_ref_mps - v_prev) <= r.p.brake_decel_mps2 * dt + 1e-6);
        assert_true(fabsf(r.out.lateral_ref_rad - lat_prev) <= r.p.lateral_rate_max * dt + 1e-6);
        v_prev = r.out.speed_ref_mps;
        lat_prev = r.out.lateral_ref_rad;
    }
    assert_near(r.out.speed_ref_mps, 0.0, 1e-3);
    assert_near(r.out.lateral_ref_rad, 0.0, 1e-6);

    /* the rover stops: disarmed once its speed has stayed below still_speed_mps for
     * still_time_s */
    int still_ticks = 0;
    for (int k = 0; k < 1000 && r.out.mode == RC_MODE_FAILSAFE; ++k) {
        rig_tick(&r);
        if (fabsf(r.out.speed_mps) < r.p.still_speed_mps) {
            ++still_ticks;
        } else {
            assert_int_equal(still_ticks, 0);
        }
    }
    assert_int_equal(r.out.mode, RC_MODE_DISARMED);
    assert_motors_off(&r);
    assert_true(still_ticks * dt >= r.p.still_time_s - 1e-6);
    assert_true((still_ticks - 1) * dt <= r.p.still_time_s + 1e-6);
}

static void test_link_recovery_in_failsafe_resumes_armed(void **state) {
    (void)state;
    rig r;
    rig_init(&r, NULL);
    rig_arm(&r);
    const int32_t N = 400;
    drive_with_link(&r, 0.5f, 0.0f, N, 3.0);
    ticks_until_mode_leaves(&r, RC_MODE_ARMED, N, 1000);
    assert_int_equal(r.out.mode, RC_MODE_FAILSAFE);
    rig_roll(&r, N);
    rig_run(&r, 5);
    assert_int_equal(r.out.mode, RC_MODE_FAILSAFE);

    /* the link is back: armed again at once (no fresh edge needed, no controller reset, so the
     * speed reference carries on from where the braking left it) */
    const float v_prev = r.out.speed_ref_mps;
    assert_int_equal(rig_command(&r, 0.3f, 0.0f, 1), RC_CMD_OK);
    assert_int_equal(r.ctx.mode, RC_MODE_ARMED);
    rig_roll(&r, N);
    rig_tick(&r);
    assert_int_equal(r.out.mode, RC_MODE_ARMED);
    const double dt = r.tick_us * 1e-6;
    assert_true(fabsf(r.out.speed_ref_mps - v_prev) <= r.p.accel_max_mps2 * dt + 1e-6);
    drive_with_link(&r, 0.3f, 0.0f, N, 1.0);
}

static void test_disarm_in_failsafe_keeps_braking_a_forced_one_cuts(void **state) {
    (void)state;
    rig r;
    rig_init(&r, NULL);
    rig_arm(&r);
    drive_with_link(&r, 0.5f, 0.0f, 400, 1.0);
    ticks_until_mode_leaves(&r, RC_MODE_ARMED, 400, 1000);
    assert_int_equal(r.out.mode, RC_MODE_FAILSAFE);
    assert_int_equal(rig_command(&r, 0.0f, 0.0f, 0), RC_CMD_OK);
    rig_roll(&r, 400);
    rig_tick(&r);
    assert_int_equal(r.out.mode, RC_MODE_FAILSAFE);
    assert_int_equal(rig_kill(&r), RC_CMD_OK);
    rig_tick(&r);
    assert_int_equal(r.out.mode, RC_MODE_DISARMED);
    assert_motors_off(&r);
}

/* ---- command validation ---------------------------------------------------------------- */

static void test_non_finite_command_refused(void **state) {
    (void)state;
    rig r;
    rig_init(&r, NULL);
    rig_arm(&r);
    assert_int_equal(rig_command(&r, 0.4f, 0.1f, 1), RC_CMD_OK);
    const float bad[] = {NAN, INFINITY, -INFINITY};
    for (size_t i = 0; i < 3; ++i) {
        assert_int_equal(rig_command(&r, bad[i], 0.0f, 1), RC_CMD_NOT_FINITE);
        assert_int_equal(rig_command(&r, 0.0f, bad[i], 1), RC_CMD_NOT_FINITE);
        /* a refused command changes nothing, not even the arm state */
        assert_int_equal(rig_command(&r, bad[i], bad[i], 0), RC_CMD_NOT_FINITE);
        assert_int_equal(r.ctx.mode, RC_MODE_ARMED);
        assert_true(r.ctx.cmd_speed_mps == 0.4f);
        assert_true(r.ctx.cmd_steer == 0.1f);
    }
    rig_tick(&r);
    assert_int_equal(r.out.command_status, RC_CMD_NOT_FINITE);
    assert_int_equal(r.out.mode, RC_MODE_ARMED);
}

static void test_out_of_range_command_refused(void **state) {
    (void)state;
    for (int mode = RC_STEER_YAW_RATE; mode <= RC_STEER_LATERAL; ++mode) {
        rc_params p;
        rc_params_default(&p);
        p.steer_mode = (float)mode;
        rig r;
        rig_init(&r, &p);
        rig_arm(&r);
        const float vmax = r.p.speed_max_mps;
        const float lmax = mode == RC_STEER_LATERAL ? r.p.lateral_max_rad : r.p.yaw_rate_max_rad_s;
        assert_int_equal(rig_command(&r, vmax, lmax, 1), RC_CMD_OK);
        assert_int_equal(rig_command(&r, -vmax, -lmax, 1), RC_CMD_OK);
        assert_int_equal(rig_command(&r, nextafterf(vmax, INFINITY), 0.0f, 1),
                         RC_CMD_OUT_OF_RANGE);
        assert_int_equal(rig_command(&r, nextafterf(-vmax, -INFINITY), 0.0f, 1),
                         RC_CMD_OUT_OF_RANGE);
        assert_int_equal(rig_command(&r, 0.0f, nextafterf(lmax, INFINITY), 1),
                         RC_CMD_OUT_OF_RANGE);
        assert_int_equal(rig_command(&r, 0.0f, nextafterf(-lmax, -INFINITY), 0),
                         RC_CMD_OUT_OF_RANGE);
        assert_int_equal(r.ctx.mode, RC_MODE_ARMED);
        assert_true(r.ctx.cmd_speed_mps == -vmax);
        rig_tick(&r);
        assert_int_equal(r.out.command_status, RC_CMD_OUT_OF_RANGE);
        /* the next valid command clears the status */
        assert_int_equal(rig_command(&r, 0.0f, 0.0f, 1), RC_CMD_OK);
        rig_tick(&r);
        assert_int_equal(r.out.command_status, RC_CMD_OK);
    }
}

static void test_refused_command_does_not_refresh_link_timer(void **state) {
    (void)state;
    rig r;
    rig_init(&r, NULL);
    rig_arm(&r);
    drive_with_link(&r, 0.5f, 0.0f, 400, 1.0);
    /* from here on only refused commands arrive, one per tick */
    const float too_fast = nextafterf(r.p.speed_max_mps, INFINITY);
    int k = 0;
    do {
        ++k;
        assert_true(k < 1000);
        const int status = (k % 2) ? rig_command(&r, NAN, 0.0f, 1)
                                   : rig_command(&r, too_fast, 0.0f, 1);
        assert_int_not_equal(status, RC_CMD_OK);
        rig_roll(&r, 400);
        rig_tick(&r);
    } while (r.out.mode == RC_MODE_ARMED);
    assert_int_equal(r.out.mode, RC_MODE_FAILSAFE);
    assert_failsafe_tick(&r, k);
}

/* ---- timing ---------------------------------------------------------------------------- */

static void test_dt_is_wrap_safe_across_uint32_rollover(void **state) {
    (void)state;
    rig r;
    /* the microsecond clock wraps 5 ticks into the boot calibration */
    rc_params p;
    rc_params_default(&p);
    const uint32_t tick_us = rig_us(p.tick_s);
    rig_init_at(&r, NULL, (uint32_t)(0u - 5u * tick_us));
    float elapsed_prev = 0.0f;
    for (int k = 0; k < 12; ++k) {
        rig_tick(&r);
        assert_int_equal(r.out.mode, RC_MODE_CALIBRATING);
        /* every tick, including the one across the wrap, lasted one period */
        assert_near(r.ctx.calib_elapsed_s - elapsed_prev, tick_us * 1e-6, 1e-6);
        elapsed_prev = r.ctx.calib_elapsed_s;
    }
}

static void test_speed_and_failsafe_timer_are_wrap_safe(void **state) {
    (void)state;
    rc_params p;
    rc_params_default(&p);
    const uint32_t tick_us = rig_us(p.tick_s);
    const int n_cal = calibration_ticks(&p);
    const int32_t N = 400;
    rig r;
    /* calibration, the arming tick and 1 s of driving, then the clock wraps 20 ticks after the
     * last command */
    const int n_drive = (int)ceil(1.0 / p.tick_s - 1e-9);
    const uint32_t before_wrap = (uint32_t)(n_cal + 1 + n_drive + 20) * tick_us;
    rig_init_at(&r, NULL, (uint32_t)(0u - before_wrap));
    rig_arm(&r);
    drive_with_link(&r, 0.5f, 0.0f, N, 1.0);
    const double v_roll = r.p.shell_radius_m * rig_joint_rate_of_counts(&r, N);
    int k = 0;
    int crossed = 0;
    do {
        ++k;
        assert_true(k < 1000);
        const uint32_t t = r.in.t_us;
        rig_roll(&r, N);
        rig_tick(&r);
        crossed |= r.in.t_us < t;
        /* the encoder rate (hence the speed) is right on every tick, the wrap included */
        assert_near(r.out.speed_mps, v_roll, 1e-3);
    } while (r.out.mode == RC_MODE_ARMED);
    assert_true(crossed);
    assert_int_equal(r.out.mode, RC_MODE_FAILSAFE);
    assert_failsafe_tick(&r, k);
}

/* ---- rc_init and the ABI --------------------------------------------------------------- */

static void test_rc_init_accepts_defaults(void **state) {
    (void)state;
    rc_params p;
    rc_params_default(&p);
    rc_ctx c;
    memset(&c, 0xA5, sizeof c);
    assert_int_equal(rc_init(&c, &p), 0);
    assert_int_equal(c.mode, RC_MODE_CALIBRATING);
    assert_memory_equal(&c.p, &p, sizeof p);
    assert_int_equal(c.have_command, 0);
}

static void set_param(rc_params *p, size_t offset, float value) {
    memcpy((char *)p + offset, &value, sizeof value);
}

static void expect_rejected(size_t offset, const char *name, float value) {
    rc_params p;
    rc_params_default(&p);
    set_param(&p, offset, value);
    rc_ctx c, before;
    memset(&c, 0xA5, sizeof c);
    before = c;
    if (rc_init(&c, &p) != -1) fail_msg("rc_init accepted %s = %g", name, (double)value);
    /* a refused table leaves the context alone */
    assert_memory_equal(&c, &before, sizeof c);
}

#define PARAM(name) {offsetof(rc_params, name), #name}

static void test_rc_init_rejects_bad_params(void **state) {
    (void)state;
    static const struct {
        size_t offset;
        const char *name;
    } strictly_positive[] = {
        PARAM(tick_s),           PARAM(shell_radius_m),  PARAM(gear_ratio),
        PARAM(counts_per_turn),  PARAM(torque_per_amp),  PARAM(current_limit_a),
        PARAM(gyro_lsb_per_dps), PARAM(accel_lsb_per_g), PARAM(pack_divider),
        PARAM(current_v_per_a),  PARAM(tilt_tau_s),      PARAM(accel_max_mps2),
        PARAM(lateral_rate_max), PARAM(speed_err_scale), PARAM(speed_derr_scale),
    };
    const float bad[] = {0.0f, -0.0f, -1.0f, NAN, INFINITY, -INFINITY};
    for (size_t i = 0; i < sizeof strictly_positive / sizeof strictly_positive[0]; ++i) {
        for (size_t j = 0; j < sizeof bad / sizeof bad[0]; ++j) {
            expect_rejected(strictly_positive[i].offset, strictly_positive[i].name, bad[j]);
        }
    }
    const float bad_timeout[] = {0.0f, -0.5f, NAN, -INFINITY};
    for (size_t j = 0; j < sizeof bad_timeout / sizeof bad_timeout[0]; ++j) {
        expect_rejected(offsetof(rc_params, failsafe_timeout_s), "failsafe_timeout_s",
                        bad_timeout[j]);
    }
    const float bad_calibration[] = {-0.01f, NAN, -INFINITY};
    for (size_t j = 0; j < sizeof bad_calibration / sizeof bad_calibration[0]; ++j) {
        expect_rejected(offsetof(rc_params, calibration_s), "calibration_s", bad_calibration[j]);
    }
    /* no calibration at all is allowed (one sample) */
    rc_params p;
    rc_params_default(&p);
    p.calibration_s = 0.0f;
    rc_ctx c;
    assert_int_equal(rc_init(&c, &p), 0);
}

/* Every field is a float: a NaN or infinite gain, timeout or limit is refused. */
static void test_rc_init_rejects_any_non_finite_field(void **state) {
    (void)state;
    for (size_t off = 0; off < sizeof(rc_params); off += sizeof(float)) {
        expect_rejected(off, "a field", NAN);
        expect_rejected(off, "a field", INFINITY);
    }
}

/* The radio is polled after the IMUs are sampled, so a command can carry a timestamp a little
 * later than the tick that consumes it: that command is fresh, not 71 minutes old. */
static void test_command_stamped_after_the_tick_sample_is_fresh(void **state) {
    (void)state;
    rig r;
    rig_init(&r, NULL);
    rig_arm(&r);
    const int n = rig_ticks_for(&r, 3.0 * r.p.failsafe_timeout_s);
    for (int k = 0; k < n; ++k) {
        rc_command c;
        memset(&c, 0, sizeof c);
        c.speed_mps = 0.5f;
        c.arm = 1;
        assert_int_equal(rc_command_set(&r.ctx, &c, r.in.t_us + 2000u), RC_CMD_OK);
        rig_tick(&r);
        assert_int_equal(r.out.mode, RC_MODE_ARMED);
    }
}

/* ---- pack low-voltage stop ------------------------------------------------------------- */

/* ADC code of a pack voltage through the rig's divider (rounded down: reads at most v). */
static uint16_t pack_code(const rig *r, double v) {
    return (uint16_t)floor(v * r->p.pack_divider / r->p.adc_v_per_code);
}

/* Armed, commanded every tick (the link never times out), the pack reading v from now on;
 * returns the ticks until the mode leaves ARMED (0 if it stays for max_ticks). */
static int ticks_armed_at_pack_v(rig *r, double v, int max_ticks) {
    r->in.adc_pack_v = pack_code(r, v);
    for (int k = 1; k <= max_ticks; ++k) {
        assert_int_equal(rig_command(r, 0.0f, 0.0f, 1), RC_CMD_OK);
        rig_tick(r);
        if (r->out.mode != RC_MODE_ARMED) return k;
    }
    return 0;
}

static void test_low_pack_voltage_held_brakes_disarms_and_refuses_arming(void **state) {
    (void)state;
    rig r;
    rig_init(&r, NULL);
    rig_arm(&r);
    const int n_low = rig_ticks_for(&r, r.p.pack_low_s);
    const int k = ticks_armed_at_pack_v(&r, r.p.pack_low_v - 0.3, n_low + 10);
    /* the tick whose accumulated time reaches pack_low_s (float sums: within one tick) */
    assert_true(k >= n_low - 1 && k <= n_low + 1);
    assert_int_equal(r.out.mode, RC_MODE_FAILSAFE);
    assert_true(r.ctx.low_voltage);
    /* the operator keeps asking: refused, the core brakes and disarms once still */
    int n = 0;
    while (r.out.mode == RC_MODE_FAILSAFE) {
        assert_int_equal(rig_command(&r, 1.0f, 0.0f, 1), RC_CMD_LOW_VOLTAGE);
        rig_tick(&r);
        assert_true(++n <= rig_ticks_for(&r, r.p.still_time_s) + 2);
    }
    assert_int_equal(r.out.mode, RC_MODE_DISARMED);
    assert_motors_off(&r);
    /* latched: a full pack reading again (at rest it recovers) does not allow arming */
    r.in.adc_pack_v = pack_code(&r, r.p.pack_low_v + 2.0);
    rig_run(&r, rig_ticks_for(&r, 2.0 * r.p.pack_low_s));
    assert_int_equal(rig_command(&r, 0.0f, 0.0f, 0), RC_CMD_OK);
    assert_int_equal(rig_command(&r, 0.0f, 0.0f, 1), RC_CMD_LOW_VOLTAGE);
    rig_tick(&r);
    assert_int_equal(r.out.mode, RC_MODE_DISARMED);
    assert_int_equal(r.out.command_status, RC_CMD_LOW_VOLTAGE);
}

static void test_brief_pack_sag_does_not_stop(void **state) {
    (void)state;
    rig r;
    rig_init(&r, NULL);
    rig_arm(&r);
    const int n_low = rig_ticks_for(&r, r.p.pack_low_s);
    for (int sag = 0; sag < 5; ++sag) { /* sags just shorter than pack_low_s, then recovery */
        assert_int_equal(ticks_armed_at_pack_v(&r, r.p.pack_low_v - 1.0, n_low - 3), 0);
        assert_int_equal(ticks_armed_at_pack_v(&r, r.p.pack_low_v + 0.5, 2), 0);
    }
    assert_false(r.ctx.low_voltage);
}

static void test_pack_low_v_zero_turns_the_stop_off(void **state) {
    (void)state;
    rc_params p;
    rc_params_default(&p);
    p.pack_low_v = 0.0f;
    rig r;
    rig_init(&r, &p);
    rig_arm(&r);
    assert_int_equal(ticks_armed_at_pack_v(&r, 1.0, rig_ticks_for(&r, 3.0 * p.pack_low_s)), 0);
}

static void test_pack_limit_rejects_negative_values(void **state) {
    (void)state;
    expect_rejected(offsetof(rc_params, pack_low_v), "pack_low_v", -1.0f);
    expect_rejected(offsetof(rc_params, pack_low_s), "pack_low_s", -0.1f);
}

static void test_rc_sizeof_matches(void **state) {
    (void)state;
    assert_int_equal(rc_sizeof(0), sizeof(rc_ctx));
    assert_int_equal(rc_sizeof(1), sizeof(rc_inputs));
    assert_int_equal(rc_sizeof(2), sizeof(rc_outputs));
    assert_int_equal(rc_sizeof(3), sizeof(rc_params));
    assert_int_equal(rc_sizeof(4), 0);
    assert_int_equal(rc_sizeof(-1), 0);
    /* byte offsets sim/firmware.py's numpy views rely on (not covered by rc_sizeof) */
    assert_int_equal(offsetof(rc_inputs, gyro_pend), 4);
    assert_int_equal(offsetof(rc_inputs, encoder), 28);
    assert_int_equal(offsetof(rc_inputs, adc_pack_v), 36);
    assert_int_equal(offsetof(rc_inputs, adc_fresh), 40);
    assert_int_equal(offsetof(rc_outputs, speed_mps), 12);
    assert_int_equal(sizeof(rc_outputs), 12 + 17 * sizeof(float));
    assert_int_equal(sizeof(rc_params) % sizeof(float), 0); /* all float32, by name */
}

int main(void) {
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_boot_calibration_refuses_arming),
        cmocka_unit_test(test_calibration_lasts_calibration_s),
        cmocka_unit_test(test_arming_after_calibration),
        cmocka_unit_test(test_disarm_command_then_arm_edge_rearms),
        cmocka_unit_test(test_fresh_arm_edge_required_after_failsafe_disarm),
        cmocka_unit_test(test_forced_disarm_zeroes_currents_at_once),
        cmocka_unit_test(test_disarm_while_rolling_brakes_to_still_then_disarms),
        cmocka_unit_test(test_failsafe_brakes_to_zero_then_disarms_once_still),
        cmocka_unit_test(test_a_stop_on_a_slope_holds_armed_instead_of_letting_the_ball_roll),
        cmocka_unit_test(test_link_recovery_in_failsafe_resumes_armed),
        cmocka_unit_test(test_disarm_in_failsafe_keeps_braking_a_forced_one_cuts),
        cmocka_unit_test(test_non_finite_command_refused),
        cmocka_unit_test(test_out_of_range_command_refused),
        cmocka_unit_test(test_refused_command_does_not_refresh_link_timer),
        cmocka_unit_test(test_dt_is_wrap_safe_across_uint32_rollover),
        cmocka_unit_test(test_speed_and_failsafe_timer_are_wrap_safe),
        cmocka_unit_test(test_rc_init_accepts_defaults),
        cmocka_unit_test(test_rc_init_rejects_bad_params),
        cmocka_unit_test(test_rc_init_rejects_any_non_finite_field),
        cmocka_unit_test(test_command_stamped_after_the_tick_sample_is_fresh),
        cmocka_unit_test(test_rc_sizeof_matches),
        cmocka_unit_test(test_low_pack_voltage_held_brakes_disarms_and_refuses_arming),
        cmocka_unit_test(test_brief_pack_sag_does_not_stop),
        cmocka_unit_test(test_pack_low_v_zero_turns_the_stop_off),
        cmocka_unit_test(test_pack_limit_rejects_negative_values),
    };
    return cmocka_run_group_tests_name("modes", tests, NULL, NULL);
}
