/* The board around the AVR in simavr_pty (avr/simavr_board.c): its state, for the statistics
 * simavr_pty prints, and the call that wires it to a loaded AVR. */
#ifndef SIMAVR_BOARD_H
#define SIMAVR_BOARD_H

#include <stdint.h>

#include <sim_avr.h>
#include <sim_irq.h>

/* Two MPU-6050s on the TWI bus (AD0 low 0x68: pendulum, high 0x69: differential box): a
 * register file with WHO_AM_I, auto-incrementing reads and writes from the register pointer a
 * write sets, a reset bit that restores it; the 14 data registers hold a still, level IMU
 * (+1 g on z at 8192 LSB/g, a few LSB of offset, 36.53 C). */
typedef struct {
    uint8_t addr7;
    uint8_t reg[128];
    uint8_t ptr;
    uint8_t wrote_ptr; /* the first byte of a write is the register pointer */
} mpu6050_part;

typedef struct {
    avr_t *avr;
    mpu6050_part mpu[2];
    mpu6050_part *selected; /* the IMU addressed since the last START, or NULL */
    avr_irq_t *twi_in;
    uint64_t twi_msgs;
    int sla_w_sent; /* a START with a write address went out: its status is due */
    struct {
        int selected;       /* SS/ low */
        int idx;            /* bytes of this transmission cycle */
        uint8_t ir, mdr0, mdr1;
        uint32_t cntr, otr; /* at rest: CNTR stays 0 */
        uint64_t loads;     /* LOAD OTR instructions */
        avr_cycle_count_t load_cycle;
    } ls[2];
    avr_irq_t *spi_in;
    uint8_t spi_miso; /* the byte the SPI completes with */
    uint64_t ls_skew_max, ls_skew_n, ls_skew_sum; /* cycles, encoder 1's LOAD to encoder 2's */
} sim_board;

extern sim_board board;

/* Wire the IMUs, the pack and the encoder counters to avr's TWI, ADC and SPI. */
void board_attach(avr_t *avr);

#endif /* SIMAVR_BOARD_H */
