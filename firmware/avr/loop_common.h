/* What the Mega harness's two programs share (included once by each: avr/main.c, the flight
 * loop; avr/bench_main.c, the cost bench): the core's and the link's state, the Timer1 time
 * base, the radio port (UART0/UART1 or the NRF24L01+) as two byte rings, and the ring side of
 * rc_link_rx / rc_link_tx. Each program defines link_rx and link_tx. */
#ifndef LOOP_COMMON_H
#define LOOP_COMMON_H

#include <avr/interrupt.h>
#include <avr/io.h>
#include <math.h>
#include <stdint.h>
#include <string.h>

#include "rover_core.h"
#include "rover_link.h"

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
         * check budget is checked now, not when the next bytes come (docs/signing.md) */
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

#endif /* LOOP_COMMON_H */
