/* HIL over CAN: frame pack/unpack, the sample-set assembler and slcan lines (see
 * include/rover_hil_can.h). Pure: no I/O, no clock, no globals. */
#include <math.h>
#include <string.h>

#include "rover_hil_can.h"

static void put_u16(uint8_t *p, uint16_t v) {
    p[0] = (uint8_t)(v & 0xFFu);
    p[1] = (uint8_t)(v >> 8);
}

static void put_u32(uint8_t *p, uint32_t v) {
    for (int k = 0; k < 4; ++k) p[k] = (uint8_t)(v >> (8 * k));
}

static uint16_t get_u16(const uint8_t *p) { return (uint16_t)(p[0] | (uint16_t)p[1] << 8); }

static uint32_t get_u32(const uint8_t *p) {
    return (uint32_t)p[0] | (uint32_t)p[1] << 8 | (uint32_t)p[2] << 16 | (uint32_t)p[3] << 24;
}

static void frame_clear(hil_frame *f, uint16_t id) {
    memset(f, 0, sizeof *f);
    f->id = id;
    f->dlc = 8;
}

static uint16_t sat16(uint32_t v) { return v > 0xFFFFu ? 0xFFFFu : (uint16_t)v; }
static uint8_t sat8(uint32_t v) { return v > 0xFFu ? 0xFFu : (uint8_t)v; }

void hil_pack_sample(const rc_inputs *in, uint8_t seq, hil_frame out[HIL_SAMPLE_FRAMES]) {
    const int16_t *imu[4] = {in->gyro_pend, in->accel_pend, in->gyro_diff, in->accel_diff};
    for (unsigned k = 0; k < 4; ++k) {
        frame_clear(&out[k], (uint16_t)(HIL_ID_PEND_GYRO + k));
        for (int ax = 0; ax < 3; ++ax) put_u16(&out[k].data[2 * ax], (uint16_t)imu[k][ax]);
    }
    const uint16_t adc[2] = {in->adc_pack_v, in->adc_pack_i};
    for (unsigned m = 0; m < 2; ++m) {
        hil_frame *f = &out[4 + m];
        frame_clear(f, (uint16_t)(HIL_ID_MOTOR1 + m));
        put_u32(f->data, (uint32_t)in->encoder[m]);
        put_u16(&f->data[4], adc[m]);
        f->data[7] = in->adc_fresh ? 1u : 0u;
    }
    frame_clear(&out[6], HIL_ID_TICK);
    put_u32(out[6].data, in->t_us);
    out[6].data[7] = HIL_CAN_VERSION;
    for (unsigned k = 0; k < HIL_SAMPLE_FRAMES; ++k) out[k].data[HIL_SEQ_BYTE] = seq;
}

static int16_t amps_to_ma(float a) {
    if (!isfinite(a)) return 0;
    const float ma = roundf(a * 1000.0f);
    return ma > 32767.0f ? 32767 : (ma < -32768.0f ? -32768 : (int16_t)ma);
}

void hil_pack_setpoint(float current1_a, float current2_a, uint8_t seq, uint8_t mode,
                       uint8_t flags, hil_frame *out) {
    frame_clear(out, HIL_ID_SETPOINT);
    put_u16(out->data, (uint16_t)amps_to_ma(current1_a));
    put_u16(&out->data[2], (uint16_t)amps_to_ma(current2_a));
    out->data[4] = seq;
    out->data[5] = mode;
    out->data[6] = flags;
}

int hil_unpack_setpoint(const hil_frame *f, hil_setpoint *sp) {
    if (f->id != HIL_ID_SETPOINT || f->dlc != 8) return -1;
    sp->current_a[0] = (float)(int16_t)get_u16(f->data) * 1e-3f;
    sp->current_a[1] = (float)(int16_t)get_u16(&f->data[2]) * 1e-3f;
    sp->seq = f->data[4];
    sp->mode = f->data[5];
    sp->flags = f->data[6];
    return 0;
}

void hil_pack_status(const hil_counters *c, uint8_t mode, uint8_t flags, hil_frame out[2]) {
    frame_clear(&out[0], HIL_ID_STATUS_A);
    put_u16(out[0].data, sat16(c->ticks_missed));
    put_u16(&out[0].data[2], sat16(c->frames_late));
    put_u16(&out[0].data[4], sat16(c->frames_lost));
    out[0].data[6] = sat8(c->plant_lost_events);
    out[0].data[7] = sat8(c->overruns);
    frame_clear(&out[1], HIL_ID_STATUS_B);
    put_u32(out[1].data, c->sets_ok);
    put_u16(&out[1].data[4], sat16(c->frames_bad));
    out[1].data[6] = mode;
    out[1].data[7] = flags;
}

/* ---- assembler ------------------------------------------------------------------------- */

#define ALL_FRAMES ((uint8_t)((1u << HIL_SAMPLE_FRAMES) - 1u))

