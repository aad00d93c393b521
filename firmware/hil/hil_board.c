/* The HIL board: the core and its MAVLink side fed from CAN frames (include/rover_hil_can.h).
 * Pure: the platform passes every received frame and its clock in, and sends what poll
 * returns. Two clocks: the board's own (now_us: timeouts, status cadence) and the plant's
 * sample time (t_us of the TICK frame), which is the core's and the link's clock, so the
 * core's dt and command ages are the plant's. */
#include <string.h>

#include "rover_hil_can.h"

#define STATUS_PERIOD_US 100000u

static void enqueue(hil_board *b, const hil_frame *f) {
    if (b->q_len >= HIL_TX_QUEUE) {
        b->count.tx_dropped++;
        return;
    }
    b->queue[(b->q_head + b->q_len) % HIL_TX_QUEUE] = *f;
    b->q_len++;
}

int hil_board_init(hil_board *b, const rc_params *p, uint8_t system_id, uint8_t component_id,
                   uint32_t plant_timeout_us, uint32_t now_us) {
    memset(b, 0, sizeof *b);
    if (rc_init(&b->core, p) != 0) return -1;
    b->tick_us = (uint32_t)(p->tick_s * 1e6f + 0.5f);
    if (plant_timeout_us < b->tick_us) return -1;
    rc_link_init(&b->link, system_id, component_id);
    hil_asm_reset(&b->asm_);
    b->plant_timeout_us = plant_timeout_us;
    b->next_status_us = now_us + STATUS_PERIOD_US;
    return 0;
}

static void run_tick(hil_board *b, uint32_t now_us) {
    b->plant_lost = 0; /* the core stays disarmed (latched) until a fresh arm command */
    b->have_set = 1;
    b->last_set_us = now_us;
    b->last_seq = b->asm_.seq;
    b->core_now_us = b->in.t_us;
    rc_tick(&b->core, &b->in, &b->out);
    b->sp_flags = b->out.saturated ? HIL_SP_SATURATED : 0u;
    hil_frame f;
    hil_pack_setpoint(b->out.current_a[0], b->out.current_a[1], b->last_seq, b->out.mode,
                      b->sp_flags, &f);
    enqueue(b, &f);
    const uint16_t n = rc_link_tx(&b->link, &b->core, &b->in, &b->out, b->link_buf,
                                  HIL_LINK_TX_CAP, b->core_now_us);
    for (uint16_t k = 0; k < n; k = (uint16_t)(k + 8u)) {
        memset(&f, 0, sizeof f);
        f.id = HIL_ID_MAVLINK_DOWN;
        const unsigned left = (unsigned)n - (unsigned)k;
        f.dlc = (uint8_t)(left < 8u ? left : 8u);
        memcpy(f.data, &b->link_buf[k], f.dlc);
        enqueue(b, &f);
    }
}

int hil_board_rx(hil_board *b, const hil_frame *f, uint32_t now_us) {
    b->count.frames_rx++;
    if (f->id >= HIL_ID_PEND_GYRO && f->id <= HIL_ID_TICK) {
        if (!hil_asm_push(&b->asm_, f, &b->in, &b->count)) return 0;
        run_tick(b, now_us);
        return 1;
    }
    if (f->id == HIL_ID_MAVLINK_UP && f->dlc >= 1u && f->dlc <= 8u) {
        rc_link_rx(&b->link, &b->core, f->data, f->dlc, b->core_now_us);
        return 0;
    }
    b->count.frames_bad++;
    return 0;
}

static void plant_lost(hil_board *b, uint32_t now_us) {
    b->plant_lost = 1;
    b->count.plant_lost_events++;
    /* No sensors, so no braking: motors off at once, and the core disarmed with its arm latch
     * set, as its own failsafe leaves it, so only a fresh arm command re-arms it. */
    if (b->core.mode == RC_MODE_ARMED || b->core.mode == RC_MODE_FAILSAFE) {
        b->core.mode = RC_MODE_DISARMED;
        b->core.arm_latch = 1;
    }
    b->out.current_a[0] = b->out.current_a[1] = 0.0f;
    b->out.saturated = 0;
    b->out.mode = b->core.mode;
    b->sp_flags = HIL_SP_PLANT_LOST;
    hil_asm_reset(&b->asm_); /* the seq of whatever comes back cannot be judged against ours */
    b->next_lost_sp_us = now_us;
}

uint16_t hil_board_poll(hil_board *b, uint32_t now_us, hil_frame *out, uint16_t cap) {
    if (b->have_set && !b->plant_lost && (uint32_t)(now_us - b->last_set_us) > b->plant_timeout_us)
        plant_lost(b, now_us);
    hil_frame f;
    if (b->plant_lost && (int32_t)(now_us - b->next_lost_sp_us) >= 0) {
        hil_pack_setpoint(0.0f, 0.0f, b->last_seq, b->core.mode, HIL_SP_PLANT_LOST, &f);
        enqueue(b, &f);
        b->next_lost_sp_us += b->tick_us;
        if ((int32_t)(now_us - b->next_lost_sp_us) >= 0) b->next_lost_sp_us = now_us + b->tick_us;
    }
    if ((int32_t)(now_us - b->next_status_us) >= 0) {
        hil_frame st[2];
        hil_pack_status(&b->count, b->core.mode, b->sp_flags, st);
        enqueue(b, &st[0]);
        enqueue(b, &st[1]);
        b->next_status_us += STATUS_PERIOD_US;
        if ((int32_t)(now_us - b->next_status_us) >= 0) b->next_status_us = now_us + STATUS_PERIOD_US;
    }
    uint16_t n = 0;
    while (n < cap && b->q_len > 0) {
        out[n++] = b->queue[b->q_head];
        b->q_head = (uint16_t)((b->q_head + 1u) % HIL_TX_QUEUE);
        b->q_len--;
    }
    return n;
}
