/* Payloads of the protocol's messages (docs/protocol.md, section 4): commands parsed
 * and checked completely before anything runs, replies packed little-endian. */
#ifndef MODUR_WIRE_H
#define MODUR_WIRE_H

#include <stdint.h>

#include "frame.h"
#include "protocol.h"

typedef struct {
    uint8_t dir[SLG_COUNT];
    uint16_t duration_ms[SLG_COUNT];
} drive_cmd_t;

typedef struct {
    uint8_t connector, action;
    uint16_t t1_ms, t2_ms, t3_ms;
} connector_cmd_t;

typedef struct {
    uint8_t len;
    char id[MAX_ID_LENGTH];
} module_id_t;

typedef struct {
    uint16_t id;
    uint32_t t0_ms, t1_ms; /* device clock: the window [t0, t1) */
    uint8_t mask;          /* SLGs driven */
    uint16_t target[SLG_COUNT];
} segment_t;

typedef struct {
    uint8_t type;
    union {
        uint16_t clear_mask;
        module_id_t set_id;
        drive_cmd_t drive;
        connector_cmd_t connector;
        segment_t segment;
    } u;
} command_t;

typedef struct {
    uint8_t fw[3];
    uint8_t reset_cause;
    uint16_t motor_mask;
    module_id_t id;
} hello_t;

typedef struct {
    uint32_t uptime_ms;
    uint16_t faults, motors_on, motors_reverse;
    uint8_t phase[CONNECTOR_COUNT];
    uint8_t status[SLG_COUNT];
    uint16_t raw[SLG_COUNT];
    uint8_t queued;
    uint16_t active_id, rx_overruns, rejected;
    uint8_t fault_slg;
    uint16_t loops;
} state_t;

/* Parse and check the payload of a host command. Returns NACK_NONE and fills *cmd,
 * or the reason to refuse it (UNKNOWN_TYPE, BAD_LENGTH, BAD_VALUE). Checks that need
 * the device's state (faults, fitted motors, busy connectors) are the caller's. */
uint8_t wire_parse_command(const frame_t *frame, command_t *cmd);
/* 1 if every id byte is an ASCII letter, digit, '_' or '-'. */
uint8_t wire_id_chars_ok(const char *id, uint8_t len);

/* Reply payload encoders: each writes into out (PAYLOAD_MAX bytes), returns the size. */
uint8_t wire_ack(uint8_t *out, uint8_t acked_type, uint16_t faults);
uint8_t wire_nack(uint8_t *out, uint8_t nacked_type, uint8_t reason, uint16_t faults);
uint8_t wire_hello(uint8_t *out, const hello_t *hello);
uint8_t wire_state(uint8_t *out, const state_t *state);
uint8_t wire_event(uint8_t *out, uint8_t code, uint16_t faults);

#endif
