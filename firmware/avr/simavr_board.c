/* The board around the AVR in simavr_pty (avr/simavr_pty.c): a rover at rest, level, on a
 * charged pack. Two MPU-6050s on the TWI bus (0x68 pendulum, 0x69 differential box), the pack on
 * ADC0/ADC1, two LS7366R encoder counters at rest on the SPI (SS/ on PL3 = pin 46 and PL4 =
 * pin 45). The header comment of simavr_pty.c has what each answers and the two simavr 1.6 TWI
 * bugs corrected here. */
#define _GNU_SOURCE
#include <stdint.h>
#include <stdio.h>
#include <string.h>

#include <avr_adc.h>
#include <avr_ioport.h>
#include <avr_spi.h>
#include <avr_twi.h>
#include <sim_avr.h>
#include <sim_io.h>
#include <sim_irq.h>

#include "simavr_board.h"

sim_board board;

/* ---- the board around the AVR: a rover at rest, level, on a charged pack -------------------- */

#define MPU_WHO_AM_I 0x75u
#define MPU_PWR_MGMT_1 0x6Bu
#define MPU_ACCEL_XOUT_H 0x3Bu
#define MPU_RESET 0x80u
#define PACK_V_MV 3509u /* ADC0: a 28.07 V pack through the 1:8 divider */
#define PACK_I_MV 2553u /* ADC1: ACS712-30A at 0.8 A (2.5 V + 66 mV/A) */


static const int16_t MPU_REST[2][7] = {
    {95, -40, 8150, 0, -21, 14, 6},  /* accel x y z, temp, gyro x y z */
    {-60, 25, 8230, 0, 12, -33, 9},
};

static void mpu_reset(mpu6050_part *m, int which) {
    memset(m->reg, 0, sizeof m->reg);
    m->reg[MPU_WHO_AM_I] = 0x68u;
    m->reg[MPU_PWR_MGMT_1] = 0x40u; /* SLEEP after power-up */
    for (int k = 0; k < 7; ++k) {
        const uint16_t v = (uint16_t)MPU_REST[which][k];
        m->reg[MPU_ACCEL_XOUT_H + 2 * k] = (uint8_t)(v >> 8);
        m->reg[MPU_ACCEL_XOUT_H + 2 * k + 1] = (uint8_t)v;
    }
}

#define TWSR_ADDR 0xB9u
#define TWCR_ADDR 0xBCu

/* The TWI master's bus conditions (simavr's avr_twi: a START carries the address byte; a
 * slave answers at once with an ACK, or with the byte a READ asks for). */
static void twi_hook(struct avr_irq_t *irq, uint32_t value, void *param) {
    (void)irq;
    (void)param;
    avr_twi_msg_irq_t v;
    v.u.v = value;
    board.twi_msgs++;
    /* simavr 1.6 leaves TWINT set when polled firmware writes it to start the next step
     * (only an enabled TWI interrupt clears it); the master sends a bus message exactly then */
    if (v.u.twi.msg & (TWI_COND_START | TWI_COND_WRITE | TWI_COND_READ)) {
        board.avr->data[TWCR_ADDR] &= (uint8_t)~0x80u;
    }
    if (v.u.twi.msg & TWI_COND_STOP) board.selected = NULL;
    if (v.u.twi.msg & TWI_COND_START) {
        board.sla_w_sent = !(v.u.twi.addr & 1u);
        board.selected = NULL;
        for (int i = 0; i < 2; ++i) {
            if (board.mpu[i].addr7 == (v.u.twi.addr >> 1)) board.selected = &board.mpu[i];
        }
        if (board.selected) {
            board.selected->wrote_ptr = 0;
            avr_raise_irq(board.twi_in, avr_twi_irq_msg(TWI_COND_ACK, v.u.twi.addr, 1));
        }
    }
    mpu6050_part *m = board.selected;
    if (!m) return;
    if (v.u.twi.msg & TWI_COND_WRITE) {
        avr_raise_irq(board.twi_in, avr_twi_irq_msg(TWI_COND_ACK, v.u.twi.addr, 1));
        if (!m->wrote_ptr) {
            m->ptr = v.u.twi.data & 0x7Fu;
            m->wrote_ptr = 1;
        } else {
            if (m->ptr == MPU_PWR_MGMT_1 && (v.u.twi.data & MPU_RESET)) {
                mpu_reset(m, m == &board.mpu[0] ? 0 : 1);
            } else if (m->ptr != MPU_WHO_AM_I && (m->ptr < MPU_ACCEL_XOUT_H || m->ptr >= 0x49u)) {
                m->reg[m->ptr] = v.u.twi.data; /* the data registers are the sensor's own */
            }
            m->ptr = (uint8_t)((m->ptr + 1u) & 0x7Fu);
        }
    }
    if (v.u.twi.msg & TWI_COND_READ) {
        avr_raise_irq(board.twi_in, avr_twi_irq_msg(TWI_COND_READ, v.u.twi.addr, m->reg[m->ptr]));
        m->ptr = (uint8_t)((m->ptr + 1u) & 0x7Fu);
    }
}

