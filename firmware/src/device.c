#include "device.h"

#include <string.h>

#include "channel_map.h"
#include "clock.h"
#include "connectors.h"
#include "ident.h"
#include "motors.h"
#include "protocol.h"
#include "sensors.h"
#include "tracker.h"
#include "uart.h"
#include "wire.h"

static struct {
    uint8_t have_last_seq, last_seq;
    uint8_t reply[WIRE_MAX]; /* the complete reply to last_seq, as sent */
    uint8_t reply_len;
    uint16_t faults;
    uint8_t armed, tripped;
    uint32_t last_valid_ms, last_control_ms;
    uint8_t unsolicited_seq;
    module_id_t id;
} D;

static uint8_t g_payload[PAYLOAD_MAX];
static uint8_t g_type; /* type of the reply in g_payload */
static uint8_t g_wire[WIRE_MAX];

static void send_unsolicited(uint8_t type, uint8_t len)
{
    size_t n = frame_encode(D.unsolicited_seq++, type, g_payload, len, g_wire);
    uart_write(g_wire, (uint16_t)n);
}

static uint8_t hello_payload(void)
{
    hello_t h = {{FW_MAJOR, FW_MINOR, FW_PATCH}, ident_reset_cause(), CM_MOTOR_MASK, D.id};
    return wire_hello(g_payload, &h);
}

void device_init(uint32_t now_ms)
{
    memset(&D, 0, sizeof D);
    D.last_valid_ms = now_ms;
    ident_load(&D.id);
    /* A reset can cut a frame short on the wire (and the bootloader talks too): a
     * leading delimiter ends whatever the host's receiver holds, so HELLO is not
     * glued to it and lost (docs/protocol.md, section 2, allows the extra 0x00). */
    static const uint8_t delimiter = 0;
    uart_write(&delimiter, 1);
    send_unsolicited(MSG_HELLO, hello_payload());
}

static uint8_t nack(uint8_t type, uint8_t reason)
{
    g_type = MSG_NACK;
    return wire_nack(g_payload, type, reason, D.faults);
}

static uint8_t ack(uint8_t type)
{
    g_type = MSG_ACK;
    return wire_ack(g_payload, type, D.faults);
}

static void emergency_stop(uint32_t now_ms)
{
    tracker_halt(now_ms);
    motors_stop_all(now_ms);
    connectors_abort_all(now_ms);
}

static uint8_t read_state(void)
{
    state_t s;
    sensors_read_all(s.status, s.raw);
    s.uptime_ms = clock_ms(); /* when the sensors were read */
    s.faults = D.faults;
    s.motors_on = motors_on_mask();
    s.motors_reverse = motors_reverse_mask();
    for (uint8_t c = 0; c < CONNECTOR_COUNT; c++)
        s.phase[c] = connectors_phase(c);
    s.queued = tracker_queued();
    s.active_id = tracker_active_id(s.uptime_ms);
    s.rx_overruns = uart_overruns();
    s.rejected = sensors_rejected();
    s.fault_slg = tracker_fault_slg();
    s.loops = tracker_loops();
    return wire_state(g_payload, &s);
}

static uint8_t drive(const drive_cmd_t *d, uint32_t now_ms)
{
    uint8_t any_on = 0;
    for (uint8_t i = 0; i < SLG_COUNT; i++) {
        if (d->dir[i] == DIR_OFF)
            continue;
        any_on = 1;
        if (!(CM_MOTOR_MASK & (1u << i)))
            return nack(MSG_DRIVE, NACK_NO_MOTOR);
    }
    if (any_on && D.faults)
        return nack(MSG_DRIVE, NACK_FAULT_LATCHED);
    if (any_on && tracker_queued())
        return nack(MSG_DRIVE, NACK_BUSY); /* the tracker owns the SLGs now */
    for (uint8_t i = 0; i < SLG_COUNT; i++)
        motors_run(i, d->dir[i], d->duration_ms[i], now_ms);
    return ack(MSG_DRIVE);
}

static uint8_t connector(const connector_cmd_t *c, uint32_t now_ms)
{
    if (c->action != CONN_ABORT) {
        if (D.faults)
            return nack(MSG_CONNECTOR, NACK_FAULT_LATCHED);
        if (!(CM_MOTOR_MASK & (1u << (SLG_COUNT + c->connector))))
            return nack(MSG_CONNECTOR, NACK_NO_MOTOR);
        if (connectors_busy(c->connector))
            return nack(MSG_CONNECTOR, NACK_BUSY);
    }
    connectors_command(c, now_ms);
    return ack(MSG_CONNECTOR);
}

