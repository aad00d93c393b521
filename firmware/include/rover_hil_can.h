/*
 * rover_hil_can: hardware in the loop over CAN. The plant (the MuJoCo twin) sends the virtual
 * sensors' raw samples to the controller board; the board sends its motor current setpoints
 * back. The board's HIL HAL (firmware/hil/) builds rc_inputs from one tick's frames instead of
 * reading the real drivers, runs rc_tick, and answers with a setpoint frame.
 *
 * Frame set: CAN 2.0A (11-bit IDs), every frame 8 data bytes except the MAVLink tunnel (DLC
 * 1..8). Multi-byte fields are little-endian (the ATmega2560's and the host's own order).
 * Lower ID = higher priority: setpoints, then sensor samples, then diagnostics, then MAVLink.
 *
 *  ID     dir            rate          payload
 *  0x010  board->plant   every tick    SETPOINT: i1 int16 mA, i2 int16 mA, seq answered u8,
 *                                      rc_mode u8, flags u8 (HIL_SP_*), 0
 *  0x101  plant->board   100 Hz        PEND_GYRO: x, y, z int16 raw LSB, seq u8, 0
 *  0x102  plant->board   100 Hz        PEND_ACCEL  (as PEND_GYRO)
 *  0x103  plant->board   100 Hz        DIFF_GYRO   (as PEND_GYRO)
 *  0x104  plant->board   100 Hz        DIFF_ACCEL  (as PEND_GYRO)
 *  0x105  plant->board   100 Hz        MOTOR1: encoder1 int32 counts, adc_pack_v u16 code, seq,
 *                                      flags (bit 0: ADC converted this tick)
 *  0x106  plant->board   100 Hz        MOTOR2: encoder2 int32 counts, adc_pack_i u16 code, seq,
 *                                      flags (as MOTOR1)
 *  0x107  plant->board   100 Hz        TICK: t_us u32 (sample time, us), 0, 0, seq,
 *                                      HIL_CAN_VERSION
 *  0x200  board->plant   10 Hz         STATUS_A: ticks_missed u16, frames_late u16,
 *                                      frames_lost u16, plant_lost_events u8, overruns u8
 *  0x201  board->plant   10 Hz         STATUS_B: sets_ok u32, frames_bad u16, rc_mode u8,
 *                                      flags u8 (HIL_SP_*)
 *  0x300  ground->board  as needed     MAVLINK_UP: 1..8 bytes of the MAVLink byte stream
 *  0x301  board->ground  as needed     MAVLINK_DOWN: 1..8 bytes of the MAVLink byte stream
 *
 * Byte 6 of every sample frame is the tick's sequence number (mod 256): the seven frames of one
 * sample carry the same seq, consecutive samples consecutive seqs; the plant sends them in ID
 * order, TICK last. Reserved bytes are 0. Counters in the status frames saturate at their
 * field's maximum.
 *
 * Lost and late frames (the assembler, hil_asm_push): a frame of the current sample set is
 * stored; once all seven are in, the set is complete and the board ticks on it. A frame of a
 * newer seq abandons an incomplete set (ticks_missed + 1, its absent frames counted lost) and
 * counts every wholly skipped seq as missed too; a frame of an older seq, or a repeat of a
 * frame already in, is late and dropped. The core never runs on a partial or stale set: a
 * missed tick leaves the last setpoint applied (the driver holds it) until the next complete
 * set, and once no complete set has arrived for plant_timeout_us the plant is lost
 * (hil_board_poll): setpoints zero, the core disarmed with its arm latch set (a fresh arm
 * command is needed after the plant returns; the MANUAL_CONTROL stream alone does not re-arm),
 * SETPOINT frames with HIL_SP_PLANT_LOST every tick while it lasts.
 */
#ifndef ROVER_HIL_CAN_H
#define ROVER_HIL_CAN_H

#include <stdint.h>

#include "rover_core.h"
#include "rover_link.h"

