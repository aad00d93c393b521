/* Mode logic and the tick entry point: calibrating -> disarmed <-> armed -> failsafe. */
#include <math.h>
#include <string.h>

#include "rc_internal.h"

void rc_params_default(rc_params *p) {
    memset(p, 0, sizeof *p);
    p->tick_s = 0.01f;
    p->calibration_s = 1.0f;
    p->failsafe_timeout_s = 0.5f;
    p->still_speed_mps = 0.02f;
    p->still_time_s = 0.5f;

    p->shell_radius_m = 0.25f;
    p->gear_ratio = 81.0f;
    p->counts_per_turn = 2000.0f;
    p->torque_per_amp = 81.0f * 0.0302f * 0.61f; /* N kT eta, table 3.1 */
    /* (m_p l_p - m_e l_e) g and m_p l_p g from table 4.1 */
    p->pendulum_weight_nm = (15.44337f * 0.133644f - 1.0f * 0.0656f) * RC_G0;
    /* m_p l_p g = 20.2 N m would cancel the pendulum's lateral weight, but at speed that
     * positive feedback on the world lateral angle feeds the gyroscopic roll-yaw wobble
     * (unstable at 2.5 m/s in the twin); the joint loop's integral holds the angle instead. */
    p->lateral_weight_nm = 0.0f;
    p->current_limit_a = 5.0f; /* ESCON 50/5 continuous */

    p->gyro_lsb_per_dps = 65.5f; /* FS_SEL = 1 */
    p->accel_lsb_per_g = 8192.0f; /* AFS_SEL = 1 */
    p->adc_v_per_code = 5.0f / 1023.0f;
    p->pack_divider = 0.125f;
    p->current_v_per_a = 0.066f;
    p->current_zero_v = 2.5f;

    p->tilt_tau_s = 5.0f;
    p->rate_tau_s = 0.01f;
    p->accel_tau_s = 0.05f;
    p->accel_lpf_tau_s = 0.05f;
    p->accel_gate_g = 0.1f;

    p->speed_max_mps = 3.0f;
    p->lateral_max_rad = 0.45f;
    p->accel_max_mps2 = 1.2f;
    p->jerk_tau_s = 0.5f;
    p->lateral_rate_max = 0.15f;

    p->speed_kp = 1.0f;
    p->speed_ki = 1.0f;
    p->speed_kd = 0.0f;
    p->speed_err_scale = 1.0f;
    p->speed_derr_scale = 2.0f;
    p->accel_ff_rad_per_mps2 = 0.31f;
    p->forward_cmd_max_rad = 1.0f; /* 57 deg: holding on 16 deg needs 50 (docs/firmware.md) */
    p->speed_i_max_rad = 0.8f;

    p->fwd_kp = 40.0f;
    p->fwd_kd = 9.0f;
    p->fwd_kv = 0.0f;

    p->lat_kw1 = 14.0f;
    p->lat_ki = 2.0f;
    p->lat_kw2 = 1.2f; /* Omega_sphere: damps the roll-yaw wobble in turns (0.8 let it grow
                          reversing or weaving on slopes with the Mega's 5.3 ms in the loop) */
    p->lat_kw3 = 0.0f;
    p->lat_kr = 10.0f; /* 15 chattered at 5 Hz with the Mega's 10 ms of delay in the loop */
    p->lat_kri = 0.0f;
    p->lat_i_max_nm = 5.0f;

    /* 3.3 V per cell of the 8S pack: above its 3.2 V empty point (sim/battery.py), below the
     * 3.55 V of the ground station's 10 % critical warning, so the operator hears first */
    p->pack_low_v = 26.4f;
    p->pack_low_s = 2.0f;

    p->calib_gyro_tol_dps = 1.0f;
    p->calib_accel_tol_g = 0.03f;
    p->calib_joint_tol_rad = 0.005f;
    /* the rigid rover's rolling mode on a slope loads the joint with up to ~14 N m at 15 deg:
     * 200 N m/rad keeps the joint within 4 deg, the integral returns it to the boot angle */
    p->hold_kp = 200.0f;
    p->hold_kd = 12.0f;
    p->hold_ki = 200.0f;

    p->accel_scl_x = p->accel_scl_y = p->accel_scl_z = 1.0f;

    p->steer_mode = (float)RC_STEER_YAW_RATE;
    p->yaw_rate_max_rad_s = 45.0f * RC_DEG2RAD;
    /* the twin's steady turns (rc_control.c, heading_loop): yaw = lean c0 v / (1 + (v/v0)^2) */
    p->yaw_curv_per_rad = 4.1f;
    p->yaw_stiff_speed_mps = 1.08f;
    p->head_kp = 2.0f;
    p->head_ki = 0.5f;
    p->head_i_max_rad = 0.45f; /* = lateral_max_rad: 11 deg across needs 21 deg of lean */
    p->yaw_rate_ki = 0.3f;
    p->yaw_tau_s = 1.0f; /* about the lean's slew at 0.15 rad/s: no windup on the rise */
    p->slope_lean_ff = 0.7f;
    p->yaw_min_speed_mps = 0.1f;
    p->steer_lat_rate_max = 0.15f; /* 0.3 set off the wobble reversing and weaving on slopes */
    p->lat_kv = 0.25f;
    /* a ball has no brake: with the motors off it rolls away down any slope the pendulum was
     * holding it on. 2 deg of hold lean is a 0.75 deg slope (theta = asin(R sin(alpha) / a),
     * a = 0.093 m); the twin's rolling resistance keeps it there */
    p->rest_lean_max_rad = 2.0f * RC_DEG2RAD;

    p->brake_decel_mps2 = 2.5f;
    p->brake_jerk_tau_s = 0.1f;
    /* The ESCON 50/5 allows 15 A for 4 s, but only with its set-value scale at 15 A, which
     * triples the current step (12.5 -> 37.5 mA) and costs the lateral step its 3 s settling.
     * Braking from 2.5 m/s is the same at 5 A and 15 A in the twin (still after ~1.4 s either
     * way: the pendulum's swing limits it), so the default keeps the 5 A scale. */
    p->brake_current_a = 5.0f;
    p->brake_peak_s = 4.0f;
}

