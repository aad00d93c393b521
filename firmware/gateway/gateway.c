/* spherebench USB radio gateway firmware: an Arduino Nano / Uno (ATmega328P, 16 MHz) with an
 * nRF24L01+ relays NRF24 payloads between the ground PC (USB serial, the framing of
 * docs/gateway.md) and the rover. The loop is gateway_core.c; this file is the board.
 *
 * Wiring: NRF24 CE -> D9 (PB1), CSN -> D10 (PB2), SCK -> D13, MOSI -> D11, MISO -> D12
 * (drv_spi_avr.c), 3.3 V with 10 uF across VCC/GND at the module; IRQ not connected. The host
 * on USART0 (D0/D1, the USB-serial chip) at GW_BAUD. Timer0: the 1 ms clock.
 *
 * Build and flash: firmware/gateway/Makefile (`make -C firmware/gateway avr`, build/gateway.hex)
 * and docs/gateway.md.
 */
#include <avr/interrupt.h>
#include <avr/io.h>
#include <util/atomic.h>
#include <util/delay.h>

#include "drv_spi_avr.h"
#include "gateway_core.h"
#include "gw_uart_avr.h"

#ifndef GW_BAUD
#define GW_BAUD 115200UL /* serial:PORT@BAUD on the host; 500000 for the full 250 kbps rate */
#endif

static volatile uint32_t clock_ms;

ISR(TIMER0_COMPA_vect) { clock_ms++; }

/* Timer0 CTC (WGM01), clk/64, OCR0A 249: 16 MHz / 64 / 250 = 1 kHz. */
static void clock_init(void) {
    TCCR0A = _BV(WGM01);
    OCR0A = (uint8_t)(F_CPU / 64u / 1000u - 1u);
    TIMSK0 = _BV(OCIE0A);
    TCCR0B = _BV(CS01) | _BV(CS00);
}

static uint32_t now_ms(void) {
    uint32_t t;
    ATOMIC_BLOCK(ATOMIC_RESTORESTATE) { t = clock_ms; }
    return t;
}

static void uart_sink(void *ctx, const uint8_t *data, uint8_t n) {
    (void)ctx;
    gw_uart_avr_write(data, n);
}

static gw_core gateway; /* static: 2 KB of RAM, no room to put it on the stack */

int main(void) {
    spi_bus spi;
    gw_uart_avr_init(GW_BAUD);
    clock_init();
    spi_avr_init(&spi);
    sei();
    _delay_ms(100); /* the nRF24L01+'s power-on reset (Tpor) */
    const gw_sink sink = {0, uart_sink};
    gw_core_init(&gateway, &spi, sink, now_ms());
    for (;;) {
        uint8_t byte;
        while (gw_uart_avr_read(&byte)) gw_core_host_byte(&gateway, byte);
        gw_core_step(&gateway, now_ms());
    }
}