/* simavr 1.6 reports SLA+W as a data byte (0x28/0x30 instead of 0x18/0x20, fixed upstream
 * later): put the datasheet's status into TWSR before the firmware sees it. */
static void twi_status_hook(struct avr_irq_t *irq, uint32_t value, void *param) {
    (void)irq;
    (void)param;
    if (board.sla_w_sent && (value == 0x28u || value == 0x30u)) {
        const uint8_t fixed = value == 0x28u ? 0x18u : 0x20u;
        board.avr->data[TWSR_ADDR] = (uint8_t)((board.avr->data[TWSR_ADDR] & 0x07u) | fixed);
    }
    board.sla_w_sent = 0;
}

/* The LS7366R counters (datasheet IR byte: B7:B6 CLR/RD/WR/LOAD, B5:B3 the register). simavr
 * 1.6 completes every SPI byte 100 us after the SPDR write whatever the clock divider (the
 * counters' 12 bytes a tick would take 1.2 ms instead of 48 us, and starve the polled UART):
 * the harness wraps the SPI's SPDR write, disarms that completion and completes the byte itself
 * after 8 SCK periods of the divider in SPCR/SPSR, through the SPI's input IRQ, which puts MISO
 * into SPDR and sets SPIF. Nothing selected: MISO reads 0, as simavr leaves it. */
#define SPCR_ADDR 0x4Cu
#define SPSR_ADDR 0x4Du
#define SPDR_ADDR 0x4Eu

static void ls_cs_hook(struct avr_irq_t *irq, uint32_t value, void *param) {
    (void)irq;
    const int i = (int)(intptr_t)param;
    board.ls[i].selected = value == 0u;
    board.ls[i].idx = 0;
}

static avr_cycle_count_t spi_done(struct avr_t *avr, avr_cycle_count_t when, void *param) {
    (void)avr;
    (void)when;
    (void)param;
    avr_raise_irq(board.spi_in, board.spi_miso);
    return 0;
}

static uint8_t ls_byte(int i, uint8_t mosi, avr_cycle_count_t done) {
    const int k = board.ls[i].idx++ - 1; /* data byte index, -1 for the instruction */
    if (k < 0) {
        board.ls[i].ir = mosi;
        if (mosi == 0xE8u) { /* LOAD OTR */
            board.ls[i].otr = board.ls[i].cntr;
            board.ls[i].loads++;
            board.ls[i].load_cycle = done;
            if (i == 1 && board.ls[0].loads == board.ls[1].loads) {
                const uint64_t d = done - board.ls[0].load_cycle;
                if (d > board.ls_skew_max) board.ls_skew_max = d;
                board.ls_skew_sum += d;
                board.ls_skew_n++;
            }
        }
        if (mosi == 0x20u) board.ls[i].cntr = 0; /* CLR CNTR */
        return 0;
    }
    if (board.ls[i].ir == 0x88u && k == 0) board.ls[i].mdr0 = mosi; /* WR MDR0 */
    if (board.ls[i].ir == 0x90u && k == 0) board.ls[i].mdr1 = mosi; /* WR MDR1 */
    if (board.ls[i].ir == 0x48u && k == 0) return board.ls[i].mdr0;
    if (board.ls[i].ir == 0x50u && k == 0) return board.ls[i].mdr1;
    if (board.ls[i].ir == 0x68u && k < 4) return (uint8_t)(board.ls[i].otr >> (24 - 8 * k)); /* MSB 1st */
    return 0;
}

