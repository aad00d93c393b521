/*
 * rover_core: the spherical rover's control firmware core (C99, no allocation, no globals).
 *
 * The same code runs on the Arduino Mega (firmware/avr), on the host as a shared library the
 * MuJoCo twin loads (software in the loop), and in the host unit tests. Everything it knows
 * lives in one rc_ctx; everything it is tuned by lives in one rc_params table.
 *
 * HAL boundary: once per control tick the platform fills an rc_inputs with the raw sensor
 * samples (both MPU-6050s, both HEDL encoders, the pack ADC, a microsecond timestamp) and calls
 * rc_tick, which returns the two motor current setpoints for the ESCON drivers in rc_outputs.
 *
 * Frames (docs/twin.md): x forward, y left along the main shaft, z up. The differential IMU sits
 * on the differential box (it turns with the pendulum's forward swing, not with the shell);
 * the pendulum IMU sits on the pendulum. Joint signs: pendulum_forward > 0 swings the pendulum
 * towards +x, pendulum_lateral > 0 tilts it towards +y.
 *
 * Commands arrive over the radio as MAVLink (include/rover_link.h: MANUAL_CONTROL, arm and
 * disarm commands, parameters); without a valid command for params.failsafe_timeout_s an armed
 * core goes to failsafe.
 */
#ifndef ROVER_CORE_H
#define ROVER_CORE_H

#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

#define RC_ABI_VERSION 4u

/* Operating modes (rc_outputs.mode). */
enum rc_mode {
    RC_MODE_CALIBRATING = 0, /* boot: joint held, averaging gyro offsets at rest, arming refused */
    RC_MODE_DISARMED = 1,    /* motors off (zero current) */
    RC_MODE_ARMED = 2,       /* speed and lateral control running */
    RC_MODE_FAILSAFE = 3     /* no valid command, or a disarm while rolling: braking to 0 m/s
                                as hard as the drives allow, disarms once still */
};

/* Where the boot calibration stands (rc_outputs.calib_state): it completes only after
 * calibration_s without motion; any motion restarts the window and says what moved. */
enum rc_calib_state {
    RC_CAL_DONE = 0,          /* calibrated: gyro offsets and the tilt are set */
    RC_CAL_COLLECTING = 1,    /* at rest so far, averaging */
    RC_CAL_GYRO_MOVED = 2,    /* window restarted: a gyro rate changed by > calib_gyro_tol_dps */
    RC_CAL_ACCEL_MOVED = 3,   /* window restarted: the accelerometer moved by > calib_accel_tol_g */
    RC_CAL_JOINT_MOVED = 4    /* window restarted: a joint moved by > calib_joint_tol_rad */
};

/* Steering modes (rc_params.steer_mode): what MANUAL_CONTROL y (and rc_command.steer) means. */
enum rc_steer_mode {
    RC_STEER_YAW_RATE = 0, /* yaw-rate reference, +-yaw_rate_max_rad_s; stick centred holds heading */
    RC_STEER_LATERAL = 1   /* the thesis's lateral joint angle reference, +-lateral_max_rad */
};

/* Why the last command was refused (rc_outputs.command_status). */
enum rc_command_status {
    RC_CMD_OK = 0,
    RC_CMD_NOT_FINITE = 1,    /* a NaN or infinite field */
    RC_CMD_OUT_OF_RANGE = 2,  /* speed or steering reference beyond params limits */
    RC_CMD_NOT_CALIBRATED = 3, /* arming asked for while the gyros are still calibrating */
    RC_CMD_LOW_VOLTAGE = 4     /* arming asked for after the pack's low-voltage stop */
};

/* Raw samples of one control tick, exactly as the peripherals deliver them. */
typedef struct {
    uint32_t t_us;           /* sample time, microseconds since boot (wraps after 71 min) */
    int16_t gyro_pend[3];    /* pendulum IMU angular rate, raw LSB, sensor frame x,y,z */
    int16_t accel_pend[3];   /* pendulum IMU specific force, raw LSB (+1 g on z at rest) */
    int16_t gyro_diff[3];    /* differential-box IMU angular rate, raw LSB */
    int16_t accel_diff[3];   /* differential-box IMU specific force, raw LSB */
    int32_t encoder[2];      /* motor 1, motor 2 shaft encoder counts (quadrature decoded) */
    uint16_t adc_pack_v;     /* pack voltage ADC code (10 bit, through the divider) */
    uint16_t adc_pack_i;     /* pack current ADC code (10 bit, ACS712) */
    uint8_t adc_fresh;       /* 1 when the ADC codes were converted this tick */
    uint8_t pad[3];
} rc_inputs;

