/* Controllers: reference prefilter, forward speed loop, lateral cascade, differential mixing.
 *
 * Forward (thesis 5.2.2, restructured): a fuzzy gain-scheduled PID on the speed error asks
 * for a pendulum forward angle (the angle sets the rolling torque, M g a sin(theta)); an inner
 * angle loop with rate damping turns that into joint torque, with the pendulum's weight torque
 * fed forward. The inner loop is the state-feedback term that damps the pendulum swing the
 * thesis's single PID left free (its 5 s rise and 9 s settling); the prefilter (slew-limited,
 * smoothed reference) with acceleration feed-forward keeps the overshoot small.
 *
 * Lateral (thesis 5.3.2): the joint-angle error, through Kw1 and an integral, is a rate
 * command; the shell roll rate (Omega_sphere) and the pendulum's world lateral rate
 * (Omega_pendulum), weighted by Kw2 and Kw3, are added to it; a rate PI turns it into joint
 * torque, with the lateral weight torque fed forward.
 *
 * Steering (rc_params.steer_mode). Lateral: the operator's reference is the joint angle, as in
 * the thesis. Yaw rate (the default): the operator asks for a yaw rate; its integral is the
 * heading to hold, and a heading PI turns (reference rate + kp x heading error) into a lateral
 * joint angle through the plant's own law, yaw rate = speed x curvature, curvature =
 * yaw_curv_per_rad x lateral angle; the integral finds the lean that cancels a slope's pull.
 * Below yaw_min_speed_mps the rover cannot turn by leaning: the loop lets go and re-captures
 * the heading it has. Reversing flips the lean for the same turn (the speed's sign).
 *
 * Mixing (figure 5.25): motor 1 drives forward + lateral, motor 2 forward - lateral, so the
 * common current makes forward torque and the difference lateral torque. Forward has priority
 * for the current budget; integrators stop while the limit clips (anti-windup).
 */
#include <math.h>

#include "rc_internal.h"

/* Sugeno rule table over (|e|, |de|), each with memberships small/medium/large. */
static const float FZ_KP[3][3] = {{0.8f, 0.9f, 1.0f}, {1.0f, 1.1f, 1.2f}, {1.2f, 1.3f, 1.4f}};
static const float FZ_KI[3][3] = {{1.4f, 1.2f, 1.0f}, {1.0f, 0.8f, 0.6f}, {0.5f, 0.4f, 0.3f}};
static const float FZ_KD[3][3] = {{1.0f, 1.2f, 1.4f}, {0.9f, 1.0f, 1.2f}, {0.7f, 0.8f, 1.0f}};

static void memberships(float x, float mu[3]) {
    x = rc_clampf(x, 0.0f, 1.0f);
    mu[0] = x < 0.5f ? 1.0f - 2.0f * x : 0.0f;
    mu[1] = x < 0.5f ? 2.0f * x : 2.0f - 2.0f * x;
    mu[2] = x > 0.5f ? 2.0f * x - 1.0f : 0.0f;
}

void rc_fuzzy_gains(float e_norm, float de_norm, float *kp, float *ki, float *kd) {
    float me[3], md[3];
    memberships(e_norm, me);
    memberships(de_norm, md);
    float w_sum = 0.0f, p = 0.0f, i = 0.0f, d = 0.0f;
    for (int a = 0; a < 3; ++a) {
        if (me[a] == 0.0f) continue; /* at most 2 x 2 rules fire: skip the rest on the Mega */
        for (int b = 0; b < 3; ++b) {
            if (md[b] == 0.0f) continue;
            const float w = me[a] * md[b];
            w_sum += w;
            p += w * FZ_KP[a][b];
            i += w * FZ_KI[a][b];
            d += w * FZ_KD[a][b];
        }
    }
    /* the triangles form a partition of unity, so w_sum is 1; guard anyway */
    const float inv = w_sum > 0.0f ? 1.0f / w_sum : 1.0f;
    *kp = p * inv;
    *ki = i * inv;
    *kd = d * inv;
}

void rc_ctl_reset(rc_ctx *c) {
    c->v_slew = c->v_ref = c->speed;
    c->a_ref = 0.0f;
    c->lat_ref = c->q_lat;
    c->heading_ref = c->heading;
    c->yaw_rate_ref = 0.0f;
    c->head_int = 0.0f;
    c->speed_int = 0.0f;
    c->lat_int = 0.0f;
    c->lat_rate_int = 0.0f;
    c->forward_cmd = c->theta;
}

static float slew(float x, float target, float rate, float dt) {
    const float step = rate * dt;
    return x + rc_clampf(target - x, -step, step);
}

/* Joint currents from the two joint torques: forward first, lateral gets the headroom left.
 * Sets the saturation flags of each axis. */
