/*
 * ATmega2560 SPI master behind an spi_bus, wired for the NRF24L01+ module:
 *   SCK pin 52 (PB1), MOSI pin 51 (PB2), MISO pin 50 (PB3), CSN pin 53 (PB0, the hardware SS:
 *   an output, so the SPI stays master), CE pin 49 (PL0); IRQ not connected (polled).
 * Mode 0, MSB first, F_CPU / 2 = 8 MHz (the nRF24L01+ takes up to 10 MHz). The module runs on
 * 3.3 V (its inputs are 5 V tolerant) with 10 uF across VCC/GND at the module.
 */
#ifndef DRV_SPI_AVR_H
#define DRV_SPI_AVR_H

#include "drv_bus.h"

/* Pins and SPI set up, CSN high, CE low; bus filled with the functions. */
void spi_avr_init(spi_bus *bus);

#endif /* DRV_SPI_AVR_H */
