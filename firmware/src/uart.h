/* UART0, interrupt driven, with receive and transmit rings. */
#ifndef MODUR_UART_H
#define MODUR_UART_H

#include <stdint.h>

void uart_init(uint32_t baud);
/* Next received byte, or -1 if none. */
int16_t uart_read(void);
/* 1 if a received byte waits (call with interrupts off for a race-free check). */
uint8_t uart_pending(void);
/* Queue bytes for sending; blocks (feeding nothing) while the ring is full. */
void uart_write(const uint8_t *data, uint16_t len);
/* Bytes lost because the receive ring was full since the last call. */
/* Bytes lost on receipt since reset (framing or overrun errors, full ring); saturates. */
uint16_t uart_overruns(void);
/* Bytes the transmit ring can take now without waiting. */
uint16_t uart_tx_free(void);

#endif
