/* Arduino Mega (ATmega2560, 16 MHz) as the HIL board over CAN (build/avr/rover_hil.elf, .hex;
 * docs/hil.md, include/rover_hil_can.h): the same HIL HAL as the
 * host-built firmware/hil/rover_hil.c (hil_board: the core, its MAVLink side and the sample-set
 * assembler), behind an MCP2515 on the SPI (avr/drivers/drv_mcp2515*, CS pin 48, INT pin 3)
 * instead of an slcan line.
 *
 * No sensors, no motors, no control timer: the plant's frames drive the loop. The INT5
 * interrupt empties the MCP2515 into a ring; the main loop hands each frame to hil_board_rx
 * (a completed sample set runs one core tick, on the plant's sample time, and queues the
 * SETPOINT and the telemetry due), and sends what hil_board_poll returns (the plant timeout,
 * the 10 Hz status frames, zero setpoints while the plant is lost) through TXB0, one frame in
 * flight at a time so the MAVLink tunnel's bytes (0x301) leave in order. The radio is the
 * tunnel: MAVLINK_UP frames (0x300) go to the core's link, its frames come back as
 * MAVLINK_DOWN. The ESCON enables and PWM pins are never touched (the twin applies the
 * setpoints), so a board flashed with this image cannot move a rover.
 *
 * Board clock (the plant timeout, the status cadence, the overrun check): Timer1 at clk/64,
 * 4 us a count, extended to 32 bits by its overflow interrupt. Pin 13's LED toggles every tick
 * and blinks at 5 Hz, with the loop stopped, when the MCP2515 does not answer at boot.
 */
#include <avr/interrupt.h>
#include <avr/io.h>
#include <stdint.h>
#include <util/delay.h>

#include "drivers/drv_mcp2515.h"
#include "drivers/drv_mcp2515_avr.h"
#include "drivers/drv_mcp2515_hil.h"
#include "rover_core.h"
#include "rover_hil_can.h"
#include "rover_link.h"

#if F_CPU != 16000000UL
#error "the board clock assumes a 16 MHz clock (Arduino Mega)"
#endif

#define ROVER_SYSTEM_ID 1u
#define ROVER_COMPONENT_ID MAV_COMP_ID_AUTOPILOT1
#define PLANT_TIMEOUT_US 30000u      /* three ticks, as rover_hil's default */
#define ERROR_POLL_US 100000u        /* TEC / REC / EFLG read at 10 Hz */
#define US_PER_T1_COUNT 4u           /* clk/64 at 16 MHz */
/* The receive ring: the plant sends the tick's MAVLink bytes right after its TICK frame, i.e.
 * while the board runs the tick (a few ms); a MANUAL_CONTROL plus a COMMAND_LONG is about ten
 * tunnel frames, 2 in the chip, 8 here. */
#define RX_RING 8u

static hil_board board; /* 2.7 KB: static, never on the stack */
static mcp2515_frame rx_ring[RX_RING]; /* filled by INT5, drained by the main loop */

/* ---- board clock ---------------------------------------------------------------------------- */

static volatile uint16_t t1_overflows;

ISR(TIMER1_OVF_vect) { ++t1_overflows; }

ISR(INT5_vect) { mcp2515_avr_service(); }

static void clock_init(void) {
    TCCR1A = 0;
    TCCR1B = _BV(CS11) | _BV(CS10); /* normal mode, clk/64 */
    TIMSK1 = _BV(TOIE1);
}

/* Microseconds since boot, modulo 2^32 like t_us (counts x 4 wraps with it: the board only
 * takes differences). */
static uint32_t now_us(void) {
    const uint8_t sreg = SREG;
    cli();
    const uint16_t t = TCNT1;
    uint16_t ovf = t1_overflows;
    if ((TIFR1 & _BV(TOV1)) && t < 0x8000u) ++ovf; /* an overflow pending while we read */
    SREG = sreg;
    return ((uint32_t)ovf << 16 | t) * US_PER_T1_COUNT;
}

/* ---- boot ----------------------------------------------------------------------------------- */

/* The core from the default table (on this frame only; noinline: not in main's frame). */
static __attribute__((noinline)) uint8_t board_boot(void) {
    rc_params p;
    rc_params_default(&p);
    return hil_board_init(&board, &p, ROVER_SYSTEM_ID, ROVER_COMPONENT_ID, PLANT_TIMEOUT_US,
                          now_us()) == 0;
}

static void halt_blinking(void) {
    for (;;) {
        PINB = _BV(PB7);
        _delay_ms(100);
    }
}

int main(void) {
    DDRB |= _BV(PB7); /* pin 13 LED */
    clock_init();
    sei();
    _delay_ms(100); /* the MCP2515 module's oscillator start-up after power-on */
    if (!board_boot()) halt_blinking();
    mcp2515_config cfg;
    mcp2515_hil_config(&cfg);
    if (mcp2515_avr_init(&cfg, mcp2515_hil_order, rx_ring, RX_RING) != DRV_OK) halt_blinking();

    hil_frame pending;
    uint8_t have_pending = 0;
    uint32_t next_errors_us = now_us() + ERROR_POLL_US;
    for (;;) {
        mcp2515_frame m;
        while (mcp2515_avr_pop(&m)) {
            hil_frame f;
            mcp2515_hil_to_frame(&m, &f);
            const uint32_t t0 = now_us();
            if (hil_board_rx(&board, &f, t0)) {
                PINB = _BV(PB7);
                if (now_us() - t0 > board.tick_us) board.count.overruns++;
            }
        }
        const uint32_t now = now_us();
        /* cap 0: the timers only, so a TXB0 that never empties (no node acking) still lets
         * the plant timeout fire */
        hil_board_poll(&board, now, &pending, 0);
        if (!have_pending) have_pending = (uint8_t)hil_board_poll(&board, now, &pending, 1);
        if (have_pending) {
            mcp2515_frame out;
            mcp2515_hil_from_frame(&pending, &out);
            if (mcp2515_avr_send(0, &out) == DRV_OK) have_pending = 0; /* else TXB0 still busy */
        }
        if ((int32_t)(now - next_errors_us) >= 0) {
            mcp2515_avr_poll_errors();
            next_errors_us = now + ERROR_POLL_US;
        }
    }
}
