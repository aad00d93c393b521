/* Arduino Mega (ATmega2560, 16 MHz) harness for rover_core and its MAVLink side, rover_link.
 *
 * Default build (build/avr/rover_core.elf, .hex): the flight main loop on the drivers of
 * avr/drivers (pins and registers in avr/DRIVERS.md). Boot: ESCONs first (enables low), radio,
 * TWI, (PCINT build: the encoder decoder,) ADC, the 10 ms tick (Timer4), interrupts on, 100 ms
 * for the IMUs' and the radio's power-on, then the two encoder counters, both MPU-6050s (an IMU
 * or a counter that fails its init keeps the motors disabled for good) and the radio. Each tick: the sample time from the tick count, both IMU bursts,
 * both encoder counts, the ADC set started a tick earlier, the bytes the radio received to
 * rc_link_rx, rc_tick, the ESCON set values and enables, the telemetry due into the transmit
 * ring.
 *
 * Encoders, by build option:
 *   default            two LS7366R hardware quadrature counters on the SPI (drv_ls7366r, SS/
 *                      pins 46 and 45): exact at any rover speed; a counter that does not
 *                      answer at boot (MDR0 read-back) keeps the motors disabled for good
 *   -DRC_ENCODERS_PCINT the pin-change decoder (drv_quad, A8..A11) for a bench without the
 *                      counter board: all of the CPU at 0.40 m/s, edges lost beyond
 *
 * The radio port is two byte rings, MAVLink v2 both ways: received bytes go into one, which the
 * next tick hands to rc_link_rx; rc_link_tx's frames go into the other, which the main loop
 * empties while it waits for the next tick. Behind them, by build option:
 *   default          the NRF24L01+ (drv_nrf24 over SPI) as PTX towards the USB radio gateway
 *                    (bridge/GATEWAY.md): transmit ring out in payloads of up to 32 bytes,
 *                    the gateway's ACK payloads into the receive ring
 *   -DRC_RADIO_UART1 Serial1 (TX1 pin 18, RX1 pin 19), 115200 baud 8N1: a USB-serial adapter
 *                    or a transparent telemetry radio (SiK); RX and UDRE interrupts
 *   -DRC_RADIO_UART0 the same on UART0 (below)
 *
 * RC_RADIO_UART0 build (build/avr/rover_core_uart0.elf, `make avr-sim`): the very same program
 * with the radio port on UART0 (TX0 pin 1, RX0 pin 0: the Mega's USB-serial converter), so a
 * rover on a USB cable is a MAVLink serial link (the bridge's serial-raw:PORT endpoint), and
 * simavr's UART0 can be exposed as a pty (avr/simavr_pty.c).
 *
 * MAVLink signing (SIGNING.md): at boot the key record and the newest timestamp record from the
 * EEPROM (drivers/drv_sign_store*.c): with a good key, signing on from that timestamp plus the
 * save interval, else off; with signing on, the timestamp is saved at every disarm and every
 * 10 s, one EEPROM byte a tick.
 *
 * Both flight builds count what every tick costs in rc_loop_stats (Timer1 cycles from the tick's
 * start to the end of its work, by the core's mode at the start of the tick, and the ticks that
 * ran past their period): a debugger or simavr_pty reads it from RAM, the firmware never sends
 * it (it costs ~0.3 % of a tick).
 *
 * RC_AVR_BENCH build (build/avr/rover_core_bench.elf, run in simavr by avr/run_bench.py): the
 * same rings and the same calls, driven BENCH_TICKS ticks back to back by a ground station
 * that lives on the AVR: it packs MAVLink frames with the generated library (HEARTBEAT at 1 Hz,
 * MANUAL_CONTROL at 20 Hz, MAV_CMD_COMPONENT_ARM_DISARM every 0.5 s until acknowledged, then
 * silence from tick 400 on: failsafe) straight into the RX ring, and parses what the transmit
 * ring drains at the UART's bit rate (interrupt-driven, as the flight image's). Sensors follow
 * a synthetic drive (boot calibration, armed control with moving sensors, failsafe). Every
 * rc_link_rx call, rc_tick and rc_link_tx call is timed with Timer1 at clk/1, extended to 32
 * bits by its overflow interrupt; per-mode min/max/sum cycles, byte counts, what the ground
 * station saw, the timer's own read overhead and the stack high-water mark go out on UART0 as
 * one "RCBENCH {...}" line of integers.
 *
 * Time base of both: Timer1 free running at clk/1, 65536 cycles = 4096 us per overflow.
 */
#include <avr/interrupt.h>
#include <avr/io.h>
#include <math.h>
#include <stdint.h>
#include <string.h>

#include "rover_core.h"
#include "rover_link.h"

#ifndef RC_AVR_BENCH
#include <util/delay.h>

#include "drivers/drv_adc_avr.h"
#include "drivers/drv_escon_avr.h"
#include "drivers/drv_mpu6050.h"
#include "drivers/drv_nrf24.h"
#include "drivers/drv_sign_store_avr.h"
#ifdef RC_ENCODERS_PCINT
#include "drivers/drv_quad_avr.h"
#else
#include "drivers/drv_ls7366r_avr.h"
#endif
#include "drivers/drv_spi_avr.h"
#include "drivers/drv_tick.h"
#include "drivers/drv_tick_avr.h"
#include "drivers/drv_twi_avr.h"
#endif

#if F_CPU != 16000000UL
#error "the time base assumes a 16 MHz clock (Arduino Mega)"
#endif

#define ROVER_SYSTEM_ID 1u
#define ROVER_COMPONENT_ID MAV_COMP_ID_AUTOPILOT1

/* The core's and the link's whole state (0.85 KB): static, never on the stack of an 8 KB part
 * (rc_link_rx and rc_link_tx put MAVLink messages of ~300 B on the stack as it is). */
static rc_ctx core;
static rc_link radio;
static rc_inputs in;
static rc_outputs out;

/* ---- time base: Timer1 at clk/1, 32-bit extension in its overflow interrupt ---------------- */

static volatile uint16_t t1_overflows_lo;
static volatile uint16_t t1_overflows_hi;

ISR(TIMER1_OVF_vect) {
    if (++t1_overflows_lo == 0u) ++t1_overflows_hi;
}

