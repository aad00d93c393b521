/* ESCON set values, pure part. */
#include "drv_escon.h"

#include "rover_core.h"

uint16_t escon_duty(float amps, float full_scale_a, uint16_t top) {
    float x = 0.0f;
    /* written so that NaN fails every comparison and stays at 0 A */
    if (full_scale_a > 0.0f && amps == amps) {
        x = amps / full_scale_a;
        if (x < -1.0f) x = -1.0f;
        if (x > 1.0f) x = 1.0f;
        if (!(x == x)) x = 0.0f; /* inf / inf */
    }
    const float duty = 0.5f * (ESCON_DUTY_MIN + ESCON_DUTY_MAX) +
                       0.5f * (ESCON_DUTY_MAX - ESCON_DUTY_MIN) * x;
    return (uint16_t)(duty * (float)top + 0.5f);
}

float escon_current(uint16_t duty, float full_scale_a, uint16_t top) {
    const float d = (float)duty / (float)top;
    const float mid = 0.5f * (ESCON_DUTY_MIN + ESCON_DUTY_MAX);
    return (d - mid) / (0.5f * (ESCON_DUTY_MAX - ESCON_DUTY_MIN)) * full_scale_a;
}

uint8_t escon_enabled(uint8_t mode) {
    /* calibrating: the core holds both joints so the rover rests as one rigid body */
    return (uint8_t)(mode == RC_MODE_ARMED || mode == RC_MODE_FAILSAFE ||
                     mode == RC_MODE_CALIBRATING);
}