/* What one tick decided, plus the estimates behind it (telemetry, SI units). */
typedef struct {
    float current_a[2];        /* motor 1, motor 2 current setpoints, A (+ = forward torque) */
    uint8_t mode;              /* enum rc_mode */
    uint8_t command_status;    /* enum rc_command_status of the last command */
    uint8_t saturated;         /* 1 when the current limit clipped this tick's demand */
    uint8_t calib_state;       /* enum rc_calib_state */
    float speed_mps;           /* estimated shell-centre speed along the heading, m/s */
    float accel_mps2;          /* estimated acceleration along the heading, m/s^2 */
    float forward_rad;         /* estimated pendulum-assembly forward angle (world), rad */
    float forward_rate_rad_s;  /* its rate, rad/s */
    float lateral_rad;         /* estimated pendulum lateral angle (world), rad */
    float lateral_joint_rad;   /* pendulum-to-shaft lateral joint angle (encoders), rad */
    float lateral_joint_rate;  /* its rate, rad/s */
    float shell_roll_rate;     /* shell rate about the heading axis, rad/s */
    float forward_cmd_rad;     /* pendulum forward angle the speed loop asks for, rad */
    float speed_ref_mps;       /* prefiltered speed reference in force, m/s */
    float lateral_ref_rad;     /* prefiltered lateral reference in force, rad */
    float pack_v;              /* pack voltage from the ADC, V */
    float pack_a;              /* pack current from the ADC, A (+ = discharge) */
    float heading_rad;         /* integrated heading since calibration, rad (+ = left, CCW from
                                  above; wrapped to +-pi; drifts with the gyro, no magnetometer) */
    float yaw_rate_rad_s;      /* world yaw rate from the box gyro, rad/s (+ = left) */
    float yaw_rate_ref_rad_s;  /* yaw-rate reference in force, rad/s (yaw_rate steering) */
    float heading_ref_rad;     /* heading the loop holds, rad (yaw_rate steering) */
} rc_outputs;

