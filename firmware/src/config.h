/* Build-wide constants of the module firmware. */
#ifndef MODUR_CONFIG_H
#define MODUR_CONFIG_H

#include <avr/wdt.h>

/* docs/protocol.md, section 1: 250000 baud divides 16 MHz exactly (UBRR 7, U2X). */
#define UART_BAUD 250000UL
#define TWI_FREQ_HZ 400000UL
/* A TWI transaction (at most 6 bytes, ~0.15 ms at 400 kHz) that has not finished
 * in this many microseconds is hung. READ_STATE gives up on the bus after two such
 * (sensors.c), so a hung bus costs ~1 ms of the 5 ms reply budget. */
#define TWI_TIMEOUT_US 500u
/* The watchdog resets a loop that has not come round in this time; the loop itself
 * never blocks longer than a few milliseconds. */
#define WATCHDOG_TIMEOUT WDTO_60MS

#endif