static void timebase_init(void) {
    TCCR1A = 0;
    TCCR1B = _BV(CS10); /* normal mode, clk/1 */
    TIMSK1 = _BV(TOIE1);
}

/* 32-bit cycle count (wraps every 268 s) and overflow count, read atomically: an overflow
 * that is pending while interrupts are off is counted if TCNT1 has already wrapped. */
static uint32_t cycles_now(uint32_t *overflows) {
    const uint8_t sreg = SREG;
    cli();
    uint16_t t = TCNT1;
    uint32_t ovf = ((uint32_t)t1_overflows_hi << 16) | t1_overflows_lo;
    if ((TIFR1 & _BV(TOV1)) && t < 0x8000u) ++ovf;
    SREG = sreg;
    if (overflows) *overflows = ovf;
    return (ovf << 16) | t;
}

/* ---- the radio port: UART1 (UART0 with RC_RADIO_UART0), two byte rings -------------------- */

#if defined(RC_RADIO_UART0) && defined(RC_AVR_BENCH)
#error "the bench build reports on UART0: RC_RADIO_UART0 is for the flight loop"
#endif

#if defined(RC_RADIO_UART0) && defined(RC_RADIO_UART1)
#error "one radio port: RC_RADIO_UART0 or RC_RADIO_UART1"
#endif
#if defined(RC_RADIO_UART0) || defined(RC_RADIO_UART1)
#define RADIO_IS_UART 1
#endif

#ifdef RC_RADIO_UART0
#define RADIO_UBRRn UBRR0
#define RADIO_UCSRnA UCSR0A
#define RADIO_UCSRnB UCSR0B
#define RADIO_UCSRnC UCSR0C
#define RADIO_UDRn UDR0
#define RADIO_U2Xn U2X0
#define RADIO_UCSZn1 UCSZ01
#define RADIO_UCSZn0 UCSZ00
#define RADIO_RXCIEn RXCIE0
#define RADIO_RXENn RXEN0
#define RADIO_TXENn TXEN0
#define RADIO_DORn DOR0
#define RADIO_FEn FE0
#define RADIO_UDREn UDRE0
#define RADIO_UDRIEn UDRIE0
#define RADIO_RX_vect USART0_RX_vect
#define RADIO_UDRE_vect USART0_UDRE_vect
#else
#define RADIO_UBRRn UBRR1
#define RADIO_UCSRnA UCSR1A
#define RADIO_UCSRnB UCSR1B
#define RADIO_UCSRnC UCSR1C
#define RADIO_UDRn UDR1
#define RADIO_U2Xn U2X1
#define RADIO_UCSZn1 UCSZ11
#define RADIO_UCSZn0 UCSZ10
#define RADIO_RXCIEn RXCIE1
#define RADIO_RXENn RXEN1
#define RADIO_TXENn TXEN1
#define RADIO_DORn DOR1
#define RADIO_FEn FE1
#define RADIO_UDREn UDRE1
#define RADIO_UDRIEn UDRIE1
#define RADIO_RX_vect USART1_RX_vect
#define RADIO_UDRE_vect USART1_UDRE_vect
#endif

#define RADIO_BAUD 115200UL
/* U2X: UBRRn = 16 gives 117647 baud, +2.1 % (what Arduino's Serial.begin(115200) sets) */
#define RADIO_UBRR ((F_CPU + 4UL * RADIO_BAUD) / (8UL * RADIO_BAUD) - 1UL)
#define RADIO_BAUD_ACTUAL (F_CPU / (8UL * (RADIO_UBRR + 1UL)))

/* 256-byte rings indexed by uint8_t (the index wraps by itself; 255 bytes usable). At 115200
 * baud a 10 ms tick carries 115 bytes each way: the RX ring holds two ticks of a saturated
 * uplink, the TX ring two of the downlink. */
#define RING_SIZE 256u
/* The most rc_link_tx may write per tick: what the wire carries in one tick plus the largest
 * telemetry frame (BATTERY_STATUS, 66 B), so the cap never holds the downlink back; what does
 * not fit waits in rc_link for the next tick (whole frames). A smaller cap would not spread the
 * cost of the tick on which all streams fall due: rc_link_tx packs a frame before it finds it
 * does not fit. */
#ifndef TX_CHUNK
#define TX_CHUNK 192u
#endif

static uint8_t rx_ring[RING_SIZE];
static volatile uint8_t rx_head;      /* next write: the RX interrupt */
static volatile uint8_t rx_tail;      /* next read: the main loop */
static volatile uint16_t rx_lost;     /* bytes lost: ring full, UART overrun or framing error */

static uint8_t tx_ring[RING_SIZE];
static uint8_t tx_head;               /* next write: the main loop */
static volatile uint8_t tx_tail;      /* next read: the main loop (nRF24) or the UDRE interrupt
                                       * (UART) */
static uint8_t tx_chunk[TX_CHUNK];    /* rc_link_tx writes whole frames here, then the ring */

/* One received byte into the ring (the RX interrupt; the bench's ground station). */
static inline void rx_push(uint8_t c) {
    const uint8_t next = (uint8_t)(rx_head + 1u);
    if (next == rx_tail) {
        ++rx_lost;
        return;
    }
    rx_ring[rx_head] = c;
    rx_head = next;
}

/* Bytes waiting in the transmit ring, and the room left in it. */
static inline uint8_t tx_used(void) { return (uint8_t)(tx_head - tx_tail); }
static inline uint8_t tx_room(void) { return (uint8_t)(RING_SIZE - 1u - tx_used()); }

/* rc_link_rx, timed per call in the bench build. */
static void link_rx(const uint8_t *data, uint8_t n, uint32_t now_us);

/* Hand everything received since the last tick to rc_link, straight from the ring: one call,
 * or two when the bytes wrap around its end. Stamped with this tick's sample time, so a
 * command never looks newer than the samples it is ticked with (the failsafe timer). */
static void radio_rx(uint32_t now_us) {
    const uint8_t head = rx_head; /* one byte: an atomic snapshot */
    if (rx_tail == head) {
        /* nothing arrived: still one call, so a signed frame held over from the last tick's
         * check budget is checked now, not when the next bytes come (SIGNING.md) */
        link_rx(rx_ring, 0, now_us);
        return;
    }
    while (rx_tail != head) {
        const uint8_t tail = rx_tail;
        const uint8_t n = head > tail ? (uint8_t)(head - tail) : (uint8_t)(RING_SIZE - tail);
        link_rx(&rx_ring[tail], n, now_us);
        rx_tail = (uint8_t)(tail + n); /* only now may the interrupt reuse these bytes */
    }
}

