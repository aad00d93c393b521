/* Arduino Mega (ATmega2560, 16 MHz) harness for rover_core and its MAVLink side, rover_link.
 *
 * Default build (build/avr/rover_core.elf, .hex): the flight main loop on the drivers of
 * avr/drivers (pins and registers in docs/drivers.md). Boot: ESCONs first (enables low), radio,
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
 *                    (docs/gateway.md): transmit ring out in payloads of up to 32 bytes,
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
 * MAVLink signing (docs/signing.md): at boot the key record and the newest timestamp record from
 * the EEPROM (drivers/drv_sign_store*.c): with a good key, signing on from that timestamp plus the
 * save interval, else off; with signing on, the timestamp is saved at every disarm and every
 * 10 s, one EEPROM byte a tick.
 *
 * Both flight builds count what every tick costs in rc_loop_stats (Timer1 cycles from the tick's
 * start to the end of its work, by the core's mode at the start of the tick, and the ticks that
 * ran past their period): a debugger or simavr_pty reads it from RAM, the firmware never sends
 * it (it costs ~0.3 % of a tick).
 *
 * The bench build (avr/bench_main.c) runs the same rings and calls; loop_common.h has what
 * both share.
 *
 * Time base of both: Timer1 free running at clk/1, 65536 cycles = 4096 us per overflow.
 */
#include <util/delay.h>

#include "loop_common.h"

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

#else /* the NRF24L01+ on SPI (drv_nrf24; pins in docs/drivers.md) */

static spi_bus spi;
static nrf24 nrf;
static uint8_t nrf_ok; /* 0: the radio failed its init; the rover never hears a command */

static void radio_init(void) { spi_avr_init(&spi); }

/* After the power-on delay: PTX towards the USB radio gateway (docs/gateway.md). */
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

/* ---- flight main loop with the drivers (avr/drivers, docs/drivers.md) ------------------------ */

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
    escon_avr_init(rc_escon_full_scale(&p));
    if (rc_init(&core, &p) != 0 || (uint32_t)(p.tick_s * 1e6f + 0.5f) != TICK_AVR_PERIOD_US) {
        for (;;) {}
    }
}

/* ---- MAVLink signing from the EEPROM (drv_sign_store.h, docs/signing.md "Key provisioning") - */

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
 * tick (~7 ms) plus a hash (~3.2 ms) would not fit its 10 ms (docs/signing.md). A signed frame the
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

