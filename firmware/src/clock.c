#include "clock.h"

#include <avr/interrupt.h>
#include <avr/io.h>
#include <util/atomic.h>

static volatile uint32_t g_ms;

ISR(TIMER0_COMPA_vect) { g_ms++; }

void clock_init(void)
{
    /* 16 MHz / 64 = 250 kHz; 250 counts = 1 ms. */
    TCCR0A = _BV(WGM01);
    TCCR0B = _BV(CS01) | _BV(CS00);
    OCR0A = 249;
    TIMSK0 = _BV(OCIE0A);
}

uint32_t clock_ms(void)
{
    uint32_t ms;
    ATOMIC_BLOCK(ATOMIC_RESTORESTATE) { ms = g_ms; }
    return ms;
}

uint32_t clock_us(void)
{
    uint32_t ms;
    uint8_t count, pending;
    ATOMIC_BLOCK(ATOMIC_RESTORESTATE)
    {
        ms = g_ms;
        count = TCNT0;
        /* A compare match not yet serviced: the count has already wrapped. */
        pending = (TIFR0 & _BV(OCF0A)) != 0;
        if (pending && count < 249u)
            ms++;
    }
    return ms * 1000u + (uint32_t)count * 4u; /* 4 us per count */
}