float rc_steer_full_scale(const rc_params *p) {
    return p->steer_mode >= 0.5f ? p->lateral_max_rad : p->yaw_rate_max_rad_s;
}

static int positive(float x) { return isfinite(x) && x > 0.0f; }

/* every field of rc_params is a float: a NaN or infinite one is always a mistake */
static int all_finite(const rc_params *p) {
    const float *f = (const float *)(const void *)p;
    for (unsigned i = 0; i < sizeof *p / sizeof(float); ++i) {
        if (!isfinite(f[i])) return 0;
    }
    return 1;
}

int rc_params_valid(const rc_params *p) {
    if (!all_finite(p)) return 0;
    const float must_be_positive[] = {
        p->tick_s, p->shell_radius_m, p->gear_ratio, p->counts_per_turn, p->torque_per_amp,
        p->current_limit_a, p->gyro_lsb_per_dps, p->accel_lsb_per_g, p->pack_divider,
        p->current_v_per_a, p->tilt_tau_s, p->accel_max_mps2, p->lateral_rate_max,
        p->speed_err_scale, p->speed_derr_scale, p->failsafe_timeout_s,
        p->calib_gyro_tol_dps, p->calib_accel_tol_g, p->calib_joint_tol_rad,
        p->yaw_rate_max_rad_s, p->yaw_curv_per_rad, p->yaw_min_speed_mps, p->steer_lat_rate_max,
        p->yaw_stiff_speed_mps, p->brake_decel_mps2, p->brake_current_a,
        p->accel_scl_x, p->accel_scl_y, p->accel_scl_z,
    };
    for (unsigned k = 0; k < sizeof must_be_positive / sizeof must_be_positive[0]; ++k) {
        if (!positive(must_be_positive[k])) return 0;
    }
    const int steer_ok = p->steer_mode == (float)RC_STEER_YAW_RATE ||
                         p->steer_mode == (float)RC_STEER_LATERAL;
    return steer_ok && p->calibration_s >= 0.0f && p->pack_low_v >= 0.0f &&
           p->pack_low_s >= 0.0f && p->hold_kp >= 0.0f && p->hold_kd >= 0.0f &&
           p->hold_ki >= 0.0f && p->head_kp >= 0.0f && p->head_ki >= 0.0f &&
           p->head_i_max_rad >= 0.0f && p->lat_kv >= 0.0f && p->rest_lean_max_rad >= 0.0f &&
           p->yaw_rate_ki >= 0.0f &&
           p->brake_jerk_tau_s >= 0.0f && p->brake_peak_s >= 0.0f;
}

