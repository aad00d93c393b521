/* Controllers: the fuzzy gain schedule, mixing and saturation, anti-windup, and the current
 * limit through the whole tick under arbitrary raw inputs. */
#include "rc_test_util.h"

/* A private copy of rc_control.c, its external functions renamed, for its static rule tables
 * and membership function; the functions under test are the real ones linked from src/. */
#define rc_fuzzy_gains copy_rc_fuzzy_gains
#define rc_ctl_reset copy_rc_ctl_reset
#define rc_ctl_step copy_rc_ctl_step
#define rc_ctl_hold copy_rc_ctl_hold
#include "rc_control.c"
#undef rc_fuzzy_gains
#undef rc_ctl_reset
#undef rc_ctl_step
#undef rc_ctl_hold

static uint32_t lcg_state = 12345u;

/* Uniform in [lo, hi), deterministic. */
static double uniform(double lo, double hi) {
    lcg_state = lcg_state * 1664525u + 1013904223u;
    return lo + (hi - lo) * ((lcg_state >> 8) * (1.0 / 16777216.0));
}

/* ---- fuzzy gain schedule ------------------------------------------------------------ */

static void test_fuzzy_memberships_form_partition_of_unity(void **state) {
    (void)state;
    for (int i = -512; i <= 1536; ++i) {
        const float x = (float)i / 1024.0f;
        float mu[3];
        memberships(x, mu);
        int nonzero = 0;
        for (int k = 0; k < 3; ++k) {
            assert_true(mu[k] >= 0.0f && mu[k] <= 1.0f);
            nonzero += mu[k] != 0.0f;
        }
        assert_near(mu[0] + mu[1] + mu[2], 1.0, 1e-6);
        assert_true(nonzero <= 2);
        assert_false(mu[0] != 0.0f && mu[2] != 0.0f); /* only neighbours overlap */
    }
    /* triangles peaking at 0, 0.5, 1 */
    const float peaks[3] = {0.0f, 0.5f, 1.0f};
    for (int k = 0; k < 3; ++k) {
        float mu[3];
        memberships(peaks[k], mu);
        for (int j = 0; j < 3; ++j) assert_true(mu[j] == (j == k ? 1.0f : 0.0f));
    }
    float mu[3];
    memberships(0.25f, mu);
    assert_near(mu[0], 0.5, 1e-7);
    assert_near(mu[1], 0.5, 1e-7);
}

static void test_fuzzy_table_corners_returned_exactly(void **state) {
    (void)state;
    for (int a = 0; a < 3; ++a) {
        for (int b = 0; b < 3; ++b) {
            float kp, ki, kd;
            rc_fuzzy_gains(0.5f * a, 0.5f * b, &kp, &ki, &kd);
            assert_true(kp == FZ_KP[a][b]);
            assert_true(ki == FZ_KI[a][b]);
            assert_true(kd == FZ_KD[a][b]);
        }
    }
    /* inputs beyond the table saturate at its edge */
    float kp, ki, kd;
    rc_fuzzy_gains(7.0f, -3.0f, &kp, &ki, &kd);
    assert_true(kp == FZ_KP[2][0] && ki == FZ_KI[2][0] && kd == FZ_KD[2][0]);
}

/* Closed form: the triangles centred on 0, 0.5 and 1 with half-width 0.5. */
static double hat(double x, double centre) {
    const double h = 1.0 - fabs(x - centre) / 0.5;
    return h > 0.0 ? h : 0.0;
}

static void test_fuzzy_gains_interpolate_bilinearly_between_corners(void **state) {
    (void)state;
    const float(*tables[3])[3] = {FZ_KP, FZ_KI, FZ_KD};
    for (int i = 0; i <= 40; ++i) {
        for (int j = 0; j <= 40; ++j) {
            const double x = i / 40.0, y = j / 40.0;
            float got[3];
            rc_fuzzy_gains((float)x, (float)y, &got[0], &got[1], &got[2]);
            for (int t = 0; t < 3; ++t) {
                double expected = 0.0;
                for (int a = 0; a < 3; ++a) {
                    for (int b = 0; b < 3; ++b) {
                        expected += hat(x, 0.5 * a) * hat(y, 0.5 * b) * tables[t][a][b];
                    }
                }
                assert_near(got[t], expected, 1e-6);
            }
        }
    }
}

/* ---- mixing and saturation ---------------------------------------------------------- */

/* Parameters that make the first controller step a plain pair of torque demands:
 * forward torque = -fwd_kp * theta, lateral torque = -lat_kr * lateral joint rate. */
