#include "wire.h"

#include <string.h>

static uint16_t get16(const uint8_t *p) { return (uint16_t)(p[0] | ((uint16_t)p[1] << 8)); }

static uint8_t *put16(uint8_t *p, uint16_t v)
{
    p[0] = (uint8_t)(v & 0xFFu);
    p[1] = (uint8_t)(v >> 8);
    return p + 2;
}

uint8_t wire_id_chars_ok(const char *id, uint8_t len)
{
    for (uint8_t i = 0; i < len; i++) {
        char c = id[i];
        int ok = (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9') ||
                 c == '_' || c == '-';
        if (!ok)
            return 0;
    }
    return 1;
}

static uint8_t parse_drive(const uint8_t *p, drive_cmd_t *d)
{
    for (uint8_t i = 0; i < SLG_COUNT; i++) {
        uint8_t dir = p[3u * i];
        uint16_t ms = get16(p + 3u * i + 1u);
        if (dir > DIR_CONTRACT)
            return NACK_BAD_VALUE;
        if (dir == DIR_OFF ? ms != 0 : (ms < 1u || ms > MAX_DRIVE_MS))
            return NACK_BAD_VALUE;
        d->dir[i] = dir;
        d->duration_ms[i] = ms;
    }
    return NACK_NONE;
}

static uint8_t parse_connector(const uint8_t *p, connector_cmd_t *c)
{
    c->connector = p[0];
    c->action = p[1];
    c->t1_ms = get16(p + 2);
    c->t2_ms = get16(p + 4);
    c->t3_ms = get16(p + 6);
    if (c->connector >= CONNECTOR_COUNT || c->action > CONN_RELEASE)
        return NACK_BAD_VALUE;
    if (c->t1_ms > MAX_CONNECTOR_PHASE_MS || c->t2_ms > MAX_CONNECTOR_PHASE_MS ||
        c->t3_ms > MAX_CONNECTOR_PHASE_MS)
        return NACK_BAD_VALUE;
    uint8_t any = (c->t1_ms | c->t2_ms | c->t3_ms) != 0;
    if (c->action == CONN_ABORT && any)
        return NACK_BAD_VALUE;
    if (c->action == CONN_LOCK && !any)
        return NACK_BAD_VALUE;
    if (c->action == CONN_RELEASE && (c->t1_ms == 0 || c->t2_ms || c->t3_ms))
        return NACK_BAD_VALUE;
    return NACK_NONE;
}

static uint32_t get32(const uint8_t *p)
{
    return (uint32_t)get16(p) | ((uint32_t)get16(p + 2) << 16);
}

static uint8_t parse_segment(const uint8_t *p, segment_t *s)
{
    s->id = get16(p);
    s->t0_ms = get32(p + 2);
    s->t1_ms = get32(p + 6);
    s->mask = p[10];
    if (s->t1_ms <= s->t0_ms || s->mask == 0 || (s->mask & 0xC0u))
        return NACK_BAD_VALUE;
    for (uint8_t i = 0; i < SLG_COUNT; i++) {
        s->target[i] = get16(p + 11 + 2u * i);
        if (s->target[i] > 4095u)
            return NACK_BAD_VALUE;
    }
    return NACK_NONE;
}

static uint8_t parse_set_id(const frame_t *f, module_id_t *id)
{
    if (f->len < 2u || f->len > 1u + MAX_ID_LENGTH)
        return NACK_BAD_LENGTH;
    /* With 2..17 payload bytes and a matching length byte, n is 1..16. */
    uint8_t n = f->payload[0];
    if (n != f->len - 1u)
        return NACK_BAD_LENGTH;
    if (!wire_id_chars_ok((const char *)f->payload + 1, n))
        return NACK_BAD_VALUE;
    id->len = n;
    memcpy(id->id, f->payload + 1, n);
    return NACK_NONE;
}

static int8_t fixed_size(uint8_t type)
{
    switch (type) {
    case MSG_OPEN:
    case MSG_PING:
    case MSG_READ_STATE:
    case MSG_STOP:
    case MSG_HALT:
        return 0;
    case MSG_CLEAR_FAULTS:
        return 2;
    case MSG_DRIVE:
        return 3 * SLG_COUNT;
    case MSG_CONNECTOR:
        return 8;
    case MSG_SEGMENT:
        return 23;
    case MSG_SET_ID:
        return -1; /* variable */
    default:
        return -2; /* unknown */
    }
}

uint8_t wire_parse_command(const frame_t *f, command_t *cmd)
{
    int8_t size = fixed_size(f->type);
    cmd->type = f->type;
    if (size == -2)
        return NACK_UNKNOWN_TYPE;
    if (size == -1)
        return parse_set_id(f, &cmd->u.set_id);
    if (f->len != (uint8_t)size)
        return NACK_BAD_LENGTH;
    switch (f->type) {
    case MSG_CLEAR_FAULTS:
        cmd->u.clear_mask = get16(f->payload);
        return NACK_NONE;
    case MSG_DRIVE:
        return parse_drive(f->payload, &cmd->u.drive);
    case MSG_CONNECTOR:
        return parse_connector(f->payload, &cmd->u.connector);
    case MSG_SEGMENT:
        return parse_segment(f->payload, &cmd->u.segment);
    default:
        return NACK_NONE;
    }
}

uint8_t wire_ack(uint8_t *out, uint8_t acked_type, uint16_t faults)
{
    out[0] = acked_type;
    put16(out + 1, faults);
    return 3;
}

uint8_t wire_nack(uint8_t *out, uint8_t nacked_type, uint8_t reason, uint16_t faults)
{
    out[0] = nacked_type;
    out[1] = reason;
    put16(out + 2, faults);
    return 4;
}

uint8_t wire_hello(uint8_t *out, const hello_t *h)
{
    uint8_t n = h->id.len > MAX_ID_LENGTH ? 0 : h->id.len;
    memcpy(out, h->fw, 3);
    out[3] = h->reset_cause;
    put16(out + 4, h->motor_mask);
    out[6] = n;
    memcpy(out + 7, h->id.id, n);
    return (uint8_t)(7u + n);
}

uint8_t wire_state(uint8_t *out, const state_t *s)
{
    uint8_t *p = out;
    for (uint8_t i = 0; i < 4; i++)
        *p++ = (uint8_t)(s->uptime_ms >> (8u * i));
    p = put16(p, s->faults);
    p = put16(p, s->motors_on);
    p = put16(p, s->motors_reverse);
    memcpy(p, s->phase, CONNECTOR_COUNT);
    p += CONNECTOR_COUNT;
    for (uint8_t k = 0; k < SLG_COUNT; k++) {
        *p++ = s->status[k];
        /* Never a stale angle as OK: anything but OK carries 0xFFFF. */
        p = put16(p, s->status[k] == SENSOR_STATUS_OK ? s->raw[k] : RAW_INVALID);
    }
    *p++ = s->queued;
    p = put16(p, s->active_id);
    p = put16(p, s->rx_overruns);
    p = put16(p, s->rejected);
    *p++ = s->fault_slg;
    p = put16(p, s->loops);
    return (uint8_t)(p - out);
}

uint8_t wire_event(uint8_t *out, uint8_t code, uint16_t faults)
{
    out[0] = code;
    put16(out + 1, faults);
    return 3;
}