int rc_init(rc_ctx *ctx, const rc_params *p) {
    if (!rc_params_valid(p)) return -1;
    memset(ctx, 0, sizeof *ctx);
    ctx->p = *p;
    ctx->mode = RC_MODE_CALIBRATING;
    ctx->calib_state = RC_CAL_COLLECTING;
    return 0;
}

int rc_command_set(rc_ctx *ctx, const rc_command *cmd, uint32_t now_us) {
    const rc_params *p = &ctx->p;
    int status = RC_CMD_OK;
    if (!isfinite(cmd->speed_mps) || !isfinite(cmd->steer)) {
        status = RC_CMD_NOT_FINITE;
    } else if (fabsf(cmd->speed_mps) > p->speed_max_mps ||
               fabsf(cmd->steer) > rc_steer_full_scale(p)) {
        status = RC_CMD_OUT_OF_RANGE;
    } else if (cmd->arm && ctx->mode == RC_MODE_CALIBRATING) {
        status = RC_CMD_NOT_CALIBRATED;
    } else if (cmd->arm && ctx->low_voltage) {
        status = RC_CMD_LOW_VOLTAGE;
    }
    ctx->command_status = (uint8_t)status;
    if (status != RC_CMD_OK) return status;

    ctx->cmd_speed_mps = cmd->speed_mps;
    ctx->cmd_steer = cmd->steer;
    ctx->last_command_us = now_us;
    ctx->have_command = 1;
    if (!cmd->arm) {
        ctx->arm_latch = 0;
        if (cmd->kill && (ctx->mode == RC_MODE_ARMED || ctx->mode == RC_MODE_FAILSAFE)) {
            ctx->mode = RC_MODE_DISARMED; /* motors off at once */
        } else if (ctx->mode == RC_MODE_ARMED) {
            ctx->mode = RC_MODE_FAILSAFE; /* a controlled stop: brake, then disarm once still */
            ctx->still_s = 0.0f;
        }
    } else if (ctx->mode == RC_MODE_FAILSAFE) {
        ctx->mode = RC_MODE_ARMED; /* link back before the rover stopped: resume */
    } else if (ctx->mode == RC_MODE_DISARMED && !ctx->arm_latch) {
        ctx->arm_latch = 1; /* after a disarm, arming needs a fresh arm = 0 -> 1 edge */
        ctx->mode = RC_MODE_ARMED;
        rc_ctl_reset(ctx);
    }
    return status;
}

/* Pack protection: a reading below pack_low_v held for pack_low_s latches the low-voltage stop;
 * an armed core then brakes as in failsafe and disarms once still. */
static void pack_guard(rc_ctx *ctx, const rc_inputs *in, float dt) {
    const rc_params *p = &ctx->p;
    if (in->adc_fresh) ctx->adc_seen = 1;
    if (p->pack_low_v <= 0.0f || !ctx->adc_seen || ctx->mode == RC_MODE_CALIBRATING) return;
    ctx->low_v_s = ctx->pack_v < p->pack_low_v ? ctx->low_v_s + dt : 0.0f;
    if (ctx->low_v_s >= p->pack_low_s) ctx->low_voltage = 1;
    if (ctx->low_voltage && ctx->mode == RC_MODE_ARMED) {
        ctx->mode = RC_MODE_FAILSAFE;
        ctx->still_s = 0.0f;
    }
}