static void simple_params(rc_params *p) {
    rc_params_default(p);
    p->fwd_kp = 40.0f;
    p->fwd_kd = 0.0f;
    p->fwd_kv = 0.0f;
    p->lat_kr = 25.0f;
    p->lat_kw2 = 0.0f;
    p->lat_kw3 = 0.0f;
    p->lateral_weight_nm = 0.0f;
}

/* One controller step from rest (zero references, the speed loop asking for 0 rad) with the
 * forward and lateral current demands ic_want, id_want in amps. */
static void mix(const rc_params *p, double ic_want, double id_want, rc_outputs *out) {
    rc_ctx c;
    assert_int_equal(rc_init(&c, p), 0);
    const double two_kt = 2.0 * p->torque_per_amp;
    c.theta = (float)(-ic_want * two_kt / p->fwd_kp);
    c.q_lat_rate = (float)(-id_want * two_kt / p->lat_kr);
    rc_ctl_reset(&c);
    memset(out, 0, sizeof *out);
    rc_ctl_step(&c, 0.0f, 0.0f, 0, p->tick_s, out);
}

static double clampd(double x, double lim) { return x < -lim ? -lim : (x > lim ? lim : x); }

/* The rule: the common (forward) current is clipped first, the lateral difference gets the
 * headroom that is left; motor 1 = forward + lateral, motor 2 = forward - lateral. */
static void check_mix(const rc_params *p, double ic_want, double id_want) {
    rc_outputs out;
    mix(p, ic_want, id_want, &out);
    const double lim = p->current_limit_a;
    const double ic = clampd(ic_want, lim);
    const double id = clampd(id_want, lim - fabs(ic));
    assert_near(out.current_a[0], ic + id, 1e-4);
    assert_near(out.current_a[1], ic - id, 1e-4);
    /* float: ic + (lim - |ic|) can round one ulp above lim for some limits (0.7 A: by
     * 6e-8 A); limits such as the default 5 A hold exactly (checked strictly through the
     * whole tick below) */
    const float bound = nextafterf(p->current_limit_a, INFINITY);
    assert_true(fabsf(out.current_a[0]) <= bound);
    assert_true(fabsf(out.current_a[1]) <= bound);
    const int clipped = fabs(ic_want) > lim || fabs(id_want) > lim - fabs(ic);
    assert_int_equal(out.saturated, clipped);
}

static void test_mixing_unsaturated_splits_common_and_difference(void **state) {
    (void)state;
    rc_params p;
    simple_params(&p);
    check_mix(&p, 0.6, 0.4);
    check_mix(&p, -1.5, 2.0);
    check_mix(&p, 0.0, -3.0);
    rc_outputs out;
    mix(&p, 0.6, 0.4, &out);
    assert_int_equal(out.saturated, 0);
}

static void test_mixing_forward_has_priority_and_sets_saturated(void **state) {
    (void)state;
    rc_params p;
    simple_params(&p);
    const double lim = p.current_limit_a;
    /* forward beyond the limit: both motors at the limit, nothing left for lateral */
    rc_outputs out;
    mix(&p, 1.8 * lim, 0.6 * lim, &out);
    assert_near(out.current_a[0], lim, 1e-6);
    assert_near(out.current_a[1], lim, 1e-6);
    assert_int_equal(out.saturated, 1);
    check_mix(&p, -1.8 * lim, -0.6 * lim);
    /* forward within the limit is delivered in full, lateral is cut to the headroom */
    check_mix(&p, 0.6 * lim, 0.8 * lim);
    check_mix(&p, -0.6 * lim, 0.8 * lim);
    check_mix(&p, 0.4 * lim, -1.4 * lim);
    /* lateral alone may use the whole budget */
    check_mix(&p, 0.0, 1.6 * lim);
    mix(&p, 0.6 * lim, 0.8 * lim, &out);
    assert_near(0.5 * (out.current_a[0] + out.current_a[1]), 0.6 * lim, 1e-4);
    assert_int_equal(out.saturated, 1);
}

static void test_mixing_random_demands_follow_the_priority_rule(void **state) {
    (void)state;
    const float limits[] = {5.0f, 2.5f, 0.7f};
    for (size_t l = 0; l < 3; ++l) {
        rc_params p;
        simple_params(&p);
        p.current_limit_a = limits[l];
        const double lim = p.current_limit_a;
        for (int i = 0; i < 3000; ++i) {
            const double ic = uniform(-2.5 * lim, 2.5 * lim), id = uniform(-2.5 * lim, 2.5 * lim);
            /* skip demands within rounding of a clipping edge (the flag may go either way) */
            if (fabs(fabs(ic) - lim) < 1e-3 || fabs(fabs(id) - (lim - fmin(fabs(ic), lim))) < 1e-3)
                continue;
            check_mix(&p, ic, id);
        }
    }
}

