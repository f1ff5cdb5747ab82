/* Frames on the wire: COBS(version | seq | type | payload | CRC-16 LSB first) 0x00.
 * Sans-I/O: the receiver consumes bytes one at a time; the encoder fills a buffer. */
#ifndef MODUR_FRAME_H
#define MODUR_FRAME_H

#include <stddef.h>
#include <stdint.h>

#include "protocol.h"

#define WIRE_MAX (ENCODED_MAX + 1u) /* with the delimiter */

typedef struct {
    uint8_t version, seq, type;
    uint8_t len;
    uint8_t payload[PAYLOAD_MAX];
} frame_t;

typedef enum {
    RX_NONE = 0,     /* byte consumed, no frame ended */
    RX_FRAME,        /* a frame with good COBS, size and CRC (any version) */
    RX_EMPTY,        /* a delimiter with nothing before it: ignored */
    RX_ERR_OVERFLOW, /* more than ENCODED_MAX bytes without a delimiter */
    RX_ERR_COBS,
    RX_ERR_LENGTH,
    RX_ERR_CRC,
} rx_result_t;

typedef struct {
    uint8_t buf[ENCODED_MAX];
    uint8_t len;
    uint8_t overflow;
} frame_rx_t;

void frame_rx_init(frame_rx_t *rx);
/* Consume one byte; on RX_FRAME, *out holds the frame. */
rx_result_t frame_rx_feed(frame_rx_t *rx, uint8_t byte, frame_t *out);

/* Encode a frame with version PROTO_VERSION, delimiter included, into out
 * (WIRE_MAX bytes). Returns the wire length, or 0 if len > PAYLOAD_MAX. */
size_t frame_encode(uint8_t seq, uint8_t type, const uint8_t *payload, size_t len, uint8_t *out);

#endif