#ifdef __cplusplus
extern "C" {
#endif

#define HIL_CAN_VERSION 1u

#define HIL_ID_SETPOINT 0x010u
#define HIL_ID_PEND_GYRO 0x101u
#define HIL_ID_PEND_ACCEL 0x102u
#define HIL_ID_DIFF_GYRO 0x103u
#define HIL_ID_DIFF_ACCEL 0x104u
#define HIL_ID_MOTOR1 0x105u
#define HIL_ID_MOTOR2 0x106u
#define HIL_ID_TICK 0x107u
#define HIL_ID_STATUS_A 0x200u
#define HIL_ID_STATUS_B 0x201u
#define HIL_ID_MAVLINK_UP 0x300u
#define HIL_ID_MAVLINK_DOWN 0x301u

#define HIL_SAMPLE_FRAMES 7u  /* frames per sample set, HIL_ID_PEND_GYRO .. HIL_ID_TICK */
#define HIL_SEQ_BYTE 6u       /* payload byte holding the seq in every sample frame */

/* SETPOINT / STATUS_B flags */
#define HIL_SP_PLANT_LOST 0x01u /* no complete sample set for plant_timeout_us: motors off */
#define HIL_SP_SATURATED 0x02u  /* the current limit clipped this tick's demand */

/* One classic CAN frame: 11-bit id, dlc 0..8. */
typedef struct {
    uint16_t id;
    uint8_t dlc;
    uint8_t data[8];
} hil_frame;

/* ---- pack / unpack (pure) ------------------------------------------------------------- */

/* The seven sample frames of one tick (in ID order) from rc_inputs and its seq. */
void hil_pack_sample(const rc_inputs *in, uint8_t seq, hil_frame out[HIL_SAMPLE_FRAMES]);

/* SETPOINT from two currents (A, rounded to mA and clamped to int16), the seq it answers, the
 * core's mode and HIL_SP_* flags. */
void hil_pack_setpoint(float current1_a, float current2_a, uint8_t seq, uint8_t mode,
                       uint8_t flags, hil_frame *out);

/* Decoded SETPOINT; returns 0, or -1 when f is not a well-formed SETPOINT. */
typedef struct {
    float current_a[2]; /* A */
    uint8_t seq, mode, flags;
} hil_setpoint;
int hil_unpack_setpoint(const hil_frame *f, hil_setpoint *sp);

/* The board's counters (the status frames carry them, saturated to their field widths). */
typedef struct {
    uint32_t frames_rx;         /* frames received, any id */
    uint32_t frames_bad;        /* unknown id, wrong dlc, or a TICK of another version */
    uint32_t frames_late;       /* sample frames of an older seq, or repeats: dropped */
    uint32_t frames_lost;       /* sample frames that never arrived before their set closed */
    uint32_t sets_ok;           /* complete sample sets (= core ticks) */
    uint32_t ticks_missed;      /* sample sets abandoned incomplete or skipped entirely */
    uint32_t plant_lost_events; /* times the plant timed out */
    uint32_t overruns;          /* ticks whose processing took longer than the tick period */
    uint32_t tx_dropped;        /* outgoing frames that found the queue full */
} hil_counters;

void hil_pack_status(const hil_counters *c, uint8_t mode, uint8_t flags, hil_frame out[2]);

/* ---- sample-set assembler (pure) -------------------------------------------------------- */

typedef struct {
    rc_inputs pending; /* the set being assembled */
    uint8_t seq;       /* its seq */
    uint8_t mask;      /* bit k: frame HIL_ID_PEND_GYRO + k is in */
    uint8_t active;    /* 0: no set yet (after reset): any seq starts one */
    uint8_t done;      /* the set is complete and was handed out */
} hil_assembler;

void hil_asm_reset(hil_assembler *a);

/* Feed one sample frame (HIL_ID_PEND_GYRO..HIL_ID_TICK). Returns 1 and fills *complete when
 * it completed a set; 0 otherwise. Counts late, lost, missed and bad frames into c. */
int hil_asm_push(hil_assembler *a, const hil_frame *f, rc_inputs *complete, hil_counters *c);

/* ---- the board: core + link + assembler + timers, no I/O -------------------------------- */

#define HIL_TX_QUEUE 96u
#define HIL_LINK_TX_CAP 512u

typedef struct {
    rc_ctx core;
    rc_link link;
    hil_assembler asm_;
    hil_counters count;
    rc_inputs in;
    rc_outputs out;
    uint32_t tick_us;           /* control period, us */
    uint32_t plant_timeout_us;  /* no complete set for this long: plant lost */
    uint32_t last_set_us;       /* board clock of the last complete set */
    uint32_t core_now_us;       /* plant time of the last complete set (the core's clock) */
    uint32_t next_status_us;    /* board clock */
    uint32_t next_lost_sp_us;   /* board clock */
    uint8_t have_set;           /* a complete set has arrived since boot */
    uint8_t plant_lost;
    uint8_t last_seq;
    uint8_t sp_flags;
    uint16_t q_head, q_len;
    hil_frame queue[HIL_TX_QUEUE];
    uint8_t link_buf[HIL_LINK_TX_CAP];
} hil_board;

/* Boot the board: core with params p, MAVLink ids, plant timeout (us) and board clock now_us.
 * Returns 0, or -1 when the core refused p or plant_timeout_us < one tick. */
int hil_board_init(hil_board *b, const rc_params *p, uint8_t system_id, uint8_t component_id,
                   uint32_t plant_timeout_us, uint32_t now_us);

/* A frame received at board clock now_us. A completed sample set runs one core tick and queues
 * the SETPOINT and the MAVLink telemetry due; MAVLINK_UP bytes go to the core's radio side.
 * Returns 1 when a tick ran. */
int hil_board_rx(hil_board *b, const hil_frame *f, uint32_t now_us);

/* Timers at board clock now_us (plant timeout, status frames, zero setpoints while the plant is
 * lost), then up to cap queued frames into out (oldest first); returns how many. */
uint16_t hil_board_poll(hil_board *b, uint32_t now_us, hil_frame *out, uint16_t cap);

/* ---- slcan (Lawicel) serial CAN lines, the host adapter (pure) --------------------------- */

/* Writes "tIIIL<hex>\r" for f into buf (at least 22 bytes); returns its length. */
int hil_slcan_format(const hil_frame *f, char *buf);

/* Parses one line (without its '\r'). Returns 1 with *f filled for a standard data frame
 * ('t'), 0 for an adapter command ('O', 'C', 'S6', 'V', ...; *f untouched), -1 for a malformed
 * frame line. */
int hil_slcan_parse(const char *line, int len, hil_frame *f);

#ifdef __cplusplus
}
#endif

#endif /* ROVER_HIL_CAN_H */
