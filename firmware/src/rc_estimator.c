/* On-board state estimation from the raw samples: pendulum forward and lateral angles and
 * rates, lateral joint angle, shell speed and acceleration, shell roll rate, pack V and I.
 *
 * Attitude: the differential box turns with the pendulum's forward swing but not with the
 * shell's spin, so its IMU is the one that sees a slow, well-behaved motion. The core tracks
 * the world "up" vector in the box's frame (a tilt-only complementary filter: gyro
 * propagation, slow pull towards the accelerometer's direction once the shell's own forward
 * and centripetal accelerations are removed, and only while the accelerometer reads about
 * 1 g). Tracking a vector rather than one angle keeps yaw (turning) out of the tilt. From
 * up and the encoders' lateral joint angle follow the pendulum's forward and lateral angles
 * exactly as the twin defines its ground truth (sim/twin.py, assembly_angles).
 *
 * Speed: the shell spins at (box rate + forward joint rate along the shaft); rolling without
 * slip moves the centre at R times that spin's component on the horizontal left axis.
 * In steady rolling the box is still and the speed is encoder-exact.
 *
 * The pendulum IMU is read and calibrated but not fused: it hangs 0.12 m below the shaft,
 * where the swing's own accelerations dominate; the box IMU and the encoders already give the
 * lateral angle.
 */
#include <math.h>

#include "rc_internal.h"

/* a - b for free-running int32 counters, correct across the wrap (two's complement) */
static int32_t wrap_diff(int32_t a, int32_t b) { return (int32_t)((uint32_t)a - (uint32_t)b); }

static int near_one_g(const rc_params *p, const float f[3]) {
    const float n = sqrtf(f[0] * f[0] + f[1] * f[1] + f[2] * f[2]) * (1.0f / RC_G0);
    return rc_absf(n - 1.0f) < p->accel_gate_g;
}

static void normalise(float v[3]) {
    const float n = sqrtf(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]);
    if (n > 1e-6f) {
        v[0] /= n;
        v[1] /= n;
        v[2] /= n;
    } else {
        v[0] = v[1] = 0.0f;
        v[2] = 1.0f;
    }
}

/* Encoder joint angles and rates, in every mode. Integer arithmetic on the counts: the
 * counters grow without bound as the shell rolls (a float loses counts after ~0.5 km) and wrap
 * after ~21 km; differences of int32 counts, taken with unsigned wrap-around, stay exact. The
 * lateral joint angle is the bounded difference m1 - m2. Returns the raw forward joint rate. */
static float joints_update(rc_ctx *c, const rc_inputs *in, float dt) {
    const rc_params *p = &c->p;
    const float k_joint = 2.0f * RC_PI / p->counts_per_turn * (0.5f / p->gear_ratio);
    const float q_l = (float)wrap_diff(in->encoder[0], in->encoder[1]) * k_joint;
    if (!c->joints_started) {
        c->enc_prev[0] = in->encoder[0];
        c->enc_prev[1] = in->encoder[1];
        c->q_lat_prev = q_l;
        c->joints_started = 1;
    }
    const int32_t d1 = wrap_diff(in->encoder[0], c->enc_prev[0]);
    const int32_t d2 = wrap_diff(in->encoder[1], c->enc_prev[1]);
    c->enc_prev[0] = in->encoder[0];
    c->enc_prev[1] = in->encoder[1];
    const float dq_f = (float)(d1 + d2) * k_joint;
    c->q_fwd += dq_f;
    const float q_f_rate = dq_f / dt;
    const float q_l_rate = (q_l - c->q_lat_prev) / dt;
    c->q_lat_prev = q_l;
    c->q_lat = q_l;
    c->q_fwd_rate = rc_lowpass(c->q_fwd_rate, q_f_rate, dt, p->rate_tau_s);
    c->q_lat_rate = rc_lowpass(c->q_lat_rate, q_l_rate, dt, p->rate_tau_s);
    return q_f_rate;
}

/* The box accelerometer's specific force, m/s^2, through the unit's stored calibration. */
static void accel_calibrated(const rc_params *p, const int16_t raw[3], float f[3]) {
    const float a_scale = RC_G0 / p->accel_lsb_per_g;
    f[0] = ((float)raw[0] * a_scale - p->accel_off_x) / p->accel_scl_x;
    f[1] = ((float)raw[1] * a_scale - p->accel_off_y) / p->accel_scl_y;
    f[2] = ((float)raw[2] * a_scale - p->accel_off_z) / p->accel_scl_z;
}