/* Every gain and limit of the core. rc_params_default fills the tuned values. */
typedef struct {
    /* timing */
    float tick_s;                  /* control period, s (nominal; dt is measured from t_us) */
    float calibration_s;           /* boot gyro-offset averaging time at rest, s */
    float failsafe_timeout_s;      /* command age that triggers failsafe, s */
    float still_speed_mps;         /* |speed| below which the rover counts as still, m/s */
    float still_time_s;            /* time still before failsafe disarms, s */
    /* geometry and drive chain */
    float shell_radius_m;          /* R, m */
    float gear_ratio;              /* motor turns per joint turn (GP 42 C 81:1) */
    float counts_per_turn;         /* encoder counts per motor turn */
    float torque_per_amp;          /* joint torque per motor amp, N m/A (N kT eta) */
    float pendulum_weight_nm;      /* forward gravity torque at 90 deg, N m (m g l of assembly) */
    float lateral_weight_nm;       /* lateral gravity torque at 90 deg, N m (pendulum only) */
    float current_limit_a;         /* per-motor setpoint limit, A (the ESCON's continuous) */
    /* sensor scaling */
    float gyro_lsb_per_dps;        /* MPU-6050 gyro sensitivity, LSB/(deg/s) */
    float accel_lsb_per_g;         /* MPU-6050 accel sensitivity, LSB/g */
    float adc_v_per_code;          /* ADC volts per code (Vref / 1023) */
    float pack_divider;            /* pack voltage divider ratio (V_adc / V_pack) */
    float current_v_per_a;         /* ACS712 sensitivity, V/A */
    float current_zero_v;          /* ACS712 output at 0 A, V */
    /* estimator */
    float tilt_tau_s;              /* complementary filter time constant, s */
    float rate_tau_s;              /* encoder-rate low-pass time constant, s */
    float accel_tau_s;             /* acceleration estimate low-pass time constant, s */
    float accel_lpf_tau_s;         /* accelerometer vector low-pass before the tilt, s */
    float accel_gate_g;            /* skip tilt correction while | |f| - 1 g | exceeds this, g */
    /* reference prefilter */
    float speed_max_mps;           /* largest accepted |speed reference|, m/s */
    float lateral_max_rad;         /* largest accepted |lateral reference|, rad */
    float accel_max_mps2;          /* speed reference slew limit, m/s^2 */
    float jerk_tau_s;              /* speed reference smoothing after the slew limit, s */
    float lateral_rate_max;        /* lateral reference slew limit, rad/s */
    /* forward speed loop: fuzzy gain-scheduled PID -> pendulum angle command */
    float speed_kp;                /* rad per m/s (nominal, scaled by the fuzzy table) */
    float speed_ki;                /* rad per m */
    float speed_kd;                /* rad per m/s^2 */
    float speed_err_scale;         /* |error| at which the fuzzy input saturates, m/s */
    float speed_derr_scale;        /* |d error/dt| at which the fuzzy input saturates, m/s^2 */
    float accel_ff_rad_per_mps2;   /* pendulum angle per m/s^2 of reference acceleration */
    float forward_cmd_max_rad;     /* pendulum forward angle command limit, rad */
    float speed_i_max_rad;         /* integral contribution limit, rad */
    /* forward inner loop: pendulum angle -> joint torque */
    float fwd_kp;                  /* N m/rad */
    float fwd_kd;                  /* N m s/rad */
    float fwd_kv;                  /* N m per m/s of speed error (state feedback on speed) */
    /* lateral cascade (thesis 5.3.2): angle PI -> rate command + Omega compensation -> rate PI */
    float lat_kw1;                 /* rate command per rad of joint-angle error, 1/s */
    float lat_ki;                  /* integral on the joint-angle error, 1/s^2 */
    float lat_kw2;                 /* weight of the shell roll rate (Omega_sphere) */
    float lat_kw3;                 /* weight of the pendulum lateral world rate (Omega_pendulum) */
    float lat_kr;                  /* joint torque per rad/s of rate error, N m s/rad */
    float lat_kri;                 /* joint torque per rad of integrated rate error, N m/rad */
    float lat_i_max_nm;            /* inner integral limit, N m */
    /* pack protection: below pack_low_v for pack_low_s the core brakes to a stop, disarms and
     * refuses to arm until reset (latched: the pack recovers at rest, it is still empty) */
    float pack_low_v;              /* pack voltage limit, V (0 = off); above the pack's cut-off */
    float pack_low_s;              /* time below it before the stop, s (load sags are brief) */
    /* boot calibration: the window restarts on motion beyond these (sensor noise is ~0.04 deg/s
     * and ~3 mg rms at the DLPF's 44 Hz; a held rover at rest stays well inside) */
    float calib_gyro_tol_dps;      /* |gyro - window's first sample|, deg/s */
    float calib_accel_tol_g;       /* |accel - window's first sample| per axis, g */
    float calib_joint_tol_rad;     /* joint motion from the window's start, rad */
    /* joint hold while calibrating (both joints at their boot encoder position) */
    float hold_kp;                 /* N m/rad */
    float hold_kd;                 /* N m s/rad */
    float hold_ki;                 /* N m/(rad s) */
    /* differential-box accelerometer calibration from the unit's six-position procedure (on a
     * fixture, before flight; PARAM_SET ACC_OFF_* and ACC_SCL_*): specific force =
     * (reading - offset) / scale, per axis */
    float accel_off_x, accel_off_y, accel_off_z; /* zero-g offsets, m/s^2 */
    float accel_scl_x, accel_scl_y, accel_scl_z; /* sensitivity over nominal (1 = datasheet) */
    /* steering: enum rc_steer_mode as a float (0 yaw_rate, 1 lateral) */
    float steer_mode;
    float yaw_rate_max_rad_s;      /* yaw rate at MANUAL_CONTROL y = +-1000, rad/s */
    float yaw_curv_per_rad;        /* low-speed path curvature per rad of lateral lean, 1/m */
    float yaw_stiff_speed_mps;     /* speed at which the shell's spin halves that, m/s (plant) */
    float head_kp;                 /* yaw-rate command per rad of heading error, 1/s */
    float head_ki;                 /* lateral angle per rad s of heading error, rad/(rad s) */
    float head_i_max_rad;          /* heading integral's lateral contribution limit, rad */
    float yaw_rate_ki;             /* turning: integral gain on the yaw-rate error, 1/s */
    float yaw_tau_s;               /* the turn's expected lag, s (the integral's reference) */
    float slope_lean_ff;           /* joint lean to go straight per rad of static world lean */
    float yaw_min_speed_mps;       /* below |speed| this the heading loop lets go, m/s */
    float steer_lat_rate_max;      /* lateral reference slew limit, yaw_rate steering, rad/s */
    /* braking to a stop (failsafe, or a disarm while rolling: IEC 60204-1 stop category 1) */
    float brake_decel_mps2;        /* speed reference slew while braking, m/s^2 */
    float brake_jerk_tau_s;        /* its smoothing, s */
    float brake_current_a;         /* per-motor limit while braking, A (ESCON peak; its set
                                      value scale is the larger of this and current_limit_a) */
    float brake_peak_s;            /* longest time above current_limit_a, s (ESCON: 4 s) */
    float lat_kv;                  /* lateral lean per rad/s of shell roll rate, rad s (damps the
                                      ball's sideways rolling across a slope; yaw_rate steering) */
    float rest_lean_max_rad;       /* a stop disarms once still only if the pendulum's world lean
                                      (forward and lateral) is within this: level enough to rest
                                      with the motors off; on steeper ground it holds, armed in
                                      failsafe, until re-armed or killed, rad */
} rc_params;