/* rc_link_tx, timed in the bench build. */
static uint16_t link_tx(uint8_t *buf, uint16_t cap, uint32_t now_us);

/* The frames due this tick into the transmit ring; returns the bytes added. */
static uint16_t radio_tx(uint32_t now_us) {
    const uint8_t room = tx_room();
    const uint16_t n = link_tx(tx_chunk, room < TX_CHUNK ? room : TX_CHUNK, now_us);
    for (uint16_t k = 0; k < n; ++k) tx_ring[tx_head++] = tx_chunk[k];
    return n;
}

#ifndef RC_AVR_BENCH

static void link_rx(const uint8_t *data, uint8_t n, uint32_t now_us) {
    rc_link_rx(&radio, &core, data, n, now_us);
}

static uint16_t link_tx(uint8_t *buf, uint16_t cap, uint32_t now_us) {
    return rc_link_tx(&radio, &core, &in, &out, buf, cap, now_us);
}

#ifdef RADIO_IS_UART
static void radio_init(void) {
    RADIO_UBRRn = (uint16_t)RADIO_UBRR;
    RADIO_UCSRnA = _BV(RADIO_U2Xn);
    RADIO_UCSRnC = _BV(RADIO_UCSZn1) | _BV(RADIO_UCSZn0); /* 8N1 */
    RADIO_UCSRnB = _BV(RADIO_RXCIEn) | _BV(RADIO_RXENn) | _BV(RADIO_TXENn);
}

ISR(RADIO_RX_vect) {
    const uint8_t status = RADIO_UCSRnA; /* the error flags belong to the byte in UDRn: first */
    const uint8_t c = RADIO_UDRn;
    if (status & _BV(RADIO_DORn)) ++rx_lost; /* at least one byte before this one was lost */
    if (status & _BV(RADIO_FEn)) {
        ++rx_lost;
        return;
    }
    rx_push(c);
}

/* Interrupt-driven transmit: the UDRE interrupt feeds UDRn from the ring, during the tick's
 * work and the idle time's SHA-256 blocks too (signing_idle: 1.5 ms each, in which a polled
 * UART would send two bytes), so the downlink can use all of 11.5 KB/s. It turns itself off
 * when the ring is empty; radio_poll turns it on when there is something to send. */
ISR(RADIO_UDRE_vect) {
    const uint8_t tail = tx_tail;
    if (tail == tx_head) {
        RADIO_UCSRnB &= (uint8_t)~_BV(RADIO_UDRIEn);
        return;
    }
    RADIO_UDRn = tx_ring[tail];
    tx_tail = (uint8_t)(tail + 1u);
}

static void radio_poll(void) {
    if (tx_tail == tx_head) return;
    const uint8_t sreg = SREG; /* the interrupt clears UDRIE in the same register */
    cli();
    RADIO_UCSRnB |= _BV(RADIO_UDRIEn);
    SREG = sreg;
}

static void radio_start(void) {}

#else /* the NRF24L01+ on SPI (drv_nrf24; pins in avr/DRIVERS.md) */

static spi_bus spi;
static nrf24 nrf;
static uint8_t nrf_ok; /* 0: the radio failed its init; the rover never hears a command */

static void radio_init(void) { spi_avr_init(&spi); }

/* After the power-on delay: PTX towards the USB radio gateway (bridge/GATEWAY.md). */
static void radio_start(void) {
    nrf24_config c;
    nrf24_config_default(&c);
    nrf_ok = nrf24_init(&nrf, &spi, &c) == DRV_OK;
}

/* Between ticks: settle the TX results, the gateway's ACK payloads into the receive ring (the
 * next tick hands them to rc_link_rx), the transmit ring out in payloads of at most 32 bytes
 * while the TX FIFO has room. The gateway reassembles the byte stream, so a payload may end
 * inside a frame. */
static void radio_poll(void) {
    if (!nrf_ok) return;
    uint8_t buf[NRF24_MAX_PAYLOAD];
    nrf24_poll(&nrf);
    uint8_t n;
    while ((n = nrf24_receive(&nrf, buf)) != 0u) {
        for (uint8_t k = 0; k < n; ++k) rx_push(buf[k]);
    }
    while (tx_used()) {
        const uint8_t used = tx_used();
        n = used < NRF24_MAX_PAYLOAD ? used : (uint8_t)NRF24_MAX_PAYLOAD;
        for (uint8_t k = 0; k < n; ++k) buf[k] = tx_ring[(uint8_t)(tx_tail + k)];
        if (nrf24_send(&nrf, buf, n) != DRV_OK) break; /* TX FIFO full */
        tx_tail = (uint8_t)(tx_tail + n);
    }
}

#endif /* RADIO_IS_UART */

/* ---- flight main loop with the drivers (avr/drivers, avr/DRIVERS.md) ------------------------ */

#define IMU_PEND MPU6050_ADDR_AD0_LOW  /* 0x68 */
#define IMU_DIFF MPU6050_ADDR_AD0_HIGH /* 0x69 */

static i2c_bus i2c;
static tick_account book;
static uint16_t imu_errors; /* failed bursts: the last good sample stays in `in` */

#ifdef RC_ENCODERS_PCINT
static void encoders_init(void) { quad_avr_init(); } /* before sei() */
static uint8_t encoders_start(void) { return 1u; }
static void encoders_read(int32_t counts[2]) { quad_avr_read(counts); }
#else
static void encoders_init(void) {}
/* After the power-on delay, before the radio (ls7366r_avr_init sets the SPI up and drives the
 * NRF24's CE low): both counters must answer, or the core would fly on zero counts. */
static uint8_t encoders_start(void) { return ls7366r_avr_init() == 3u; }
static void encoders_read(int32_t counts[2]) { ls7366r_avr_read(counts); }
#endif

/* Both IMU bursts (~0.4 ms each at 400 kHz), both encoder counts, the ADC codes of the set
 * started a tick earlier (and the next set started). */
