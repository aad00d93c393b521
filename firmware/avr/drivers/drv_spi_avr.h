/*
 * ATmega SPI master behind an spi_bus, wired for the NRF24L01+ module. Pins by MCU:
 *   ATmega2560 (Arduino Mega, the rover): SCK pin 52 (PB1), MOSI 51 (PB2), MISO 50 (PB3),
 *     CSN 53 (PB0, the hardware SS), CE 49 (PL0);
 *   ATmega328P (Arduino Nano / Uno, the USB radio gateway): SCK D13 (PB5), MOSI D11 (PB3),
 *     MISO D12 (PB4), CSN D10 (PB2, the hardware SS), CE D9 (PB1).
 * CSN is the hardware SS pin on both: an output, so the SPI stays master. IRQ not connected
 * (polled). Mode 0, MSB first, F_CPU / 2 = 8 MHz (the nRF24L01+ takes up to 10 MHz). The module
 * runs on 3.3 V (its inputs are 5 V tolerant) with 10 uF across VCC/GND at the module.
 */
#ifndef DRV_SPI_AVR_H
#define DRV_SPI_AVR_H

#include "drv_bus.h"

/* Pins and SPI set up, CSN high, CE low; bus filled with the functions. */
void spi_avr_init(spi_bus *bus);

#endif /* DRV_SPI_AVR_H */
