/*
 * Fixed-rate control tick: a hardware timer interrupt advances a free-running counter every
 * period (drv_tick_avr.c: 10 ms); the main loop waits for it to move, does one tick's work and
 * accounts for the time it took.
 *
 * Pure: tick_account turns snapshots of that counter into the loop's bookkeeping:
 *   overruns: ticks whose work was not finished when the next tick fired (the counter had
 *             moved again by tick_account_end);
 *   skipped:  periods that passed without a tick of their own (more than one count between
 *             two tick_account_begin calls): the rover ran slower than its tick for a while.
 * Counter snapshots are uint16_t and may wrap: only differences are used.
 */
#ifndef DRV_TICK_H
#define DRV_TICK_H

#include <stdint.h>

typedef struct {
    uint32_t ticks;    /* ticks run (tick_account_begin calls that saw the counter move) */
    uint32_t overruns; /* ticks whose work outlasted the period */
    uint32_t skipped;  /* periods without a tick of their own */
    uint32_t periods;  /* periods since init, counting skipped ones (the time base) */
    uint16_t seen;     /* the counter as the last tick_account_begin took it */
    uint16_t pad;
} tick_account;

/* Start accounting from the counter's present value. */
void tick_account_init(tick_account *a, uint16_t counter);

/* 1 when the counter moved since the last tick began: a tick is due. */
uint8_t tick_due(const tick_account *a, uint16_t counter);

/* A tick begins with the counter at this value: returns the periods elapsed since the last one
 * (0: none, the call is early and nothing is counted; 1: on time; n > 1: n - 1 skipped). */
uint16_t tick_account_begin(tick_account *a, uint16_t counter);

/* The tick's work ended with the counter at this value: returns 1 (and counts an overrun)
 * when the counter has moved since tick_account_begin, i.e. the next period already began. */
uint8_t tick_account_end(tick_account *a, uint16_t counter);

/* The tick's time, us since init, wrapping modulo 2^32 like rc_inputs.t_us: periods times
 * period_us, jitter free. */
uint32_t tick_time_us(const tick_account *a, uint32_t period_us);

#endif /* DRV_TICK_H */
