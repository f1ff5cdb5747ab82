#include "crc16.h"

uint16_t crc16_ccitt_false_update(uint16_t crc, const uint8_t *data, size_t len)
{
    /* Bitwise: 8 shifts per byte cost ~100 cycles on the AVR, far below the
     * 87 us a byte takes on the wire at 115200 baud, and no 512-byte table. */
    for (size_t i = 0; i < len; i++) {
        crc ^= (uint16_t)((uint16_t)data[i] << 8);
        for (uint8_t bit = 0; bit < 8; bit++)
            crc = (crc & 0x8000u) ? (uint16_t)((crc << 1) ^ 0x1021u) : (uint16_t)(crc << 1);
    }
    return crc;
}

uint16_t crc16_ccitt_false(const uint8_t *data, size_t len)
{
    return crc16_ccitt_false_update(0xFFFFu, data, len);
}
