/* Numbers of the MODUR bridge protocol, version 2 (docs/protocol.md, sections 2, 4, 7,
 * and "Setpoint streaming"); hw_bridge/codes.py has the same numbers. */
#ifndef MODUR_PROTOCOL_H
#define MODUR_PROTOCOL_H

#define PROTO_VERSION 2u

#define BODY_MIN 5u        /* version, seq, type, CRC */
#define BODY_MAX 64u
#define PAYLOAD_MAX 59u
#define ENCODED_MAX 65u    /* COBS of a 64-byte body; the 0x00 delimiter comes after */

#define SLG_COUNT 6u
#define CONNECTOR_COUNT 4u
#define MOTOR_COUNT 10u
#define MAX_DRIVE_MS 2000u
#define MAX_CONNECTOR_PHASE_MS 5000u
#define MAX_ID_LENGTH 16u
#define REVERSAL_DEAD_TIME_MS 20u
#define HORIZON_MS 1500u /* a segment ends within this of its receipt */
#define DEADMAN_MS HORIZON_MS
#define QUEUE_SLOTS 16u
#define CONTROL_PERIOD_MS 10u
#define START_COUNTS 3      /* the tracker starts a motor above this error (LSB) */
#define STOP_COUNTS 1       /* and stops it at this error or past the target */
#define MAX_RATE_COUNTS_PER_S 400u /* faster than any SLG: a larger jump is implausible */
#define PLAUSIBLE_MARGIN_COUNTS 8u
#define STALL_MS 120u        /* energised this long without progress: stalled or stuck */
#define STALL_STEP_COUNTS 4
#define NO_SLG 0xFFu

enum msg_type {
    MSG_OPEN = 0x01,
    MSG_PING = 0x02,
    MSG_READ_STATE = 0x03,
    MSG_CLEAR_FAULTS = 0x04,
    MSG_SET_ID = 0x05,
    MSG_STOP = 0x10,
    MSG_DRIVE = 0x11,
    MSG_CONNECTOR = 0x12,
    MSG_SEGMENT = 0x13,
    MSG_HALT = 0x14,
    MSG_ACK = 0x80,
    MSG_NACK = 0x81,
    MSG_HELLO = 0x82,
    MSG_INFO = 0x83,
    MSG_STATE = 0x84,
    MSG_EVENT = 0x85,
};

enum nack_reason {
    NACK_NONE = 0x00, /* not a reason: the command is valid */
    NACK_UNKNOWN_TYPE = 0x01,
    NACK_BAD_LENGTH = 0x02,
    NACK_BAD_VALUE = 0x03,
    NACK_FAULT_LATCHED = 0x04,
    NACK_STALE_SEQ = 0x05,
    NACK_VERSION = 0x06,
    NACK_NO_MOTOR = 0x07,
    NACK_BUSY = 0x08,
    NACK_LATE = 0x09,
};

enum fault_bits {
    FAULT_DEADMAN = 0x0001,
    FAULT_ESTOP = 0x0002,
    FAULT_STALL = 0x0004,
    FAULT_SENSOR = 0x0008,
    FAULT_DEFINED = 0x000F,
};

enum direction { DIR_OFF = 0, DIR_EXTEND = 1, DIR_CONTRACT = 2 };

enum connector_action { CONN_ABORT = 0, CONN_LOCK = 1, CONN_RELEASE = 2 };

enum connector_phase {
    PHASE_IDLE = 0,
    PHASE_THRUST = 1,
    PHASE_ROTATE = 2,
    PHASE_HOLD = 3,
    PHASE_RELEASING = 4,
    PHASE_LOCKED = 5,
    PHASE_RELEASED = 6,
    PHASE_ABORTED = 7,
};

enum sensor_status {
    SENSOR_STATUS_OK = 0,
    SENSOR_STATUS_MUX_NACK = 1,
    SENSOR_STATUS_SENSOR_NACK = 2,
    SENSOR_STATUS_NO_MAGNET = 3,
    SENSOR_STATUS_MAGNET_WEAK = 4,
    SENSOR_STATUS_MAGNET_STRONG = 5,
    SENSOR_STATUS_NOT_FITTED = 6,
    SENSOR_STATUS_IMPLAUSIBLE = 7,
};

enum event_code { EVENT_DEADMAN_TRIPPED = 0x01 };

#define RAW_INVALID 0xFFFFu

#endif
