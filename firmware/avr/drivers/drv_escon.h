/*
 * ESCON 50/5 set values (maxon ESCON 50/5 hardware reference, "PWM set value" input): the
 * current setpoint is a PWM duty cycle on the drive's digital input 1, 10 % = -I_full,
 * 50 % = 0 A, 90 % = +I_full, linear in between; the drive is configured (ESCON Studio) with
 * that range and I_full = the boot table's current_limit_a. Digital input 2 is the enable
 * line (high = enabled).
 *
 * Pure: escon_duty maps a current to a compare value of a PWM counting 0..top, clamped to the
 * 10..90 % range (never outside it: the drive reads a duty out of range as a fault) and a NaN
 * to 0 A; escon_enabled says which core modes may drive the motors.
 */
#ifndef DRV_ESCON_H
#define DRV_ESCON_H

#include <stdint.h>

#define ESCON_DUTY_MIN 0.1f /* duty at -I_full */
#define ESCON_DUTY_MAX 0.9f /* duty at +I_full */

/* Compare value (0..top) for amps (A, + = forward torque) on a drive whose PWM range spans
 * -full_scale_a..+full_scale_a (A, > 0): round(top (0.5 + 0.4 amps / full_scale_a)), with
 * amps clamped to +-full_scale_a, and a NaN or a full_scale_a <= 0 read as 0 A. */
uint16_t escon_duty(float amps, float full_scale_a, uint16_t top);

/* The current (A) a compare value commands: the inverse of escon_duty, for telemetry and
 * tests. */
float escon_current(uint16_t duty, float full_scale_a, uint16_t top);

/* 1 when the enable lines go high in this rc_mode (ARMED, FAILSAFE: the failsafe brakes with
 * the motors), 0 otherwise (CALIBRATING, DISARMED, anything unknown). */
uint8_t escon_enabled(uint8_t mode);

#endif /* DRV_ESCON_H */
