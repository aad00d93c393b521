/* Control tick accounting, pure part. */
#include "drv_tick.h"

void tick_account_init(tick_account *a, uint16_t counter) {
    a->ticks = a->overruns = a->skipped = a->periods = 0;
    a->seen = counter;
    a->pad = 0;
}

uint8_t tick_due(const tick_account *a, uint16_t counter) { return counter != a->seen; }

uint16_t tick_account_begin(tick_account *a, uint16_t counter) {
    const uint16_t n = (uint16_t)(counter - a->seen); /* modulo 2^16 */
    if (n == 0u) return 0u;
    a->seen = counter;
    a->ticks++;
    a->periods += n;
    a->skipped += (uint32_t)(n - 1u);
    return n;
}

uint8_t tick_account_end(tick_account *a, uint16_t counter) {
    if (counter == a->seen) return 0u;
    a->overruns++;
    return 1u;
}

uint32_t tick_time_us(const tick_account *a, uint32_t period_us) {
    return a->periods * period_us; /* unsigned: wraps modulo 2^32 */
}