static void mix_currents(const rc_params *p, float lim, float tau_f, float tau_l, rc_outputs *out,
                         int *sat_f,
                int *sat_l) {
    const float inv2 = 0.5f / p->torque_per_amp;
    const float ic_raw = tau_f * inv2, id_raw = tau_l * inv2;
    const float ic = rc_clampf(ic_raw, -lim, lim);
    const float room = lim - rc_absf(ic);
    const float id = rc_clampf(id_raw, -room, room);
    *sat_f = ic != ic_raw;
    *sat_l = id != id_raw;
    out->current_a[0] = rc_clampf(ic + id, -lim, lim); /* the sum may round one ulp over */
    out->current_a[1] = rc_clampf(ic - id, -lim, lim);
}

void rc_ctl_hold(rc_ctx *c, float dt, rc_outputs *out) {
    const rc_params *p = &c->p;
    const float q[2] = {c->q_fwd, c->q_lat}, w[2] = {c->q_fwd_rate, c->q_lat_rate};
    float tau[2];
    for (int k = 0; k < 2; ++k) tau[k] = -(p->hold_kp * q[k] + p->hold_kd * w[k] + c->hold_int[k]);
    int sat_f, sat_l;
    mix_currents(p, p->current_limit_a, tau[0], tau[1], out, &sat_f, &sat_l);
    const int sat[2] = {sat_f, sat_l};
    for (int k = 0; k < 2; ++k) {
        if (!sat[k]) c->hold_int[k] += p->hold_ki * q[k] * dt;
    }
    out->saturated = (uint8_t)(sat_f || sat_l);
}

/* Yaw-rate steering: the lateral joint angle that turns at the reference rate and holds the
 * heading (see the file comment). */
static float heading_loop(rc_ctx *c, float yaw_rate_cmd, float dt) {
    const rc_params *p = &c->p;
    /* the rate the turn is expected to have reached by now (the lean's own lag): the
     * integral corrects only what is left after it, so it does not wind up during the rise */
    c->yaw_rate_ref = rc_lowpass(c->yaw_rate_ref, yaw_rate_cmd, dt, p->yaw_tau_s);
    const float v = c->speed;
    if (rc_absf(v) < p->yaw_min_speed_mps) {
        /* Too slow to turn by leaning. A turn asked for now starts from where the rover
         * points, and so does a start from rest (settling on a slope it may have turned since
         * it was armed); while it starts off, the heading it had is held. */
        if (yaw_rate_cmd != 0.0f || rc_absf(c->v_ref) < p->yaw_min_speed_mps) {
            c->heading_ref = c->heading;
        }
        /* At rest across a slope the pendulum's world lean is the static balance of the
         * slope's sideways pull (m l sin(lean) = M R sin(slope across)); once rolling, going
         * straight needs a joint lean of slope_lean_ff times it (twin: -15 deg for -22 deg on
         * 8 deg). The joint is brought there while stopped and the heading integral starts
         * from it, so the start does not swing. Slowly (2 s): fed back fast, the joint would
         * drive the ball's sideways roll. */
        c->head_int = rc_clampf(rc_lowpass(c->head_int, p->slope_lean_ff * c->lambda, dt, 2.0f),
                                -p->head_i_max_rad, p->head_i_max_rad);
        return c->head_int;
    }
    /* the lean's authority grows with speed; below 3 x yaw_min_speed_mps the inversion would
     * ask for more lean than helps, so it is taken at that speed */
    const float v_floor = 3.0f * p->yaw_min_speed_mps;
    const float v_eff = rc_absf(v) > v_floor ? v : (v > 0.0f ? v_floor : -v_floor);
    /* steady turns of the twin (lateral steering, 0.3..2 m/s, 5..15 deg of lean): yaw rate =
     * lean x c0 v / (1 + (v / v0)^2), the spinning shell stiffening against the turn as it
     * speeds up (c0 = 4.1 /m, v0 = 1.08 m/s fit those runs within 2 %) */
    const float vr = v_eff / p->yaw_stiff_speed_mps;
    const float per_rate = (1.0f + vr * vr) / (p->yaw_curv_per_rad * v_eff); /* rad per rad/s */
    const float dir = v > 0.0f ? 1.0f : -1.0f;
    float want; /* yaw rate asked of the lean, rad/s */
    if (yaw_rate_cmd != 0.0f) {
        /* turning: the rate itself, its error integrated (a heading reference running ahead
         * of a lagging turn would only add overshoot); the heading to hold is where it is */
        c->head_int = rc_clampf(c->head_int + p->yaw_rate_ki * (c->yaw_rate_ref - c->yaw_rate) *
                                                  per_rate * dt,
                                -p->head_i_max_rad, p->head_i_max_rad);
        c->heading_ref = c->heading;
        /* (a proportional term on the rate error was tried: from 2 on it sets off the
         * roll-yaw wobble; the lean's slow second mode, the last 10 % of a turn's rate over
         * ~4 s, is left to the integral) */
        want = yaw_rate_cmd;
    } else {
        const float e = rc_wrap_pi(c->heading_ref - c->heading);
        want = p->head_kp * e;
        c->head_int = rc_clampf(c->head_int + p->head_ki * e * dt * dir, -p->head_i_max_rad,
                                p->head_i_max_rad);
    }
    /* the ball also rolls sideways (a slope pulls it downhill): lean against that roll, as
     * the speed loop leans against the forward speed; roll rate > 0 moves the centre right.
     * Measured in the twin, not derived: this damping steadies the sideways roll across a
     * slope and on the way down, but with the pendulum pitched forward to climb it feeds the
     * roll-yaw wobble, so it fades out as the pendulum leans forward (gone at 17 deg). */
    const float kv = p->lat_kv * rc_clampf(1.0f - c->theta / 0.3f, 0.0f, 1.0f);
    const float lean = want * per_rate + c->head_int + kv * c->roll_rate;
    return rc_clampf(lean, -p->lateral_max_rad, p->lateral_max_rad);
}

