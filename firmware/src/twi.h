/* TWI (I2C) master with a time limit on every bus step, so that a missing or
 * hung device can never stall the main loop (and so trip the watchdog). */
#ifndef MODUR_TWI_H
#define MODUR_TWI_H

#include <stdint.h>

typedef enum {
    TWI_OK = 0,
    TWI_NACK,    /* the device did not acknowledge its address or a byte */
    TWI_TIMEOUT, /* the TWI unit did not finish a step in time */
    TWI_BUS,     /* unexpected status (bus error, arbitration lost) */
} twi_result_t;

void twi_init(void);
/* Write len bytes to the 7-bit address addr, then STOP. */
twi_result_t twi_write(uint8_t addr, const uint8_t *data, uint8_t len);
/* Write reg, repeated START, read len bytes, STOP. */
twi_result_t twi_read_reg(uint8_t addr, uint8_t reg, uint8_t *data, uint8_t len);

#endif
