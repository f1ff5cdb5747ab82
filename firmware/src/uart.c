#include "uart.h"

#include <avr/interrupt.h>
#include <avr/io.h>
#include <util/atomic.h>

/* Power-of-two rings so that the index wraps with a mask. */
#define RX_SIZE 256u
#define TX_SIZE 256u

static volatile uint8_t rx_buf[RX_SIZE];
static volatile uint8_t rx_head, rx_tail; /* 8-bit indices: RX_SIZE is 256 */
static volatile uint8_t tx_buf[TX_SIZE];
static volatile uint8_t tx_head, tx_tail;
static volatile uint16_t rx_overruns;

static void count_overrun(void)
{
    if (rx_overruns != 0xFFFFu)
        rx_overruns++;
}

ISR(USART0_RX_vect)
{
    uint8_t status = UCSR0A;
    uint8_t byte = UDR0;
    uint8_t next = (uint8_t)(rx_head + 1u);
    if (status & (_BV(FE0) | _BV(DOR0)))
        count_overrun();
    if (next == rx_tail) {
        count_overrun();
        return;
    }
    rx_buf[rx_head] = byte;
    rx_head = next;
}

ISR(USART0_UDRE_vect)
{
    if (tx_head == tx_tail) {
        UCSR0B &= (uint8_t)~_BV(UDRIE0);
        return;
    }
    UDR0 = tx_buf[tx_tail];
    tx_tail = (uint8_t)(tx_tail + 1u);
}

void uart_init(uint32_t baud)
{
    /* Double speed (U2X): 250000 baud is UBRR 7, exact at 16 MHz. */
    uint16_t ubrr = (uint16_t)((F_CPU / 8u + baud / 2u) / baud - 1u);
    /* U2X before UBRR: the chip does not care, but simavr derives the byte time
     * when UBRR is written and would otherwise simulate half the baud rate. */
    UCSR0A = _BV(U2X0);
    UBRR0H = (uint8_t)(ubrr >> 8);
    UBRR0L = (uint8_t)ubrr;
    UCSR0C = _BV(UCSZ01) | _BV(UCSZ00); /* 8N1 */
    UCSR0B = _BV(RXEN0) | _BV(TXEN0) | _BV(RXCIE0);
}

int16_t uart_read(void)
{
    int16_t byte = -1;
    ATOMIC_BLOCK(ATOMIC_RESTORESTATE)
    {
        if (rx_head != rx_tail) {
            byte = rx_buf[rx_tail];
            rx_tail = (uint8_t)(rx_tail + 1u);
        }
    }
    return byte;
}

uint8_t uart_pending(void) { return rx_head != rx_tail; }

void uart_write(const uint8_t *data, uint16_t len)
{
    for (uint16_t i = 0; i < len; i++) {
        uint8_t next = (uint8_t)(tx_head + 1u);
        while (next == tx_tail) {
            /* ring full: the UDRE interrupt drains it (a full ring is at most
             * 256 byte times, 10 ms at 250000 baud, well inside the watchdog) */
        }
        tx_buf[tx_head] = data[i];
        ATOMIC_BLOCK(ATOMIC_RESTORESTATE)
        {
            tx_head = next;
            UCSR0B |= _BV(UDRIE0);
        }
    }
}

uint16_t uart_overruns(void)
{
    uint16_t n;
    ATOMIC_BLOCK(ATOMIC_RESTORESTATE) { n = rx_overruns; }
    return n;
}

uint16_t uart_tx_free(void)
{
    uint8_t used;
    ATOMIC_BLOCK(ATOMIC_RESTORESTATE) { used = (uint8_t)(tx_head - tx_tail); }
    return (uint16_t)(TX_SIZE - 1u - used);
}
