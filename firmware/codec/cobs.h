/* Consistent Overhead Byte Stuffing: the encoded bytes contain no zero, so a zero
 * byte can delimit frames on the wire. The delimiter is not part of these functions. */
#ifndef MODUR_COBS_H
#define MODUR_COBS_H

#include <stddef.h>
#include <stdint.h>

/* Largest encoding of n input bytes: one code byte per started run of 254. */
#define COBS_MAX_ENCODED(n) ((n) + (n) / 254u + 1u)

/* Encode src[0..len) into dst (room for COBS_MAX_ENCODED(len)); returns the length. */
size_t cobs_encode(const uint8_t *src, size_t len, uint8_t *dst);
/* Decode src[0..len) into dst (room for len bytes). Returns the decoded length, or
 * -1 if the input holds a zero byte, a code runs past the end, or dst_cap is too small. */
long cobs_decode(const uint8_t *src, size_t len, uint8_t *dst, size_t dst_cap);

#endif
