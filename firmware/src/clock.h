/* Millisecond clock from Timer0 (CTC, 1 kHz) for the ATmega2560 at 16 MHz. */
#ifndef MODUR_CLOCK_H
#define MODUR_CLOCK_H

#include <stdint.h>

void clock_init(void);
/* Milliseconds since reset; wraps after 49.7 days (compare with subtraction). */
uint32_t clock_ms(void);
/* Microseconds since reset (4 us resolution); wraps after 71 minutes. */
uint32_t clock_us(void);

#endif