static void sensors_read(rc_inputs *s, uint32_t t_us) {
    mpu6050_sample m;
    if (mpu6050_read(&i2c, IMU_PEND, &m) == DRV_OK) {
        memcpy(s->gyro_pend, m.gyro, sizeof m.gyro);
        memcpy(s->accel_pend, m.accel, sizeof m.accel);
    } else {
        ++imu_errors;
    }
    if (mpu6050_read(&i2c, IMU_DIFF, &m) == DRV_OK) {
        memcpy(s->gyro_diff, m.gyro, sizeof m.gyro);
        memcpy(s->accel_diff, m.accel, sizeof m.accel);
    } else {
        ++imu_errors;
    }
    encoders_read(s->encoder);
    s->adc_fresh = adc_avr_take(&s->adc_pack_v, &s->adc_pack_i);
    adc_avr_start();
    s->t_us = t_us;
}

/* The core from the default table, which lives on this function's stack only (the core keeps
 * its own copy; noinline: not in main's frame for the life of the loop). The ESCONs are set up
 * first, enables low; their full scale is the boot table's current limit (a PARAM_SET of
 * CURR_LIM_A changes the core's clamp, not this scale). Halts, motors disabled and radio
 * silent, on an unusable table or one whose tick is not the tick timer's period. */
static __attribute__((noinline)) void core_boot(void) {
    rc_params p;
    rc_params_default(&p);
    escon_avr_init(p.current_limit_a);
    if (rc_init(&core, &p) != 0 || (uint32_t)(p.tick_s * 1e6f + 0.5f) != TICK_AVR_PERIOD_US) {
        for (;;) {}
    }
}

/* ---- MAVLink signing from the EEPROM (drv_sign_store.h, SIGNING.md "Key provisioning") ------ */

/* The store's state; avr/simavr_pty.c reads it by this symbol (key state, saves). */
__attribute__((used)) sign_store rc_sign_store;

/* With a valid key record: signing on (budget 1, low-rate telemetry signed: rc_link's defaults),
 * its timestamp from the newest saved one plus the save interval; otherwise off. noinline: the
 * key's copy lives in this frame only, wiped before it returns. */
static __attribute__((noinline)) void signing_boot(void) {
    uint8_t key[RC_LINK_KEY_LEN];
    sign_store_avr_boot(&rc_sign_store, key, 0);
    if (rc_sign_store.key_state == SIGN_KEY_OK) {
        rc_link_signing_set(&radio, key, 1u, sign_store_start_timestamp(&rc_sign_store));
        rc_link_signing_defer(&radio, 1u); /* hashing between ticks: signing_idle */
    }
    for (volatile uint8_t *p = key; p < key + sizeof key; ++p) *p = 0;
}

/* While the loop waits for its tick, with signing on: one SHA-256 block (~1.5 ms) of the held
 * frame's check or the kept frame's signature (rc_link_signing_step: a check or a signature
 * takes two). A tick so starts at most one block late, and never holds a whole hash: the armed
 * tick (~7 ms) plus a hash (~3.2 ms) would not fit its 10 ms (SIGNING.md). A signed frame the
 * step completes goes into the transmit ring, waiting here for room if it must. */
static uint8_t signed_frame[RC_LINK_TX_PEND_LEN];
static uint8_t signed_len;
static void signing_idle(uint32_t t_us) {
    if (!radio.signing.enabled) return;
    if (!signed_len) {
        signed_len = (uint8_t)rc_link_signing_step(&radio, &core, signed_frame,
                                                   sizeof signed_frame, t_us);
    }
    if (signed_len && tx_room() >= signed_len) {
        for (uint8_t k = 0; k < signed_len; ++k) tx_ring[tx_head++] = signed_frame[k];
        signed_len = 0;
    }
}

/* Every tick with signing on: the timestamp saved at every disarm and every 10 s, one EEPROM
 * byte a tick (never waits for one). */
static void signing_save(uint32_t t_us) {
    if (sign_store_due(&rc_sign_store, t_us, core.mode == RC_MODE_ARMED)) {
        sign_store_save(&rc_sign_store, rc_link_signing_timestamp(&radio, t_us), t_us);
    }
    sign_store_avr_step(&rc_sign_store);
}

/* ---- what the ticks cost ------------------------------------------------------------------- */

#define LOOP_STATS_MODES 4u /* calibrating, disarmed, armed, failsafe (enum rc_mode) */

/* Timer1 cycles per tick, from the moment the loop stops waiting to the end of the tick's work
 * (interrupts taken meanwhile included), by the core's mode at the start of the tick. The layout
 * is fixed (avr-gcc packs it: no padding; little endian), avr/simavr_pty.c reads it from RAM by
 * its symbol: version (1), then seq, which is odd while the loop updates the rest (a reader that
 * sees it odd, or changed, reads again). */
typedef struct {
    uint32_t n, min, max; /* ticks, fewest and most cycles */
    uint64_t sum;         /* cycles, summed */
} rc_tick_cost_t;

typedef struct {
    uint32_t version;
    uint32_t seq;
    uint32_t period_cycles; /* the control period, Timer1 cycles */
    uint32_t overruns;      /* ticks that ended after the next one was due */
    rc_tick_cost_t mode[LOOP_STATS_MODES];
} rc_loop_stats_t;

__attribute__((used)) volatile rc_loop_stats_t rc_loop_stats;

static void loop_stats_add(uint8_t mode, uint32_t cycles, uint8_t overran) {
    if (mode >= LOOP_STATS_MODES) return;
    rc_loop_stats.seq++;
    volatile rc_tick_cost_t *m = &rc_loop_stats.mode[mode];
    if (m->n == 0u || cycles < m->min) m->min = cycles;
    if (cycles > m->max) m->max = cycles;
    m->sum += cycles;
    m->n++;
    rc_loop_stats.overruns += overran;
    rc_loop_stats.seq++;
}

