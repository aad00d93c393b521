/* ATmega328P USART0 for the USB radio gateway: D0 (RXD) / D1 (TXD), wired to the Nano's or
 * Uno's USB-serial chip (CH340, FTDI FT232RL, ATmega16U2). 8N1, double speed (U2X0), both
 * directions through interrupt-driven rings, so the loop keeps serving the radio while a frame
 * drains at the line's rate. */
#ifndef GW_UART_AVR_H
#define GW_UART_AVR_H

#include <stdint.h>

#define GW_UART_RX_RING 64u  /* host -> gateway; a power of two */
#define GW_UART_TX_RING 128u /* gateway -> host: three full PAYLOAD frames; a power of two */

/* USART0 at baud (bit/s) from the F_CPU clock: UBRR0 = round(F_CPU / (8 baud)) - 1.
 * 115200: UBRR0 16, +2.1 % (the Arduino core's setting, within every USB chip's tolerance);
 * 500000: UBRR0 3, exact. Interrupts on once the caller enables them (sei). */
void gw_uart_avr_init(uint32_t baud);

/* The next received byte into *byte: 1, or 0 when none waits. */
uint8_t gw_uart_avr_read(uint8_t *byte);

/* Queue data[0..n) for sending; waits while the TX ring is full (never drops). */
void gw_uart_avr_write(const uint8_t *data, uint8_t n);

#endif /* GW_UART_AVR_H */
