/* MCP2515 on the ATmega2560 SPI (datasheet 2549Q section 21) with its INT on INT5 (section 15:
 * EICRB ISC51:50 = 00, the low level). */
#if defined(__AVR__) && defined(__AVR_ATmega2560__)

#include "drv_mcp2515_avr.h"

#include <avr/io.h>

#include "drv_spi_avr.h"

#define CS_CAN _BV(PL1) /* pin 48 */
#define INT_CAN _BV(PE5) /* pin 3, INT5 */

static spi_bus can;
static mcp2515_stats stats;
static mcp2515_avr_order_fn order_fn;
static mcp2515_frame *ring;
static uint8_t ring_mask; /* ring_len - 1 */
static volatile uint8_t ring_head; /* written by the ISR only */
static volatile uint8_t ring_tail; /* written by the main loop only */
static volatile uint16_t ring_lost;

static void cs_select(void *ctx, uint8_t active) {
    (void)ctx;
    if (active) {
        PORTL &= (uint8_t)~CS_CAN;
    } else {
        PORTL |= CS_CAN;
    }
}

static void no_ce(void *ctx, uint8_t high) {
    (void)ctx;
    (void)high;
}

/* INT5 masked for a main-loop transaction; returns the previous mask bit. */
static uint8_t int_off(void) {
    const uint8_t was = EIMSK & _BV(INT5);
    EIMSK &= (uint8_t)~_BV(INT5);
    return was;
}

static void int_restore(uint8_t was) { EIMSK |= was; }

int mcp2515_avr_init(const mcp2515_config *c, mcp2515_avr_order_fn order, mcp2515_frame *buf,
                     uint8_t ring_len) {
    EIMSK &= (uint8_t)~_BV(INT5);
    if (ring_len < 2u || ring_len > 128u || (ring_len & (ring_len - 1u)) != 0u)
        return DRV_ERR_DEVICE;
    ring = buf;
    ring_mask = (uint8_t)(ring_len - 1u);
    ring_head = ring_tail = 0;
    PORTL |= CS_CAN; /* CS high (idle) before the pin drives */
    DDRL |= CS_CAN;
    DDRE &= (uint8_t)~INT_CAN;
    PORTE |= INT_CAN; /* pull-up: a missing module reads as no interrupt */
    spi_bus base;
    spi_avr_init(&base);
    can.ctx = 0;
    can.select = cs_select;
    can.transfer = base.transfer;
    can.ce = no_ce;
    can.delay_us = base.delay_us;
    order_fn = order;
    if (mcp2515_init(&can, c) != DRV_OK) return DRV_ERR_DEVICE;
    EICRB &= (uint8_t)~(_BV(ISC51) | _BV(ISC50)); /* low level */
    EIFR = _BV(INTF5);
    EIMSK |= _BV(INT5);
    return DRV_OK;
}

void mcp2515_avr_service(void) {
    mcp2515_frame f[2];
    const uint8_t n = mcp2515_receive(&can, f, &stats);
    if (order_fn) order_fn(f, n);
    for (uint8_t k = 0; k < n; ++k) {
        const uint8_t head = ring_head;
        if ((uint8_t)(head - ring_tail) > ring_mask) {
            ++ring_lost;
            continue;
        }
        ring[head & (ring_mask)] = f[k];
        ring_head = (uint8_t)(head + 1u);
    }
}

uint8_t mcp2515_avr_pop(mcp2515_frame *f) {
    const uint8_t tail = ring_tail;
    if (tail == ring_head) return 0;
    *f = ring[tail & (ring_mask)];
    ring_tail = (uint8_t)(tail + 1u); /* only now may the ISR reuse the slot */
    return 1;
}

int mcp2515_avr_send(uint8_t txb, const mcp2515_frame *f) {
    const uint8_t was = int_off();
    const int r = mcp2515_send(&can, txb, f, &stats);
    int_restore(was);
    return r;
}

void mcp2515_avr_poll_errors(void) {
    const uint8_t was = int_off();
    mcp2515_poll_errors(&can, &stats);
    int_restore(was);
}

const mcp2515_stats *mcp2515_avr_stats(void) { return &stats; }

uint16_t mcp2515_avr_ring_lost(void) {
    const uint8_t was = int_off();
    const uint16_t n = ring_lost;
    int_restore(was);
    return n;
}

#else
typedef int drv_mcp2515_avr_host_unit; /* ISO C: a translation unit must declare something */
#endif /* __AVR__ && __AVR_ATmega2560__ */