static avr_io_write_t spi_write_simavr; /* the SPI module's own SPDR write */

static void spdr_write(struct avr_t *avr, avr_io_addr_t addr, uint8_t v, void *param) {
    spi_write_simavr(avr, addr, v, param); /* SPIF cleared, SPDR kept, its 100 us armed */
    for (avr_cycle_timer_slot_p t = avr->cycle_timers.timer; t; t = t->next) {
        if (t->param == param) { /* disarm it: the completion is ours */
            avr_cycle_timer_cancel(avr, t->timer, param);
            break;
        }
    }
    static const uint8_t div[4] = {4, 16, 64, 128}; /* SPR1:0; SPI2X halves it */
    const uint8_t *d = avr->data;
    if (!(d[SPCR_ADDR] & 0x40u)) return; /* SPE off */
    const avr_cycle_count_t cycles =
        8u * (avr_cycle_count_t)(div[d[SPCR_ADDR] & 3u] >> (d[SPSR_ADDR] & 1u));
    board.spi_miso = 0;
    for (int i = 0; i < 2; ++i) {
        if (board.ls[i].selected) board.spi_miso = ls_byte(i, v, avr->cycle + cycles);
    }
    avr_cycle_timer_register(avr, cycles, spi_done, NULL);
}

void board_attach(avr_t *avr) {
    board.avr = avr;
    board.spi_in = avr_io_getirq(board.avr, AVR_IOCTL_SPI_GETIRQ(0), SPI_IRQ_INPUT);
    spi_write_simavr = board.avr->io[AVR_DATA_TO_IO(SPDR_ADDR)].w.c;
    if (spi_write_simavr) board.avr->io[AVR_DATA_TO_IO(SPDR_ADDR)].w.c = spdr_write;
    for (int i = 0; i < 2; ++i) { /* an MCU without port L (-m atmega328p) has no counters */
        board.ls[i].selected = 0;
        avr_irq_t *cs = avr_io_getirq(board.avr, AVR_IOCTL_IOPORT_GETIRQ('L'), 3 + i);
        if (cs) avr_irq_register_notify(cs, ls_cs_hook, (void *)(intptr_t)i);
    }
    avr_irq_register_notify(avr_io_getirq(board.avr, AVR_IOCTL_TWI_GETIRQ(0), TWI_IRQ_STATUS),
                            twi_status_hook, NULL);
    board.mpu[0].addr7 = 0x68u;
    board.mpu[1].addr7 = 0x69u;
    mpu_reset(&board.mpu[0], 0);
    mpu_reset(&board.mpu[1], 1);
    board.twi_in = avr_io_getirq(board.avr, AVR_IOCTL_TWI_GETIRQ(0), TWI_IRQ_INPUT);
    avr_irq_register_notify(avr_io_getirq(board.avr, AVR_IOCTL_TWI_GETIRQ(0), TWI_IRQ_OUTPUT),
                            twi_hook, NULL);
    avr_raise_irq(avr_io_getirq(board.avr, AVR_IOCTL_ADC_GETIRQ, ADC_IRQ_ADC0), PACK_V_MV);
    avr_raise_irq(avr_io_getirq(board.avr, AVR_IOCTL_ADC_GETIRQ, ADC_IRQ_ADC1), PACK_I_MV);
}