static void fill_estimates(const rc_ctx *c, rc_outputs *out) {
    out->speed_mps = c->speed;
    out->accel_mps2 = c->accel;
    out->forward_rad = c->theta;
    out->forward_rate_rad_s = c->theta_rate;
    out->lateral_rad = c->lambda;
    out->lateral_joint_rad = c->q_lat;
    out->lateral_joint_rate = c->q_lat_rate;
    out->shell_roll_rate = c->roll_rate;
    out->forward_cmd_rad = c->forward_cmd;
    out->speed_ref_mps = c->v_ref;
    out->lateral_ref_rad = c->lat_ref;
    out->pack_v = c->pack_v;
    out->pack_a = c->pack_a;
    out->heading_rad = c->heading;
    out->yaw_rate_rad_s = c->yaw_rate;
    out->yaw_rate_ref_rad_s = c->yaw_rate_ref;
    out->heading_ref_rad = c->heading_ref;
    out->calib_state = c->calib_state;
}

void rc_tick(rc_ctx *ctx, const rc_inputs *in, rc_outputs *out) {
    const rc_params *p = &ctx->p;
    float dt = p->tick_s;
    if (ctx->started) {
        dt = (float)(uint32_t)(in->t_us - ctx->last_tick_us) * 1e-6f; /* wrap-safe */
        dt = rc_clampf(dt, 0.2f * p->tick_s, 5.0f * p->tick_s);
    }
    ctx->started = 1;
    ctx->last_tick_us = in->t_us;
    memset(out, 0, sizeof *out);
    rc_est_adc(ctx, in);

    if (ctx->mode == RC_MODE_CALIBRATING) {
        if (rc_est_calibrate(ctx, in, dt)) {
            ctx->mode = RC_MODE_DISARMED;
            rc_est_update(ctx, in, dt);
        } else {
            rc_ctl_hold(ctx, dt, out); /* keep the rover one rigid body until it rests */
        }
    } else {
        rc_est_update(ctx, in, dt);
    }

    /* signed age: a command stamped a little after this tick's sample is fresh, not 71 min old */
    pack_guard(ctx, in, dt);
    const float age_s = (float)(int32_t)(in->t_us - ctx->last_command_us) * 1e-6f;
    if (ctx->mode == RC_MODE_ARMED && ctx->have_command && age_s > p->failsafe_timeout_s) {
        ctx->mode = RC_MODE_FAILSAFE;
        ctx->still_s = 0.0f;
    }
    if (ctx->mode == RC_MODE_ARMED) {
        rc_ctl_step(ctx, ctx->cmd_speed_mps, ctx->cmd_steer, 0, dt, out);
    } else if (ctx->mode == RC_MODE_FAILSAFE) {
        rc_ctl_step(ctx, 0.0f, 0.0f, 1, dt, out);
        ctx->still_s = fabsf(ctx->speed) < p->still_speed_mps ? ctx->still_s + dt : 0.0f;
        /* on a slope the pendulum is what holds the ball: stay armed, holding */
        const int level = fabsf(ctx->theta) <= p->rest_lean_max_rad &&
                          fabsf(ctx->lambda) <= p->rest_lean_max_rad;
        if (ctx->still_s >= p->still_time_s && level) {
            ctx->mode = RC_MODE_DISARMED;
            out->current_a[0] = out->current_a[1] = 0.0f;
            out->saturated = 0;
        }
    }
    out->mode = ctx->mode;
    out->command_status = ctx->command_status;
    fill_estimates(ctx, out);
}

float rc_escon_full_scale(const rc_params *p) {
    return p->brake_current_a > p->current_limit_a ? p->brake_current_a : p->current_limit_a;
}

uint32_t rc_abi_version(void) { return RC_ABI_VERSION; }

uint32_t rc_sizeof(int which) {
    switch (which) {
    case 0: return (uint32_t)sizeof(rc_ctx);
    case 1: return (uint32_t)sizeof(rc_inputs);
    case 2: return (uint32_t)sizeof(rc_outputs);
    case 3: return (uint32_t)sizeof(rc_params);
    default: return 0u;
    }
}