void rc_ctl_step(rc_ctx *c, float speed_cmd, float steer_cmd, int braking, float dt,
                 rc_outputs *out) {
    const rc_params *p = &c->p;

    /* reference prefilter; a stop slews at the braking rate */
    c->v_slew = slew(c->v_slew, speed_cmd, braking ? p->brake_decel_mps2 : p->accel_max_mps2, dt);
    const float v_ref_prev = c->v_ref;
    c->v_ref = rc_lowpass(c->v_ref, c->v_slew, dt, braking ? p->brake_jerk_tau_s : p->jerk_tau_s);
    c->a_ref = (c->v_ref - v_ref_prev) / dt;
    const float lat_prev = c->lat_ref;
    if (rc_steer_is_lateral(p)) {
        c->lat_ref = slew(c->lat_ref, steer_cmd, p->lateral_rate_max, dt);
    } else {
        const float lat_cmd = heading_loop(c, steer_cmd, dt);
        c->lat_ref = slew(c->lat_ref, lat_cmd, p->steer_lat_rate_max, dt);
    }
    const float lat_ref_rate = (c->lat_ref - lat_prev) / dt;

    /* forward speed loop -> pendulum angle command */
    const float e = c->v_ref - c->speed;
    const float de = c->a_ref - c->accel;
    float fkp, fki, fkd;
    rc_fuzzy_gains(rc_absf(e) / p->speed_err_scale, rc_absf(de) / p->speed_derr_scale, &fkp,
                   &fki, &fkd);
    const float unsat = p->accel_ff_rad_per_mps2 * c->a_ref + fkp * p->speed_kp * e +
                        c->speed_int + fkd * p->speed_kd * de;
    const float cmd = rc_clampf(unsat, -p->forward_cmd_max_rad, p->forward_cmd_max_rad);
    c->forward_cmd = cmd;

    /* inner angle loop -> forward joint torque */
    const float tau_f = p->pendulum_weight_nm * sinf(cmd) + p->fwd_kp * (cmd - c->theta) -
                        p->fwd_kd * c->theta_rate + p->fwd_kv * e;

    /* lateral cascade -> lateral joint torque */
    const float e_lat = c->lat_ref - c->q_lat;
    const float w_cmd = lat_ref_rate + p->lat_kw1 * e_lat + c->lat_int + p->lat_kw2 * c->roll_rate +
                        p->lat_kw3 * (c->roll_rate + c->q_lat_rate);
    const float e_rate = w_cmd - c->q_lat_rate;
    const float tau_l = p->lateral_weight_nm * sinf(c->lambda) + p->lat_kr * e_rate +
                        c->lat_rate_int;

    /* mixing and saturation: forward first, lateral gets the headroom left */
    /* the ESCON's peak current while braking, for at most brake_peak_s (it refills at the
     * same rate over 20 s, as the drive's own thermal model lets the motor cool) */
    const int peak = braking && c->peak_used_s < p->brake_peak_s;
    const float lim = peak ? rc_escon_full_scale(p) : p->current_limit_a;
    int sat_f, sat_l;
    mix_currents(p, lim, tau_f, tau_l, out, &sat_f, &sat_l);
    sat_f = sat_f || (cmd != unsat);
    const float i_max = rc_absf(out->current_a[0]) > rc_absf(out->current_a[1])
                            ? rc_absf(out->current_a[0])
                            : rc_absf(out->current_a[1]);
    c->peak_used_s = i_max > p->current_limit_a
                         ? c->peak_used_s + dt
                         : rc_clampf(c->peak_used_s - dt * p->brake_peak_s / 20.0f, 0.0f,
                                     p->brake_peak_s);

    /* integrators, frozen while their output is clipped in the integrating direction */
    const float di = fki * p->speed_ki * e * dt;
    if (!(sat_f && di * unsat > 0.0f)) {
        c->speed_int = rc_clampf(c->speed_int + di, -p->speed_i_max_rad, p->speed_i_max_rad);
    }
    if (!sat_l) {
        c->lat_int += p->lat_ki * e_lat * dt;
        c->lat_rate_int = rc_clampf(c->lat_rate_int + p->lat_kri * e_rate * dt,
                                    -p->lat_i_max_nm, p->lat_i_max_nm);
    }

    out->saturated = (uint8_t)(sat_f || sat_l);
}
