/* Internal interfaces between the rover_core translation units (not installed). */
#ifndef RC_INTERNAL_H
#define RC_INTERNAL_H

#include "rover_core.h"

#define RC_PI 3.14159265358979f
#define RC_G0 9.80665f
#define RC_DEG2RAD (RC_PI / 180.0f)

static inline float rc_clampf(float x, float lo, float hi) {
    return x < lo ? lo : (x > hi ? hi : x);
}

static inline float rc_absf(float x) { return x < 0.0f ? -x : x; }

/* x wrapped to [-pi, pi), for angles that are integrated without bound (heading). */
static inline float rc_wrap_pi(float x) {
    while (x >= RC_PI) x -= 2.0f * RC_PI;
    while (x < -RC_PI) x += 2.0f * RC_PI;
    return x;
}

/* First-order low-pass step: y += (x - y) * dt / (tau + dt); tau <= 0 passes x through. */
static inline float rc_lowpass(float y, float x, float dt, float tau) {
    return tau > 0.0f ? y + (x - y) * (dt / (tau + dt)) : x;
}

/* Parameter table check shared by rc_init and PARAM_SET (rc_core.c): 1 when usable. */
int rc_params_valid(const rc_params *p);

/* Operator command from the radio side (rc_link.c), received at now_us; returns the
 * rc_command_status. A refused command changes nothing and does not refresh the link
 * timer. */
int rc_command_set(rc_ctx *ctx, const rc_command *cmd, uint32_t now_us);

static inline int rc_steer_is_lateral(const rc_params *p) { return p->steer_mode >= 0.5f; }

/* Estimator (rc_estimator.c). rc_est_calibrate returns 1 on the tick calibration completes. */
int rc_est_calibrate(rc_ctx *c, const rc_inputs *in, float dt);
void rc_est_update(rc_ctx *c, const rc_inputs *in, float dt);
void rc_est_adc(rc_ctx *c, const rc_inputs *in); /* pack V and I, in every mode */

/* Fuzzy gain schedule (rc_control.c): factors for kp, ki, kd from normalised |e|, |de|. */
void rc_fuzzy_gains(float e_norm, float de_norm, float *kp, float *ki, float *kd);

/* Controllers (rc_control.c): reference prefilter, speed and lateral loops, mixing. */
void rc_ctl_reset(rc_ctx *c);
/* braking: a stop (failsafe or a disarm while rolling), at brake_decel_mps2 and up to
 * brake_current_a for at most brake_peak_s */
void rc_ctl_step(rc_ctx *c, float speed_cmd, float steer_cmd, int braking, float dt,
                 rc_outputs *out);
/* Joint hold while calibrating: both joints at their boot encoder angles. */
void rc_ctl_hold(rc_ctx *c, float dt, rc_outputs *out);

#endif