static void test_speed_integral_freezes_while_forward_current_clips(void **state) {
    (void)state;
    rc_params p;
    simple_params(&p);
    /* pendulum far back: the forward current is clipped for the whole run */
    rc_ctx c;
    assert_int_equal(rc_init(&c, &p), 0);
    c.theta = -1.0f;
    rc_ctl_reset(&c);
    rc_outputs out;
    for (int k = 0; k < 200; ++k) {
        rc_ctl_step(&c, 1.0f, 0.0f, 0, p.tick_s, &out);
        assert_int_equal(out.saturated, 1);
        assert_true(c.speed_int == 0.0f);
    }
    /* the same error with room to spare integrates */
    p.current_limit_a = 1e6f;
    assert_int_equal(rc_init(&c, &p), 0);
    rc_ctl_reset(&c);
    float kp, ki, kd;
    rc_ctl_step(&c, 1.0f, 0.0f, 0, p.tick_s, &out);
    assert_int_equal(out.saturated, 0);
    const double e = c.v_ref; /* speed estimate 0 */
    rc_fuzzy_gains((float)(e / p.speed_err_scale), (float)(c.a_ref / p.speed_derr_scale), &kp,
                   &ki, &kd);
    assert_near(c.speed_int, ki * p.speed_ki * e * p.tick_s, 1e-9);
}

/* ---- the whole tick under arbitrary raw samples ---------------------------------------- */

static void test_currents_never_exceed_limit_under_random_raw_inputs(void **state) {
    (void)state;
    const float limits[] = {5.0f, 2.5f, 1.0f};
    for (size_t l = 0; l < 3; ++l) {
        rc_params p;
        rc_params_default(&p);
        p.current_limit_a = limits[l];
        rig r;
        rig_init(&r, &p);
        rig_arm(&r);
        int saturated = 0;
        for (int k = 0; k < 20000; ++k) {
            if (k % 7 == 0) {
                const float v = (float)uniform(-p.speed_max_mps, p.speed_max_mps);
                const float lat = (float)uniform(-p.lateral_max_rad, p.lateral_max_rad);
                assert_int_equal(rig_command(&r, v, lat, 1), RC_CMD_OK);
            }
            for (int i = 0; i < 3; ++i) {
                r.in.gyro_diff[i] = (int16_t)uniform(-32768.0, 32767.0);
                r.in.accel_diff[i] = (int16_t)uniform(-32768.0, 32767.0);
                r.in.gyro_pend[i] = (int16_t)uniform(-32768.0, 32767.0);
                r.in.accel_pend[i] = (int16_t)uniform(-32768.0, 32767.0);
            }
            r.in.encoder[0] += (int32_t)uniform(-3000.0, 3000.0);
            r.in.encoder[1] += (int32_t)uniform(-3000.0, 3000.0);
            r.in.adc_pack_v = (uint16_t)uniform(0.0, 1024.0);
            r.in.adc_pack_i = (uint16_t)uniform(0.0, 1024.0);
            r.in.adc_fresh = (uint8_t)(k % 5 == 0);
            rig_tick(&r);
            assert_int_equal(r.out.mode, RC_MODE_ARMED);
            for (int m = 0; m < 2; ++m) {
                assert_true(isfinite(r.out.current_a[m]));
                assert_true(fabsf(r.out.current_a[m]) <= p.current_limit_a);
            }
            saturated += r.out.saturated;
        }
        assert_true(saturated > 0); /* the limit was actually exercised */
    }
}

int main(void) {
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_fuzzy_memberships_form_partition_of_unity),
        cmocka_unit_test(test_fuzzy_table_corners_returned_exactly),
        cmocka_unit_test(test_fuzzy_gains_interpolate_bilinearly_between_corners),
        cmocka_unit_test(test_mixing_unsaturated_splits_common_and_difference),
        cmocka_unit_test(test_mixing_forward_has_priority_and_sets_saturated),
        cmocka_unit_test(test_mixing_random_demands_follow_the_priority_rule),
        cmocka_unit_test(test_speed_integral_freezes_while_forward_current_clips),
        cmocka_unit_test(test_currents_never_exceed_limit_under_random_raw_inputs),
    };
    return cmocka_run_group_tests_name("control", tests, NULL, NULL);
}