/* The whole state of the core. Opaque to callers; sizeof is part of the ABI. */
typedef struct {
    rc_params p;
    /* mode logic */
    uint8_t mode;
    uint8_t command_status;
    uint8_t arm_latch;          /* arm must be released before a fresh arm edge counts */
    uint8_t have_command;
    uint8_t started;
    uint8_t pad[3];
    uint32_t last_command_us;
    uint32_t last_tick_us;
    float still_s;
    float cmd_speed_mps;
    float cmd_steer;            /* rc_command.steer in force (rad/s or rad by steer_mode) */
    /* calibration */
    uint32_t calib_n;
    float calib_sum_diff[3];
    float calib_sum_pend[3];
    float gyro_bias_diff[3];    /* rad/s */
    float gyro_bias_pend[3];    /* rad/s */
    float calib_sum_acc[3];     /* differential accelerometer sums, LSB (the tilt at rest) */
    float calib_elapsed_s;
    int16_t calib_ref_gyro[6];  /* window's first sample: box gyro, pendulum gyro, LSB */
    int16_t calib_ref_acc[3];   /* window's first box accelerometer sample, LSB */
    uint8_t calib_state;        /* enum rc_calib_state */
    uint8_t joints_started;     /* 1 once the encoders have a previous sample */
    float calib_ref_q[2];       /* joint angles at the window's start, rad (forward, lateral) */
    float hold_int[2];          /* joint-hold integrals, N m */
    float q_fwd;                /* forward joint angle from the encoders since boot, rad */
    /* estimator */
    float theta;                /* forward world angle, rad */
    float theta_rate;
    float lambda;               /* lateral world angle, rad */
    int32_t enc_prev[2];        /* encoder counts at the previous tick */
    float q_lat_prev;
    float q_fwd_rate, q_lat_rate, q_lat;
    float speed, accel;
    float roll_rate;
    float yaw_rate;             /* world yaw rate, rad/s */
    float heading;              /* integrated heading, rad (wrapped) */
    float acc_f[3];             /* low-passed specific force, differential IMU, m/s^2 */
    float up[3];                /* world up, unit vector in the differential-box frame */
    float pack_v, pack_a;
    uint8_t est_started;
    uint8_t pad2[3];
    /* references */
    float v_slew, v_ref, lat_ref;
    float a_ref;
    /* controllers */
    float speed_int;            /* rad */
    float lat_int;              /* rad s */
    float lat_rate_int;         /* N m */
    float forward_cmd;
    float heading_ref;          /* held heading, rad (wrapped) */
    float yaw_rate_ref;         /* yaw-rate reference after its slew, rad/s */
    float head_int;             /* heading integral's lateral contribution, rad */
    float peak_used_s;          /* time spent above current_limit_a, s (refills at rest) */
    /* pack protection */
    float low_v_s;              /* time the pack has read below pack_low_v, s */
    uint8_t low_voltage;        /* 1 once the low-voltage stop latched */
    uint8_t adc_seen;           /* 1 once a pack reading arrived */
    uint8_t pad3[2];
} rc_ctx;

/* Operator references and arm state, as the radio side (rover_link) hands them to the core. */
typedef struct {
    float speed_mps;    /* shell-centre speed reference along the heading, m/s */
    float steer;        /* steer_mode yaw_rate: yaw-rate reference, rad/s (+ = left);
                           steer_mode lateral: lateral joint angle reference, rad (+ = +y) */
    uint8_t arm;        /* 1 = armed requested, 0 = disarm: brake to still, then motors off */
    uint8_t kill;       /* with arm = 0: motors off at once (stop category 0) */
    uint8_t pad[2];
} rc_command;

/* Fill p with the tuned defaults. */
void rc_params_default(rc_params *p);

/* Reset ctx to boot state with params p (copied). Returns 0, or -1 when p is unusable. */
int rc_init(rc_ctx *ctx, const rc_params *p);

/* One control tick: raw samples in, current setpoints (and estimates) out. */
void rc_tick(rc_ctx *ctx, const rc_inputs *in, rc_outputs *out);

/* sizeof(rc_ctx), sizeof(rc_inputs), sizeof(rc_outputs), sizeof(rc_params): lets a loader
 * check its struct layouts against the library it opened. */
uint32_t rc_sizeof(int which);

/* Full scale of rc_command.steer (MANUAL_CONTROL y = +-1000) under p's steer_mode: the
 * yaw-rate limit, rad/s, or the lateral angle limit, rad. */
float rc_steer_full_scale(const rc_params *p);

/* The ESCON set-value full scale p asks for, A: the larger of the continuous and the braking
 * limit (the drive's analog/PWM scaling is set to it in ESCON Studio). */
float rc_escon_full_scale(const rc_params *p);

/* RC_ABI_VERSION of the build: bumped whenever a struct above changes shape. */
uint32_t rc_abi_version(void);

#ifdef __cplusplus
}
#endif

#endif /* ROVER_CORE_H */