static unsigned popcount8(uint8_t m) {
    unsigned n = 0;
    for (; m; m &= (uint8_t)(m - 1u)) ++n;
    return n;
}

void hil_asm_reset(hil_assembler *a) { memset(a, 0, sizeof *a); }

static void store(rc_inputs *in, const hil_frame *f, unsigned k) {
    const uint8_t *d = f->data;
    if (k < 4) {
        int16_t *dst[4] = {in->gyro_pend, in->accel_pend, in->gyro_diff, in->accel_diff};
        for (int ax = 0; ax < 3; ++ax) dst[k][ax] = (int16_t)get_u16(&d[2 * ax]);
    } else if (k < 6) {
        in->encoder[k - 4] = (int32_t)get_u32(d);
        if (k == 4) {
            in->adc_pack_v = get_u16(&d[4]);
        } else {
            in->adc_pack_i = get_u16(&d[4]);
        }
        in->adc_fresh = (uint8_t)(d[7] & 1u);
    } else {
        in->t_us = get_u32(d);
    }
}

int hil_asm_push(hil_assembler *a, const hil_frame *f, rc_inputs *complete, hil_counters *c) {
    if (f->id < HIL_ID_PEND_GYRO || f->id > HIL_ID_TICK || f->dlc != 8 ||
        (f->id == HIL_ID_TICK && f->data[7] != HIL_CAN_VERSION)) {
        c->frames_bad++;
        return 0;
    }
    const unsigned k = (unsigned)(f->id - HIL_ID_PEND_GYRO);
    const uint8_t seq = f->data[HIL_SEQ_BYTE];
    if (!a->active) {
        memset(&a->pending, 0, sizeof a->pending);
        a->active = 1;
        a->seq = seq;
        a->mask = 0;
        a->done = 0;
    }
    const uint8_t d = (uint8_t)(seq - a->seq);
    if (d >= 128u || (d == 0 && (a->done || (a->mask >> k & 1u)))) {
        c->frames_late++; /* an older set's frame, or a repeat: the tick it belonged to is gone */
        return 0;
    }
    if (d > 0) {
        if (!a->done) {
            c->ticks_missed++;
            c->frames_lost += HIL_SAMPLE_FRAMES - popcount8(a->mask);
        }
        c->ticks_missed += d - 1u;
        c->frames_lost += (d - 1u) * HIL_SAMPLE_FRAMES;
        memset(&a->pending, 0, sizeof a->pending);
        a->seq = seq;
        a->mask = 0;
        a->done = 0;
    }
    store(&a->pending, f, k);
    a->mask |= (uint8_t)(1u << k);
    if (a->mask != ALL_FRAMES) return 0;
    a->done = 1;
    c->sets_ok++;
    *complete = a->pending;
    return 1;
}

/* ---- slcan ----------------------------------------------------------------------------- */

static const char HEX[] = "0123456789ABCDEF";

int hil_slcan_format(const hil_frame *f, char *buf) {
    const uint8_t dlc = f->dlc > 8 ? 8 : f->dlc;
    int n = 0;
    buf[n++] = 't';
    buf[n++] = HEX[(f->id >> 8) & 0x7u];
    buf[n++] = HEX[(f->id >> 4) & 0xFu];
    buf[n++] = HEX[f->id & 0xFu];
    buf[n++] = (char)('0' + dlc);
    for (unsigned k = 0; k < dlc; ++k) {
        buf[n++] = HEX[f->data[k] >> 4];
        buf[n++] = HEX[f->data[k] & 0xFu];
    }
    buf[n++] = '\r';
    return n;
}

static int hexval(char ch) {
    if (ch >= '0' && ch <= '9') return ch - '0';
    if (ch >= 'A' && ch <= 'F') return ch - 'A' + 10;
    if (ch >= 'a' && ch <= 'f') return ch - 'a' + 10;
    return -1;
}

int hil_slcan_parse(const char *line, int len, hil_frame *f) {
    if (len <= 0 || line[0] != 't') return 0; /* adapter command (or an empty keep-alive) */
    if (len < 5) return -1;
    int id = 0;
    for (int k = 1; k <= 3; ++k) {
        const int h = hexval(line[k]);
        if (h < 0) return -1;
        id = id << 4 | h;
    }
    const int dlc = line[4] - '0';
    if (id > 0x7FF || dlc < 0 || dlc > 8 || len != 5 + 2 * dlc) return -1;
    hil_frame g;
    memset(&g, 0, sizeof g);
    g.id = (uint16_t)id;
    g.dlc = (uint8_t)dlc;
    for (int k = 0; k < dlc; ++k) {
        const int hi = hexval(line[5 + 2 * k]), lo = hexval(line[6 + 2 * k]);
        if (hi < 0 || lo < 0) return -1;
        g.data[k] = (uint8_t)(hi << 4 | lo);
    }
    *f = g;
    return 1;
}