static void calib_restart(rc_ctx *c, const rc_inputs *in, uint8_t why) {
    for (int k = 0; k < 3; ++k) {
        c->calib_sum_diff[k] = c->calib_sum_pend[k] = c->calib_sum_acc[k] = 0.0f;
        c->calib_ref_gyro[k] = in->gyro_diff[k];
        c->calib_ref_gyro[3 + k] = in->gyro_pend[k];
        c->calib_ref_acc[k] = in->accel_diff[k];
    }
    c->calib_ref_q[0] = c->q_fwd;
    c->calib_ref_q[1] = c->q_lat;
    c->calib_n = 0u;
    c->calib_elapsed_s = 0.0f;
    c->calib_state = why;
}

static int beyond(int16_t a, int16_t b, float tol) { return rc_absf((float)a - (float)b) > tol; }

/* What moved since the window's first sample, or RC_CAL_COLLECTING when nothing did. */
static uint8_t calib_motion(const rc_ctx *c, const rc_inputs *in) {
    const rc_params *p = &c->p;
    const float g_tol = p->calib_gyro_tol_dps * p->gyro_lsb_per_dps;
    const float a_tol = p->calib_accel_tol_g * p->accel_lsb_per_g;
    for (int k = 0; k < 3; ++k) {
        if (beyond(in->gyro_diff[k], c->calib_ref_gyro[k], g_tol) ||
            beyond(in->gyro_pend[k], c->calib_ref_gyro[3 + k], g_tol)) {
            return RC_CAL_GYRO_MOVED;
        }
    }
    for (int k = 0; k < 3; ++k) {
        if (beyond(in->accel_diff[k], c->calib_ref_acc[k], a_tol)) return RC_CAL_ACCEL_MOVED;
    }
    if (rc_absf(c->q_fwd - c->calib_ref_q[0]) > p->calib_joint_tol_rad ||
        rc_absf(c->q_lat - c->calib_ref_q[1]) > p->calib_joint_tol_rad) {
        return RC_CAL_JOINT_MOVED;
    }
    return RC_CAL_COLLECTING;
}

/* Boot calibration. The motors hold both joints (rc_ctl_hold), so the rover is one rigid body;
 * on a slope it rolls until its centre of mass is over the contact and then rests, box tilted
 * (on 11 deg by about 30 deg). Only a window of calibration_s with no motion counts: its mean
 * gyro readings are the offsets, and its mean specific force, less the unit's stored
 * accelerometer offsets, is exactly the world up in the box frame, so the tilt starts right
 * on any slope (no level assumption). Any motion restarts the window and says what moved. */
int rc_est_calibrate(rc_ctx *c, const rc_inputs *in, float dt) {
    const rc_params *p = &c->p;
    (void)joints_update(c, in, dt);
    if (c->calib_n == 0u) {
        calib_restart(c, in, c->calib_state);
    } else {
        const uint8_t moved = calib_motion(c, in);
        if (moved != RC_CAL_COLLECTING) calib_restart(c, in, moved);
    }
    for (int k = 0; k < 3; ++k) {
        c->calib_sum_diff[k] += (float)in->gyro_diff[k];
        c->calib_sum_pend[k] += (float)in->gyro_pend[k];
        c->calib_sum_acc[k] += (float)in->accel_diff[k];
    }
    c->calib_n += 1u;
    c->calib_elapsed_s += dt;
    if (c->calib_elapsed_s + 0.5f * dt < p->calibration_s) return 0;

    const float inv = 1.0f / (float)c->calib_n;
    const float g_scale = RC_DEG2RAD / p->gyro_lsb_per_dps;
    const float a_scale = RC_G0 / p->accel_lsb_per_g;
    const float off[3] = {p->accel_off_x, p->accel_off_y, p->accel_off_z};
    const float scl[3] = {p->accel_scl_x, p->accel_scl_y, p->accel_scl_z};
    for (int k = 0; k < 3; ++k) {
        c->gyro_bias_diff[k] = c->calib_sum_diff[k] * inv * g_scale;
        c->gyro_bias_pend[k] = c->calib_sum_pend[k] * inv * g_scale;
        c->acc_f[k] = c->up[k] = (c->calib_sum_acc[k] * inv * a_scale - off[k]) / scl[k];
    }
    normalise(c->up);
    c->est_started = 1;
    c->heading = 0.0f;
    c->calib_state = RC_CAL_DONE;
    return 1;
}

