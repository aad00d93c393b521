/*
 * ATmega2560 TWI (I2C master) behind an i2c_bus: pins 20 (SDA, PD1) and 21 (SCL, PD0),
 * 400 kHz at 16 MHz, polled (no interrupt), every wait bounded so a stuck bus returns
 * DRV_ERR_BUS instead of hanging the control loop. The Mega 2560 Rev3 board pulls SDA and SCL
 * up to 5 V (10 kOhm); the IMUs are GY-521-class breakouts (own 3.3 V regulator and pull-ups).
 */
#ifndef DRV_TWI_AVR_H
#define DRV_TWI_AVR_H

#include "drv_bus.h"

/* Set up the TWI at 400 kHz and fill bus with its functions. */
void twi_avr_init(i2c_bus *bus);

/* TWI bus faults seen since boot (timeouts, arbitration lost, unexpected status). */
uint16_t twi_avr_faults(void);

#endif /* DRV_TWI_AVR_H */
