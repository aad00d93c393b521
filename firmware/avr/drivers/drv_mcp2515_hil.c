/* The MCP2515 for the HIL frame set (drv_mcp2515_hil.h has the filters). */
#include "drv_mcp2515_hil.h"

#include <string.h>

void mcp2515_hil_config(mcp2515_config *c) {
    memset(c, 0, sizeof *c);
    c->cnf1 = MCP2515_CNF1_500K_8MHZ;
    c->cnf2 = MCP2515_CNF2_500K_8MHZ;
    c->cnf3 = MCP2515_CNF3_500K_8MHZ;
    c->rollover = 1u;
    c->mask[0] = 0x7F9u; /* bits 1 and 2 free: with 0x101, the odd sample ids */
    c->filter[0] = HIL_ID_PEND_GYRO;
    c->filter[1] = HIL_ID_PEND_GYRO;
    c->mask[1] = 0x7FFu;
    c->filter[2] = HIL_ID_PEND_ACCEL;
    c->filter[3] = HIL_ID_DIFF_ACCEL;
    c->filter[4] = HIL_ID_MOTOR2;
    c->filter[5] = HIL_ID_MAVLINK_UP;
    c->caninte = MCP2515_INT_RX0 | MCP2515_INT_RX1;
}

static int is_sample(const mcp2515_frame *f) {
    return f->id >= HIL_ID_PEND_GYRO && f->id <= HIL_ID_TICK && f->dlc == 8u;
}

void mcp2515_hil_order(mcp2515_frame f[2], uint8_t n) {
    if (n < 2u || !is_sample(&f[0]) || !is_sample(&f[1])) return;
    const uint8_t d = (uint8_t)(f[1].data[HIL_SEQ_BYTE] - f[0].data[HIL_SEQ_BYTE]);
    /* d in 128..255: f[1]'s seq is the older one (mod 256) */
    if (d >= 128u || (d == 0u && f[1].id < f[0].id)) {
        const mcp2515_frame t = f[0];
        f[0] = f[1];
        f[1] = t;
    }
}

void mcp2515_hil_to_frame(const mcp2515_frame *in, hil_frame *out) {
    out->id = in->id;
    out->dlc = in->dlc;
    memcpy(out->data, in->data, sizeof out->data);
}

void mcp2515_hil_from_frame(const hil_frame *in, mcp2515_frame *out) {
    out->id = in->id;
    out->dlc = in->dlc;
    memcpy(out->data, in->data, sizeof out->data);
}
