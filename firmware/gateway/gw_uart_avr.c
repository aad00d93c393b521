/* ATmega328P USART0 (datasheet DS40002061, section 24), rings on its interrupts. */
#ifdef __AVR__

#include "gw_uart_avr.h"

#include <avr/interrupt.h>
#include <avr/io.h>

static volatile uint8_t rx_ring[GW_UART_RX_RING], tx_ring[GW_UART_TX_RING];
static volatile uint8_t rx_head, rx_tail, tx_head, tx_tail; /* head: next write */

void gw_uart_avr_init(uint32_t baud) {
    const uint32_t ubrr = (F_CPU + 4u * baud) / (8u * baud) - 1u;
    UBRR0H = (uint8_t)(ubrr >> 8);
    UBRR0L = (uint8_t)ubrr;
    UCSR0A = _BV(U2X0);
    UCSR0C = _BV(UCSZ01) | _BV(UCSZ00); /* 8N1 */
    UCSR0B = _BV(RXEN0) | _BV(TXEN0) | _BV(RXCIE0);
}

/* A byte lost here (overrun, framing error, full ring) breaks its frame, which the decoder
 * rejects and the host sees in host_bad_frames. */
ISR(USART_RX_vect) {
    const uint8_t framing_error = UCSR0A & _BV(FE0);
    const uint8_t c = UDR0; /* valid after an overrun (DOR0: the one before it was lost) */
    const uint8_t next = (uint8_t)((rx_head + 1u) & (GW_UART_RX_RING - 1u));
    if (framing_error || next == rx_tail) return;
    rx_ring[rx_head] = c;
    rx_head = next;
}

ISR(USART_UDRE_vect) {
    if (tx_tail == tx_head) {
        UCSR0B &= (uint8_t)~_BV(UDRIE0); /* drained */
        return;
    }
    UDR0 = tx_ring[tx_tail];
    tx_tail = (uint8_t)((tx_tail + 1u) & (GW_UART_TX_RING - 1u));
}

uint8_t gw_uart_avr_read(uint8_t *byte) {
    if (rx_tail == rx_head) return 0;
    *byte = rx_ring[rx_tail];
    rx_tail = (uint8_t)((rx_tail + 1u) & (GW_UART_RX_RING - 1u));
    return 1;
}

void gw_uart_avr_write(const uint8_t *data, uint8_t n) {
    for (uint8_t k = 0; k < n; ++k) {
        const uint8_t next = (uint8_t)((tx_head + 1u) & (GW_UART_TX_RING - 1u));
        while (next == tx_tail) {} /* full: the UDRE interrupt makes room */
        tx_ring[tx_head] = data[k];
        tx_head = next;
        UCSR0B |= _BV(UDRIE0);
    }
}

#else
typedef int gw_uart_avr_host_unit; /* ISO C: a translation unit must declare something */
#endif /* __AVR__ */