void rc_est_update(rc_ctx *c, const rc_inputs *in, float dt) {
    const rc_params *p = &c->p;
    const float g_scale = RC_DEG2RAD / p->gyro_lsb_per_dps;
    float g[3], f[3];
    accel_calibrated(p, in->accel_diff, f);
    for (int k = 0; k < 3; ++k) g[k] = (float)in->gyro_diff[k] * g_scale - c->gyro_bias_diff[k];
    if (!c->est_started) {
        for (int k = 0; k < 3; ++k) {
            c->up[k] = f[k];
            c->acc_f[k] = f[k];
        }
        normalise(c->up);
        c->est_started = 1;
    }
    float *u = c->up;
    /* the shell's contact vibration reaches the box: average the vector, then use it */
    for (int k = 0; k < 3; ++k) c->acc_f[k] = rc_lowpass(c->acc_f[k], f[k], dt, p->accel_lpf_tau_s);

    /* propagate up (fixed in the world) in the box frame: du/dt = u x omega */
    const float du0 = u[1] * g[2] - u[2] * g[1];
    const float du1 = u[2] * g[0] - u[0] * g[2];
    const float du2 = u[0] * g[1] - u[1] * g[0];
    u[0] += du0 * dt;
    u[1] += du1 * dt;
    u[2] += du2 * dt;
    normalise(u);

    /* heading axes in the box frame: forward = shaft x up, left = up x forward */
    float cr = sqrtf(u[0] * u[0] + u[2] * u[2]);
    if (cr < 1e-3f) cr = 1e-3f;
    const float fw[3] = {u[2] / cr, 0.0f, -u[0] / cr};
    const float lf[3] = {u[1] * fw[2] - u[2] * fw[1], u[2] * fw[0] - u[0] * fw[2],
                         u[0] * fw[1] - u[1] * fw[0]};

    /* encoders: joint rates; speed from the shell's spin on the left axis */
    const float q_f_rate = joints_update(c, in, dt);
    const float q_l = c->q_lat;
    const float spin_left = g[0] * lf[0] + (g[1] + q_f_rate) * lf[1] + g[2] * lf[2];
    const float v_prev = c->speed;
    c->speed = rc_lowpass(c->speed, p->shell_radius_m * spin_left, dt, p->rate_tau_s);
    c->accel = rc_lowpass(c->accel, (c->speed - v_prev) / dt, dt, p->accel_tau_s);
    /* The heading is that of forward = shaft x up. In the (forward, shaft, up) basis the box
     * rate is a f + b s + y u, and only y turns the heading; the shaft is the box's y axis
     * and leans by s.u = u[1], so y = (g.u - g[1] u[1]) / (1 - u[1]^2). (g.u alone would
     * count the pendulum's forward swing, b, as a turn whenever the shaft leans, as it does
     * across a slope.) */
    const float cu = 1.0f - u[1] * u[1];
    const float yaw_rate = (g[0] * u[0] + g[2] * u[2]) / (cu > 1e-3f ? cu : 1e-3f);
    c->yaw_rate = yaw_rate;
    c->heading = rc_wrap_pi(c->heading + yaw_rate * dt);

    /* accelerometer correction, shell acceleration (forward + centripetal) removed */
    const float a_fw = c->accel, a_lf = c->speed * yaw_rate;
    float fc[3];
    for (int k = 0; k < 3; ++k) fc[k] = c->acc_f[k] - a_fw * fw[k] - a_lf * lf[k];
    if (near_one_g(p, fc)) {
        normalise(fc);
        const float k = dt / (p->tilt_tau_s + dt);
        for (int i = 0; i < 3; ++i) u[i] += k * (fc[i] - u[i]);
        normalise(u);
    }

    /* angles as the twin's ground truth defines them */
    cr = sqrtf(u[0] * u[0] + u[2] * u[2]);
    c->theta = atan2f(u[0] / (cr > 1e-3f ? cr : 1e-3f), u[2]);
    c->theta_rate = -g[1];
    /* pendulum z axis in the box frame, rotated by the lateral joint about x */
    const float zp1 = -sinf(q_l), zp2 = cosf(q_l);
    const float s_lat = -(zp1 * lf[1] + zp2 * lf[2]);
    c->lambda = asinf(rc_clampf(s_lat, -1.0f, 1.0f));
    c->roll_rate = g[0] * fw[0] + g[2] * fw[2];
}

void rc_est_adc(rc_ctx *c, const rc_inputs *in) {
    const rc_params *p = &c->p;
    if (in->adc_fresh) {
        const float v_pin = (float)in->adc_pack_v * p->adc_v_per_code;
        const float i_pin = (float)in->adc_pack_i * p->adc_v_per_code;
        c->pack_v = v_pin / p->pack_divider;
        c->pack_a = (i_pin - p->current_zero_v) / p->current_v_per_a;
    }
}
