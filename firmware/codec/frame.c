#include "frame.h"

#include <string.h>

#include "cobs.h"
#include "crc16.h"

void frame_rx_init(frame_rx_t *rx)
{
    rx->len = 0;
    rx->overflow = 0;
}

static rx_result_t decode(const uint8_t *enc, uint8_t len, frame_t *out)
{
    uint8_t body[ENCODED_MAX];
    long n = cobs_decode(enc, len, body, sizeof body);
    if (n < 0)
        return RX_ERR_COBS;
    if (n < (long)BODY_MIN || n > (long)BODY_MAX)
        return RX_ERR_LENGTH;
    /* LSB first on the wire (docs/protocol.md, section 2). */
    uint16_t sent = (uint16_t)(body[n - 2] | ((uint16_t)body[n - 1] << 8));
    if (crc16_ccitt_false(body, (size_t)n - 2u) != sent)
        return RX_ERR_CRC;
    out->version = body[0];
    out->seq = body[1];
    out->type = body[2];
    out->len = (uint8_t)(n - (long)BODY_MIN);
    memcpy(out->payload, body + 3, out->len);
    return RX_FRAME;
}

rx_result_t frame_rx_feed(frame_rx_t *rx, uint8_t byte, frame_t *out)
{
    if (byte != 0) {
        if (rx->overflow)
            return RX_NONE;
        if (rx->len == ENCODED_MAX) {
            rx->overflow = 1;
            rx->len = 0;
            return RX_NONE;
        }
        rx->buf[rx->len++] = byte;
        return RX_NONE;
    }
    rx_result_t result;
    if (rx->overflow)
        result = RX_ERR_OVERFLOW;
    else if (rx->len == 0)
        result = RX_EMPTY;
    else
        result = decode(rx->buf, rx->len, out);
    frame_rx_init(rx);
    return result;
}

size_t frame_encode(uint8_t seq, uint8_t type, const uint8_t *payload, size_t len, uint8_t *out)
{
    if (len > PAYLOAD_MAX)
        return 0;
    uint8_t body[BODY_MAX];
    body[0] = PROTO_VERSION;
    body[1] = seq;
    body[2] = type;
    if (len)
        memcpy(body + 3, payload, len);
    uint16_t crc = crc16_ccitt_false(body, len + 3u);
    body[len + 3u] = (uint8_t)(crc & 0xFFu);
    body[len + 4u] = (uint8_t)(crc >> 8);
    size_t n = cobs_encode(body, len + BODY_MIN, out);
    out[n] = 0;
    return n + 1u;
}