int main(void) {
    DDRB |= _BV(PB7); /* pin 13 LED: toggles every tick */
    core_boot();
    rc_link_init(&radio, ROVER_SYSTEM_ID, ROVER_COMPONENT_ID);
    signing_boot();
    radio_init();
    twi_avr_init(&i2c);
    encoders_init();
    adc_avr_init();
    tick_avr_init();
    rc_loop_stats.period_cycles = TICK_AVR_PERIOD_US * (F_CPU / 1000000UL);
    rc_loop_stats.version = 1u;
    timebase_init();
    sei();
    _delay_ms(100); /* MPU-6050 start-up, nRF24L01+ Tpor */
    const uint8_t enc_ok = encoders_start();
    radio_start();
    /* an IMU or an encoder counter that fails its init keeps the motors disabled for good (the
     * core would fly on zeros); the radio still reports the rover */
    const uint8_t imu_ok =
        mpu6050_init(&i2c, IMU_PEND) == DRV_OK && mpu6050_init(&i2c, IMU_DIFF) == DRV_OK;
    const uint8_t sensors_ok = imu_ok && enc_ok;

    tick_account_init(&book, tick_avr_counter());
    adc_avr_start();
    uint32_t t_last_us = 0;
    for (;;) {
        while (!tick_due(&book, tick_avr_counter())) {
            radio_poll();
            signing_idle(t_last_us);
        }
        const uint32_t start = cycles_now(0);
        const uint8_t mode = core.mode;
        tick_account_begin(&book, tick_avr_counter());
        const uint32_t t_us = tick_time_us(&book, TICK_AVR_PERIOD_US);
        t_last_us = t_us;

        sensors_read(&in, t_us);
        radio_rx(t_us);
        rc_tick(&core, &in, &out);
        escon_avr_write(out.current_a, sensors_ok ? out.mode : (uint8_t)RC_MODE_DISARMED);
        radio_tx(t_us);
        if (radio.signing.enabled) signing_save(t_us);
        radio_poll();
        PINB = _BV(PB7);
        loop_stats_add(mode, cycles_now(0) - start, tick_account_end(&book, tick_avr_counter()));
    }
}

#else /* RC_AVR_BENCH */

/* ---- cost bench ----------------------------------------------------------------------------- */

static rc_params params; /* the synthetic drive and the ground station scale by it */

#ifndef BENCH_TICKS
#define BENCH_TICKS 500u
#endif
#define BENCH_SILENT_FROM 400u /* the ground station stops sending: failsafe */
#define STACK_CANARY 0xC5u

extern uint8_t _end;    /* end of .data/.bss/.noinit: the stack may grow down to here */
extern uint8_t __stack; /* RAMEND */

/* Paint the free RAM before the C runtime starts (.init1: no stack in use yet). Top-level
 * assembler rather than a naked function, which -fstack-usage cannot size. */
__asm__(".pushsection .init1,\"ax\",@progbits\n"
        "    ldi r30, lo8(_end)\n"
        "    ldi r31, hi8(_end)\n"
        "    ldi r24, 0xC5\n" /* STACK_CANARY */
        "    ldi r25, hi8(__stack)\n"
        "    rjmp 2f\n"
        "1:  st Z+, r24\n"
        "2:  cpi r30, lo8(__stack)\n"
        "    cpc r31, r25\n"
        "    brlo 1b\n"
        "    breq 1b\n"
        ".popsection\n");

static uint16_t stack_peak_bytes(void) {
    const uint8_t *p = &_end;
    while (p <= &__stack && *p == STACK_CANARY) ++p;
    return (uint16_t)(&__stack - p + 1);
}

static void uart_init(void) {
    UBRR0 = 0;
    UCSR0A = _BV(U2X0);
    UCSR0B = _BV(TXEN0);
    UCSR0C = _BV(UCSZ01) | _BV(UCSZ00);
}

static void put_c(char c) {
    while (!(UCSR0A & _BV(UDRE0))) {}
    UDR0 = (uint8_t)c;
}

static void put_s(const char *s) {
    while (*s) put_c(*s++);
}

static void put_i32(int32_t v) {
    char buf[11];
    uint8_t n = 0;
    uint32_t u = v < 0 ? (uint32_t)(-(v + 1)) + 1u : (uint32_t)v;
    if (v < 0) put_c('-');
    do {
        buf[n++] = (char)('0' + u % 10u);
        u /= 10u;
    } while (u);
    while (n) put_c(buf[--n]);
}

static void put_key(const char *key, const char *sub) {
    put_s(", \"");
    put_s(key);
    if (sub) {
        put_c('.');
        put_s(sub);
    }
    put_s("\": ");
}

static void put_kv(const char *key, int32_t v) {
    put_key(key, 0);
    put_i32(v);
}

typedef struct {
    uint32_t n, min, max, sum;
} stats;

static void stats_add(stats *s, uint32_t x) {
    if (s->n == 0u || x < s->min) s->min = x;
    if (x > s->max) s->max = x;
    s->sum += x;
    s->n += 1u;
}

static void put_stats(const char *key, const char *sub, const stats *s) {
    put_key(key, sub);
    put_s("{\"n\": ");
    put_i32((int32_t)s->n);
    put_s(", \"min\": ");
    put_i32((int32_t)s->min);
    put_s(", \"max\": ");
    put_i32((int32_t)s->max);
    put_s(", \"sum\": ");
    put_i32((int32_t)s->sum);
    put_c('}');
}

#define N_MODES 4u
static const char *const MODE_NAMES[N_MODES] = {"calibrating", "disarmed", "armed", "failsafe"};

/* What is timed: each per mode (the core's mode at the start of the tick) and over all. */
enum { F_RX, F_TICK, F_TX, F_SUM, N_FN };
static const char *const FN_NAMES[N_FN] = {"rc_link_rx", "rc_tick", "rc_link_tx", "tick_sum"};
static stats timing[N_FN][N_MODES + 1u];
static uint8_t tick_mode;  /* the current tick's mode */
static uint32_t overhead;  /* what reading the clock twice costs: subtracted from every sample */
static uint32_t rx_cycles; /* this tick's rc_link_rx cycles (all its calls) */
static uint32_t tx_cycles; /* this tick's rc_link_tx cycles */
static uint32_t rx_bytes, tx_bytes, tx_max_call;

static void timing_add(uint8_t fn, uint32_t c) {
    stats_add(&timing[fn][tick_mode], c);
    stats_add(&timing[fn][N_MODES], c);
}

static void link_rx(const uint8_t *data, uint8_t n, uint32_t now_us) {
    const uint32_t a = cycles_now(0);
    rc_link_rx(&radio, &core, data, n, now_us);
    const uint32_t c = cycles_now(0) - a - overhead;
    timing_add(F_RX, c);
    rx_cycles += c;
    rx_bytes += n;
}

