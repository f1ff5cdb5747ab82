#include "twi.h"

#include <avr/interrupt.h>
#include <avr/io.h>
#include <util/twi.h>

#include "clock.h"
#include "config.h"

/* Interrupt driven, like the Arduino Wire library: the ISR walks one transaction
 * and the caller waits for it with a time limit. Polling TWINT instead would also
 * work on the chip, but simavr 1.6 leaves TWINT set after software writes a one
 * to it, so a polling master there reads stale status codes. */

#define TWCR_GO (_BV(TWINT) | _BV(TWEN) | _BV(TWIE))

static volatile uint8_t t_sla;        /* SLA+W of the transaction */
static const uint8_t *volatile t_wbuf;
static volatile uint8_t t_wlen, t_widx;
static uint8_t *volatile t_rbuf;
static volatile uint8_t t_rlen, t_ridx;
static volatile uint8_t t_busy;
static volatile twi_result_t t_result;

static void finish(twi_result_t result)
{
    t_result = result;
    TWCR = _BV(TWINT) | _BV(TWEN) | _BV(TWSTO);
    t_busy = 0;
}

static void read_next(void)
{
    /* ACK every byte but the last, so the device stops driving the bus after it. */
    TWCR = (uint8_t)((t_ridx + 1u < t_rlen) ? (TWCR_GO | _BV(TWEA)) : TWCR_GO);
}

ISR(TWI_vect)
{
    switch (TW_STATUS) {
    case TW_START:
        TWDR = (t_wlen > 0 || t_rlen == 0) ? t_sla : (uint8_t)(t_sla | 1u);
        TWCR = TWCR_GO;
        break;
    case TW_REP_START:
        TWDR = (uint8_t)(t_sla | 1u);
        TWCR = TWCR_GO;
        break;
    case TW_MT_SLA_ACK:
    case TW_MT_DATA_ACK: /* simavr 1.6 also reports an acknowledged SLA+W as this */
        if (t_widx < t_wlen) {
            TWDR = t_wbuf[t_widx++];
            TWCR = TWCR_GO;
        } else if (t_rlen > 0) {
            TWCR = TWCR_GO | _BV(TWSTA);
        } else {
            finish(TWI_OK);
        }
        break;
    case TW_MR_SLA_ACK:
        read_next();
        break;
    case TW_MR_DATA_ACK:
        t_rbuf[t_ridx++] = TWDR;
        read_next();
        break;
    case TW_MR_DATA_NACK:
        t_rbuf[t_ridx++] = TWDR;
        finish(TWI_OK);
        break;
    case TW_MT_SLA_NACK:
    case TW_MR_SLA_NACK:
    case TW_MT_DATA_NACK:
        finish(TWI_NACK);
        break;
    default: /* bus error, arbitration lost */
        finish(TWI_BUS);
        break;
    }
}

void twi_init(void)
{
    TWSR = 0; /* prescaler 1 */
    TWBR = (uint8_t)((F_CPU / TWI_FREQ_HZ - 16u) / 2u);
    TWCR = _BV(TWEN);
}

static twi_result_t run(uint8_t addr, const uint8_t *w, uint8_t wlen, uint8_t *r, uint8_t rlen)
{
    t_sla = (uint8_t)(addr << 1);
    t_wbuf = w;
    t_wlen = wlen;
    t_widx = 0;
    t_rbuf = r;
    t_rlen = rlen;
    t_ridx = 0;
    t_result = TWI_TIMEOUT;
    t_busy = 1;
    TWCR = TWCR_GO | _BV(TWSTA);
    uint32_t t0 = clock_us();
    while (t_busy) {
        if (clock_us() - t0 > TWI_TIMEOUT_US) {
            TWCR = 0; /* drop the transaction and release the pins */
            t_busy = 0;
            twi_init();
            return TWI_TIMEOUT;
        }
    }
    return t_result;
}

twi_result_t twi_write(uint8_t addr, const uint8_t *data, uint8_t len)
{
    return run(addr, data, len, 0, 0);
}

twi_result_t twi_read_reg(uint8_t addr, uint8_t reg, uint8_t *data, uint8_t len)
{
    uint8_t ptr = reg;
    return run(addr, &ptr, 1, data, len);
}
