/* Shared fixtures of the rover_core unit tests: a core with its inputs and outputs, driven one
 * control tick at a time with synthetic raw samples.
 *
 * Expected values in the tests are computed from the parameters the test runs with (closed
 * forms), never copied from a run, so retuning rc_params_default does not break them. Where a
 * test needs a particular magnitude it sets the few parameters it relies on itself. */
#ifndef RC_TEST_UTIL_H
#define RC_TEST_UTIL_H

#include <stdarg.h>
#include <stddef.h>
#include <setjmp.h>
#include <stdint.h>
#include <float.h>
#include <math.h>
#include <string.h>

#include <cmocka.h>

#include "rc_internal.h"
#include "rover_core.h"

#define TEST_PI 3.14159265358979323846
#define TEST_G0 9.80665

/* |a - b| <= tol, and neither is NaN (cmocka's float check lets NaN through). */
#define assert_near(a, b, tol)                                                                 \
    do {                                                                                       \
        const double a_ = (double)(a), b_ = (double)(b), t_ = (double)(tol);                  \
        if (!(fabs(a_ - b_) <= t_)) {                                                          \
            fail_msg("%s = %.9g, expected %s = %.9g (tolerance %.3g)", #a, a_, #b, b_, t_);    \
        }                                                                                      \
    } while (0)

typedef struct {
    rc_params p;
    rc_ctx ctx;
    rc_inputs in;   /* the next tick's samples; in.t_us is the next tick's time */
    rc_outputs out; /* the last tick's outputs */
    uint32_t tick_us;
    int ticks;      /* ticks run so far */
} rig;

static inline uint32_t rig_us(double seconds) { return (uint32_t)(seconds * 1e6 + 0.5); }

/* Ticks in the given time at the rig's period, rounded up. */
static inline int rig_ticks_for(const rig *r, double seconds) {
    return (int)ceil(seconds / (r->tick_us * 1e-6) - 1e-9);
}

/* Raw counts of a box at rest tilted forward by theta (the accelerometer reads +1 g along the
 * world up, which in the box frame is (sin theta, 0, cos theta)). */
static inline void rig_set_box_tilt(rig *r, double theta) {
    const double g = r->p.accel_lsb_per_g;
    r->in.accel_diff[0] = (int16_t)lround(g * sin(theta));
    r->in.accel_diff[1] = 0;
    r->in.accel_diff[2] = (int16_t)lround(g * cos(theta));
}

/* A core initialised with p (defaults when NULL), level and at rest, first sample at t0_us. */
static inline void rig_init_at(rig *r, const rc_params *p, uint32_t t0_us) {
    memset(r, 0, sizeof *r);
    if (p) {
        r->p = *p;
    } else {
        rc_params_default(&r->p);
    }
    assert_int_equal(rc_init(&r->ctx, &r->p), 0);
    r->tick_us = rig_us(r->p.tick_s);
    r->in.t_us = t0_us;
    rig_set_box_tilt(r, 0.0);
    r->in.accel_pend[2] = (int16_t)lround(r->p.accel_lsb_per_g);
    r->in.adc_pack_v = 700; /* ~27 V through the divider */
    r->in.adc_pack_i = 520; /* ~0.6 A */
    r->in.adc_fresh = 1;
}

static inline void rig_init(rig *r, const rc_params *p) { rig_init_at(r, p, 1000000u); }

/* One control tick on r->in, then the clock moves on by one period. */
static inline void rig_tick(rig *r) {
    rc_tick(&r->ctx, &r->in, &r->out);
    r->in.t_us += r->tick_us;
    r->ticks += 1;
}

static inline void rig_run(rig *r, int n) {
    for (int k = 0; k < n; ++k) rig_tick(r);
}

/* A command stamped with the next tick's sample time (same clock as rc_inputs.t_us). */
static inline int rig_command(rig *r, float speed, float lateral, int arm) {
    rc_command c;
    memset(&c, 0, sizeof c);
    c.speed_mps = speed;
    c.steer = lateral; /* rad/s or rad by p.steer_mode */
    c.arm = (uint8_t)arm;
    return rc_command_set(&r->ctx, &c, r->in.t_us);
}

/* A forced disarm (motors off at once), stamped like rig_command. */
static inline int rig_kill(rig *r) {
    rc_command c;
    memset(&c, 0, sizeof c);
    c.kill = 1;
    return rc_command_set(&r->ctx, &c, r->in.t_us);
}

/* Ticks through boot calibration; returns how many ticks it took. */
static inline int rig_calibrate(rig *r) {
    const int limit = rig_ticks_for(r, r->p.calibration_s) + 10;
    int n = 0;
    do {
        rig_tick(r);
        ++n;
        assert_true(n <= limit);
    } while (r->out.mode == RC_MODE_CALIBRATING);
    assert_int_equal(r->out.mode, RC_MODE_DISARMED);
    return n;
}

/* Calibrated, armed with a zero reference and one tick run. */
static inline void rig_arm(rig *r) {
    rig_calibrate(r);
    assert_int_equal(rig_command(r, 0.0f, 0.0f, 1), RC_CMD_OK);
    rig_tick(r);
    assert_int_equal(r->out.mode, RC_MODE_ARMED);
}

/* Encoder counts per tick of a steady forward joint rate (both motors turn together). */
static inline double rig_joint_rate_of_counts(const rig *r, int32_t counts_per_tick) {
    const double dt = r->tick_us * 1e-6;
    return 2.0 * TEST_PI * counts_per_tick / (r->p.counts_per_turn * r->p.gear_ratio * dt);
}

/* Advance both encoders by counts (steady rolling with the box still). */
static inline void rig_roll(rig *r, int32_t counts_per_tick) {
    r->in.encoder[0] += counts_per_tick;
    r->in.encoder[1] += counts_per_tick;
}

#endif