static uint16_t link_tx(uint8_t *buf, uint16_t cap, uint32_t now_us) {
    const uint32_t a = cycles_now(0);
    const uint16_t n = rc_link_tx(&radio, &core, &in, &out, buf, cap, now_us);
    tx_cycles = cycles_now(0) - a - overhead;
    timing_add(F_TX, tx_cycles);
    tx_bytes += n;
    if (n > tx_max_call) tx_max_call = n;
    return n;
}

/* ---- the ground station, on the AVR: the generated library with its own status ----------- */

#define GCS_SYSTEM_ID 255u  /* QGroundControl's defaults, as the SIL's scripted operator */
#define GCS_COMPONENT_ID 190u
#define MANUAL_FULL_SCALE 1000.0f
#define MANUAL_SPEED_MPS 2.5f  /* the dialect: MANUAL_CONTROL.x = +-1000 is +-2.5 m/s */
#define ARM_RETRY_TICKS 50u    /* 0.5 s */

static mavlink_status_t gcs_tx_status;           /* its sequence numbers */
static mavlink_message_t gcs_msg;                /* the frame being packed */
static uint8_t gcs_frame[MAVLINK_MAX_PACKET_LEN];
static mavlink_message_t gcs_rx_msg, gcs_rx_frame; /* its parser */
static mavlink_status_t gcs_rx_status, gcs_rx_frame_status;

/* Message ids the ground station counts, in the order of the report's "down" array. */
static const uint32_t DOWN_IDS[] = {
    MAVLINK_MSG_ID_HEARTBEAT,       MAVLINK_MSG_ID_SYS_STATUS,
    MAVLINK_MSG_ID_BATTERY_STATUS,  MAVLINK_MSG_ID_ATTITUDE,
    MAVLINK_MSG_ID_SB_IMU_PENDULUM, MAVLINK_MSG_ID_SB_IMU_DIFFERENTIAL,
    MAVLINK_MSG_ID_SB_ENCODERS,     MAVLINK_MSG_ID_SB_MOTORS,
    MAVLINK_MSG_ID_SB_PENDULUM,     MAVLINK_MSG_ID_SB_CONTROL,
    MAVLINK_MSG_ID_COMMAND_ACK,     MAVLINK_MSG_ID_PARAM_VALUE,
};
#define N_DOWN (sizeof DOWN_IDS / sizeof DOWN_IDS[0])

static struct {
    uint16_t up_heartbeat, up_manual, up_arm; /* frames sent */
    uint16_t down[N_DOWN + 1u];               /* frames received by DOWN_IDS, then others */
    uint16_t down_bad;                        /* CRC failures */
    uint16_t ack_accepted, ack_rejected_temp, ack_other;
    int16_t armed_ack_tick;                   /* tick whose telemetry carried the accepting ack */
    int16_t armed_report_tick;                /* first HEARTBEAT/SB_MOTORS saying armed */
    uint8_t modes_reported;                   /* SB_FIRMWARE_MODE bits seen in telemetry */
    uint8_t armed_flag_seen;                  /* a HEARTBEAT with MAV_MODE_FLAG_SAFETY_ARMED */
    uint16_t next_arm_tick;
    uint32_t wire_bytes;                      /* bytes the modelled UART took off the TX ring */
    uint8_t tx_ring_peak;                     /* most bytes waiting in the TX ring */
} gcs;

/* A packed frame reaches the rover's RX ring as the UART1 interrupt would put it there. */
static void gcs_send(void) {
    const uint16_t n = mavlink_msg_to_send_buffer(gcs_frame, &gcs_msg);
    for (uint16_t k = 0; k < n; ++k) rx_push(gcs_frame[k]);
}

/* The operator: a speed ramp to 1 m/s from 1 s and a lateral weave from 2 s, as MANUAL_CONTROL
 * at 20 Hz with the dead-man held; HEARTBEAT at 1 Hz; arm every 0.5 s until acknowledged
 * (refused while the rover calibrates); silence from BENCH_SILENT_FROM on. */
static void gcs_uplink(uint16_t k) {
    if (k >= BENCH_SILENT_FROM) return;
    if (k % 100u == 0u) {
        mavlink_msg_heartbeat_pack_status(GCS_SYSTEM_ID, GCS_COMPONENT_ID, &gcs_tx_status,
                                          &gcs_msg, MAV_TYPE_GCS, MAV_AUTOPILOT_INVALID, 0, 0,
                                          MAV_STATE_ACTIVE);
        gcs_send();
        gcs.up_heartbeat++;
    }
    if (gcs.armed_ack_tick < 0 && k >= gcs.next_arm_tick) {
        gcs.next_arm_tick = (uint16_t)(k + ARM_RETRY_TICKS);
        mavlink_command_long_t c;
        memset(&c, 0, sizeof c);
        c.target_system = ROVER_SYSTEM_ID;
        c.target_component = ROVER_COMPONENT_ID;
        c.command = MAV_CMD_COMPONENT_ARM_DISARM;
        c.param1 = 1.0f;
        mavlink_msg_command_long_encode_status(GCS_SYSTEM_ID, GCS_COMPONENT_ID, &gcs_tx_status,
                                               &gcs_msg, &c);
        gcs_send();
        gcs.up_arm++;
    }
    if (k % 5u == 0u) {
        const float t = (float)k * params.tick_s;
        const float speed = t < 1.0f ? 0.0f : (t - 1.0f < 1.0f ? t - 1.0f : 1.0f);
        const float lateral = t < 2.0f ? 0.0f : 0.2f * sinf(0.8f * t);
        const int16_t x = (int16_t)lrintf(speed / MANUAL_SPEED_MPS * MANUAL_FULL_SCALE);
        const int16_t y = (int16_t)lrintf(lateral / params.lateral_max_rad * MANUAL_FULL_SCALE);
        mavlink_msg_manual_control_pack_status(GCS_SYSTEM_ID, GCS_COMPONENT_ID, &gcs_tx_status,
                                               &gcs_msg, ROVER_SYSTEM_ID, x, y, 0, 0,
                                               SB_MANUAL_BUTTON_ENABLE, 0, 0, 0, 0, 0, 0, 0, 0,
                                               0, 0);
        gcs_send();
        gcs.up_manual++;
    }
}