static uint8_t segment(const segment_t *seg, uint32_t now_ms)
{
    if (D.faults)
        return nack(MSG_SEGMENT, NACK_FAULT_LATCHED);
    uint8_t reason = tracker_refusal(seg, now_ms);
    if (reason != NACK_NONE)
        return nack(MSG_SEGMENT, reason);
    if (!tracker_queued())
        for (uint8_t i = 0; i < SLG_COUNT; i++)
            motors_stop(i, now_ms); /* from now on only the tracker drives the SLGs */
    tracker_push(seg);
    return ack(MSG_SEGMENT);
}

static uint8_t set_id(const module_id_t *id)
{
    if (D.faults)
        return nack(MSG_SET_ID, NACK_FAULT_LATCHED);
    if (motors_running_mask())
        return nack(MSG_SET_ID, NACK_BUSY);
    D.id = *id;
    ident_store(id);
    return ack(MSG_SET_ID);
}

/* Validate completely, then execute; the reply is left in g_type and g_payload. */
static uint8_t execute(const frame_t *f, uint32_t now_ms)
{
    command_t cmd;
    uint8_t reason = wire_parse_command(f, &cmd);
    if (reason != NACK_NONE)
        return nack(f->type, reason);
    switch (f->type) {
    case MSG_OPEN:
        g_type = MSG_INFO;
        return hello_payload();
    case MSG_READ_STATE:
        g_type = MSG_STATE;
        return read_state();
    case MSG_CLEAR_FAULTS:
        D.faults &= (uint16_t)~(cmd.u.clear_mask & FAULT_DEFINED);
        if (!(D.faults & (FAULT_STALL | FAULT_SENSOR)))
            tracker_clear_fault_slg();
        return ack(f->type);
    case MSG_STOP:
        emergency_stop(now_ms);
        D.faults |= FAULT_ESTOP;
        return ack(f->type);
    case MSG_DRIVE:
        return drive(&cmd.u.drive, now_ms);
    case MSG_CONNECTOR:
        return connector(&cmd.u.connector, now_ms);
    case MSG_SET_ID:
        return set_id(&cmd.u.set_id);
    case MSG_SEGMENT:
        return segment(&cmd.u.segment, now_ms);
    case MSG_HALT:
        tracker_halt(now_ms);
        return ack(f->type);
    default: /* PING */
        return ack(f->type);
    }
}

static void reply(uint8_t seq, uint8_t len, uint8_t store)
{
    size_t n = frame_encode(seq, g_type, g_payload, len, g_wire);
    uart_write(g_wire, (uint16_t)n);
    if (store) {
        memcpy(D.reply, g_wire, n);
        D.reply_len = (uint8_t)n;
    }
}

void device_frame(const frame_t *f, uint32_t now_ms)
{
    if (f->version != PROTO_VERSION) {
        /* Not a valid frame: no dead-man food, no change to the window. */
        reply(f->seq, nack(f->type, NACK_VERSION), 0);
        return;
    }
    D.armed = 1;
    D.tripped = 0;
    D.last_valid_ms = now_ms;

    uint8_t d = (uint8_t)(f->seq - D.last_seq);
    uint8_t fresh = !D.have_last_seq || (d >= 1u && d <= 127u);
    if (f->type == MSG_OPEN) {
        fresh = 1; /* any seq: resets the window */
    } else if (f->type == MSG_STOP && !fresh) {
        emergency_stop(now_ms); /* executed on every receipt */
        D.faults |= FAULT_ESTOP;
        if (d == 0)
            uart_write(D.reply, D.reply_len);
        else
            reply(f->seq, ack(MSG_STOP), 0);
        return;
    }
    if (!fresh) {
        if (d == 0)
            uart_write(D.reply, D.reply_len); /* a retransmission: not executed again */
        else
            reply(f->seq, nack(f->type, NACK_STALE_SEQ), 0);
        return;
    }
    uint8_t len = execute(f, now_ms);
    D.have_last_seq = 1;
    D.last_seq = f->seq;
    reply(f->seq, len, 1);
}

void device_tick(uint32_t now_ms)
{
    if (now_ms - D.last_control_ms >= CONTROL_PERIOD_MS) {
        /* On a fixed grid of CONTROL_PERIOD_MS: a pass that starts a tick late (the
         * loop was busy with a frame) does not push the next one back. More than a
         * period behind, the missed passes are not made up in a burst. */
        D.last_control_ms += CONTROL_PERIOD_MS;
        if (now_ms - D.last_control_ms >= CONTROL_PERIOD_MS)
            D.last_control_ms = now_ms;
        D.faults |= tracker_control(now_ms);
    }
    /* Strictly more than DEADMAN_MS whole ticks: the frame came somewhere inside its
     * tick, so this trips up to 1 ms later, never before (section 5). */
    if (!D.armed || D.tripped || now_ms - D.last_valid_ms <= DEADMAN_MS)
        return;
    D.tripped = 1;
    emergency_stop(now_ms);
    D.faults |= FAULT_DEADMAN;
    send_unsolicited(MSG_EVENT, wire_event(g_payload, EVENT_DEADMAN_TRIPPED, D.faults));
}
