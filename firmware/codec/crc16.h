/* CRC-16/CCITT-FALSE: polynomial 0x1021, initial value 0xFFFF, no reflection, no final xor.
 * Check value: crc16_ccitt_false("123456789", 9) == 0x29B1. */
#ifndef MODUR_CRC16_H
#define MODUR_CRC16_H

#include <stddef.h>
#include <stdint.h>

uint16_t crc16_ccitt_false(const uint8_t *data, size_t len);
/* Continue a running CRC over more bytes (start with 0xFFFF). */
uint16_t crc16_ccitt_false_update(uint16_t crc, const uint8_t *data, size_t len);

#endif