static void gcs_mode_reported(uint32_t mode, uint16_t k) {
    if (mode >= N_MODES) return;
    gcs.modes_reported |= (uint8_t)(1u << mode);
    if (mode == RC_MODE_ARMED && gcs.armed_report_tick < 0) gcs.armed_report_tick = (int16_t)k;
}

static void gcs_on_frame(const mavlink_message_t *m, uint16_t k) {
    uint8_t i = 0;
    while (i < N_DOWN && DOWN_IDS[i] != m->msgid) ++i;
    gcs.down[i]++;
    switch (m->msgid) {
    case MAVLINK_MSG_ID_HEARTBEAT:
        gcs_mode_reported(mavlink_msg_heartbeat_get_custom_mode(m), k);
        if (mavlink_msg_heartbeat_get_base_mode(m) & MAV_MODE_FLAG_SAFETY_ARMED) {
            gcs.armed_flag_seen = 1;
        }
        break;
    case MAVLINK_MSG_ID_SB_MOTORS:
        gcs_mode_reported(mavlink_msg_sb_motors_get_mode(m), k);
        break;
    case MAVLINK_MSG_ID_COMMAND_ACK:
        if (mavlink_msg_command_ack_get_command(m) != MAV_CMD_COMPONENT_ARM_DISARM ||
            mavlink_msg_command_ack_get_target_system(m) != GCS_SYSTEM_ID) {
            gcs.ack_other++;
        } else if (mavlink_msg_command_ack_get_result(m) == MAV_RESULT_ACCEPTED) {
            gcs.ack_accepted++;
            if (gcs.armed_ack_tick < 0) gcs.armed_ack_tick = (int16_t)k;
        } else if (mavlink_msg_command_ack_get_result(m) == MAV_RESULT_TEMPORARILY_REJECTED) {
            gcs.ack_rejected_temp++;
        } else {
            gcs.ack_other++;
        }
        break;
    default:
        break;
    }
}

/* The downlink: the flight image's UART sends on its UDRE interrupt, during the tick's work as
 * well as the wait: one byte per 10 bit times over the whole 10 ms period (busy_cycles, the
 * tick's work, no longer holds it back). */
#define CYCLES_PER_BYTE ((uint32_t)(F_CPU * 10UL / RADIO_BAUD_ACTUAL))

static void gcs_downlink(uint32_t busy_cycles, uint16_t k) {
    static uint32_t credit;
    (void)busy_cycles;
    credit += (uint32_t)(params.tick_s * (float)F_CPU + 0.5f);
    while (tx_tail != tx_head && credit >= CYCLES_PER_BYTE) {
        credit -= CYCLES_PER_BYTE;
        gcs.wire_bytes++;
        const uint8_t r = mavlink_frame_char_buffer(&gcs_rx_msg, &gcs_rx_status, tx_ring[tx_tail++],
                                                    &gcs_rx_frame, &gcs_rx_frame_status);
        if (r == MAVLINK_FRAMING_OK) {
            gcs_on_frame(&gcs_rx_frame, k);
        } else if (r == MAVLINK_FRAMING_BAD_CRC || r == MAVLINK_FRAMING_BAD_SIGNATURE) {
            gcs.down_bad++;
        }
    }
    if (tx_tail == tx_head) credit = 0; /* an idle line saves no time for later */
}

/* ---- synthetic sensors ---------------------------------------------------------------------- */

/* xorshift16: sensor noise */
static uint16_t noise_state = 0xACE1u;
static int16_t noise(uint8_t amplitude) {
    noise_state ^= (uint16_t)(noise_state << 7);
    noise_state ^= (uint16_t)(noise_state >> 9);
    noise_state ^= (uint16_t)(noise_state << 8);
    return (int16_t)((int16_t)(noise_state % (2u * amplitude + 1u)) - (int16_t)amplitude);
}

#define BENCH_PI 3.14159265f

/* A synthetic drive: at rest during calibration, then a pendulum swinging about a forward lean
 * that follows the speed, the shell rolling up to 1 m/s and a slow lateral weave. */
static void bench_inputs(uint16_t k, rc_inputs *s, int32_t *enc_f, int32_t *enc_l) {
    const float t = (float)k * params.tick_s;
    const float lsb_per_rad_s = params.gyro_lsb_per_dps * (180.0f / BENCH_PI);
    const float moving = k < 110u ? 0.0f : 1.0f;
    const float v = moving * (t - 1.1f < 1.0f ? t - 1.1f : 1.0f); /* m/s */
    const float w = 2.0f * BENCH_PI * 0.7f;
    const float th = moving * (0.08f * v + 0.05f * sinf(w * t));   /* forward angle, rad */
    const float th_rate = moving * 0.05f * w * cosf(w * t);
    const float q_l = moving * 0.15f * sinf(0.5f * t);             /* lateral joint, rad */

    s->t_us = (uint32_t)k * 10000u + (uint32_t)(noise(30) + 30); /* sampling jitter */
    s->gyro_diff[0] = (int16_t)(12 + noise(4));
    s->gyro_diff[1] = (int16_t)(-33 - (int16_t)(th_rate * lsb_per_rad_s) + noise(4));
    s->gyro_diff[2] = (int16_t)(9 + noise(4));
    s->accel_diff[0] = (int16_t)(params.accel_lsb_per_g * sinf(th) + noise(40));
    s->accel_diff[1] = (int16_t)(25 + noise(40));
    s->accel_diff[2] = (int16_t)(params.accel_lsb_per_g * cosf(th) + noise(40));
    for (uint8_t i = 0; i < 3u; ++i) {
        s->gyro_pend[i] = (int16_t)(s->gyro_diff[i] + noise(6));
        s->accel_pend[i] = (int16_t)(s->accel_diff[i] + noise(80));
    }
    /* joint rate = v / R, as counts: counts_per_turn * gear / (2 pi) per rad */
    const float counts_per_rad = params.counts_per_turn * params.gear_ratio / (2.0f * BENCH_PI);
    *enc_f += (int32_t)(v / params.shell_radius_m * params.tick_s * counts_per_rad);
    *enc_l = (int32_t)(q_l * counts_per_rad);
    s->encoder[0] = *enc_f + *enc_l;
    s->encoder[1] = *enc_f - *enc_l;
    /* pack: sagging with the last tick's current demand */
    const float amps = 0.8f + 0.5f * (out.current_a[0] < 0 ? -out.current_a[0] : out.current_a[0]) +
                       0.5f * (out.current_a[1] < 0 ? -out.current_a[1] : out.current_a[1]);
    const float v_code = (28.0f - 0.05f * amps) * params.pack_divider / params.adc_v_per_code;
    const float i_code =
        (params.current_zero_v + params.current_v_per_a * amps) / params.adc_v_per_code;
    s->adc_pack_v = (uint16_t)(v_code + (float)noise(2));
    s->adc_pack_i = (uint16_t)(i_code + (float)noise(2));
    s->adc_fresh = (uint8_t)(k % 2u == 0u);
}

