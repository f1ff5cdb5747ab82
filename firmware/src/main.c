/* MODUR module firmware for the Arduino Mega2560 (ATmega2560, 16 MHz), on avr-libc.
 *
 * One loop, no blocking waits longer than a bus transaction: feed the watchdog,
 * take received bytes through the frame receiver into the protocol (one frame per
 * pass at most), then the timed work (the 100 Hz tracker, motor limits, connector
 * phases, the dead-man, EEPROM writes), then sleep until the next interrupt (the
 * 1 kHz tick or a received byte). */
#include <avr/interrupt.h>
#include <avr/io.h>
#include <avr/sleep.h>
#include <avr/wdt.h>

#include "clock.h"
#include "config.h"
#include "connectors.h"
#include "device.h"
#include "frame.h"
#include "ident.h"
#include "motors.h"
#include "twi.h"
#include "uart.h"

#define RX_BYTES_PER_PASS 80u /* more than one whole frame */

static void idle_until_interrupt(void)
{
    /* Sleep only if nothing arrived since the last look: the interrupt that would
     * wake us is then guaranteed to come after sleep_cpu (sei takes effect one
     * instruction late). */
    set_sleep_mode(SLEEP_MODE_IDLE);
    cli();
    if (!uart_pending()) {
        sleep_enable();
        sei();
        sleep_cpu();
        sleep_disable();
    }
    sei();
}

int main(void)
{
    motors_init(); /* relays released before anything else */
    connectors_init();
    clock_init();
    uart_init(UART_BAUD);
    twi_init();
    sei();
    wdt_enable(WATCHDOG_TIMEOUT);
    device_init(clock_ms());

    frame_rx_t rx;
    frame_t frame;
    frame_rx_init(&rx);
    for (;;) {
        wdt_reset();
        /* Bounded work per pass: at most one frame, and only while the transmit
         * ring has room for its reply (so the reply never waits for the wire).
         * Back-to-back frames then wait in the receive ring, one per pass, and
         * the watchdog is fed between them. */
        for (uint8_t n = 0; n < RX_BYTES_PER_PASS && uart_tx_free() > 2u * WIRE_MAX; n++) {
            int16_t byte = uart_read();
            if (byte < 0)
                break;
            if (frame_rx_feed(&rx, (uint8_t)byte, &frame) == RX_FRAME) {
                device_frame(&frame, clock_ms());
                break;
            }
        }
        uint32_t now = clock_ms();
        motors_tick(now);
        connectors_tick(now);
        device_tick(now);
        ident_tick();
        idle_until_interrupt();
    }
}