int main(void) {
    uart_init();
    rc_params_default(&params);
    const int init_rc = rc_init(&core, &params);
    rc_link_init(&radio, ROVER_SYSTEM_ID, ROVER_COMPONENT_ID);
    timebase_init();
    sei();

    overhead = 0xFFFFFFFFu;
    for (uint8_t i = 0; i < 16u; ++i) {
        const uint32_t a = cycles_now(0);
        const uint32_t b = cycles_now(0);
        if (b - a < overhead) overhead = b - a;
    }

    gcs.armed_ack_tick = gcs.armed_report_tick = -1;
    int32_t enc_f = 0, enc_l = 0;
    uint8_t modes_seen = 0;
    for (uint16_t k = 0; k < BENCH_TICKS && init_rc == 0; ++k) {
        bench_inputs(k, &in, &enc_f, &enc_l);
        gcs_uplink(k);
        tick_mode = core.mode < N_MODES ? core.mode : 0u;
        rx_cycles = 0;
        radio_rx(in.t_us);
        const uint32_t a = cycles_now(0);
        rc_tick(&core, &in, &out);
        const uint32_t tick_cycles = cycles_now(0) - a - overhead;
        timing_add(F_TICK, tick_cycles);
        radio_tx(in.t_us);
        const uint32_t busy = rx_cycles + tick_cycles + tx_cycles;
        timing_add(F_SUM, busy);
        if (tx_used() > gcs.tx_ring_peak) gcs.tx_ring_peak = tx_used();
        gcs_downlink(busy, k);
        modes_seen |= (uint8_t)(1u << out.mode);
    }

    /* Timer check: a busy loop of known length (4 cycles per iteration) */
    const uint32_t a = cycles_now(0);
    __asm__ __volatile__("    ldi r24, 0xFF\n"
                         "    ldi r25, 0xFF\n"
                         "1:  sbiw r24, 1\n"
                         "    brne 1b\n" ::: "r24", "r25");
    const uint32_t busy = cycles_now(0) - a - overhead;

    put_s("RCBENCH {\"f_cpu_hz\": ");
    put_i32((int32_t)(F_CPU));
    put_kv("tick_us", (int32_t)(params.tick_s * 1e6f + 0.5f));
    put_kv("ticks", BENCH_TICKS);
    put_kv("rc_init", init_rc);
    put_kv("timer_overhead_cycles", (int32_t)overhead);
    put_kv("busy_loop_cycles", (int32_t)busy);
    put_kv("busy_loop_expected", 2L + 4L * 65535L - 1L);
    put_kv("sizeof_rc_ctx", (int32_t)rc_sizeof(0));
    put_kv("sizeof_rc_link", (int32_t)rc_link_sizeof());
    put_kv("stack_peak_bytes", stack_peak_bytes());
    put_kv("modes_seen", modes_seen);
    put_kv("final_mode", out.mode);
    put_kv("final_current_ma_1", (int32_t)(out.current_a[0] * 1000.0f));
    put_kv("final_current_ma_2", (int32_t)(out.current_a[1] * 1000.0f));
    put_kv("final_speed_mmps", (int32_t)(out.speed_mps * 1000.0f));
    for (uint8_t f = 0; f < N_FN; ++f) {
        put_stats(FN_NAMES[f], 0, &timing[f][N_MODES]);
        for (uint8_t m = 0; m < N_MODES; ++m) put_stats(FN_NAMES[f], MODE_NAMES[m], &timing[f][m]);
    }
    put_kv("radio_baud", (int32_t)RADIO_BAUD_ACTUAL);
    put_kv("tx_chunk", TX_CHUNK);
    put_kv("rx_bytes", (int32_t)rx_bytes);
    put_kv("rx_lost", rx_lost);
    put_kv("tx_bytes", (int32_t)tx_bytes);
    put_kv("tx_max_call", (int32_t)tx_max_call);
    put_kv("tx_deferred", (int32_t)radio.tx_deferred);
    put_kv("tx_ring_peak", gcs.tx_ring_peak);
    put_kv("wire_bytes", (int32_t)gcs.wire_bytes);
    put_kv("rover_frames_ok", (int32_t)radio.frames_ok);
    put_kv("rover_frames_bad", (int32_t)radio.frames_bad);
    put_kv("rover_frames_ignored", (int32_t)radio.frames_ignored);
    put_kv("up_heartbeat", gcs.up_heartbeat);
    put_kv("up_manual", gcs.up_manual);
    put_kv("up_arm", gcs.up_arm);
    put_key("down", 0);
    for (uint8_t i = 0; i <= N_DOWN; ++i) {
        put_s(i ? ", " : "[");
        put_i32(gcs.down[i]);
    }
    put_c(']');
    put_kv("down_bad", gcs.down_bad);
    put_kv("ack_accepted", gcs.ack_accepted);
    put_kv("ack_temporarily_rejected", gcs.ack_rejected_temp);
    put_kv("ack_other", gcs.ack_other);
    put_kv("armed_ack_tick", gcs.armed_ack_tick);
    put_kv("armed_report_tick", gcs.armed_report_tick);
    put_kv("modes_reported", gcs.modes_reported);
    put_kv("armed_flag_seen", gcs.armed_flag_seen);
    put_s("}\n");
    while (!(UCSR0A & _BV(TXC0))) {}
    cli();
    SMCR = _BV(SE); /* sleep with interrupts off: simavr ends the run here */
    __asm__ __volatile__("sleep");
    for (;;) {}
}

#endif /* RC_AVR_BENCH */
