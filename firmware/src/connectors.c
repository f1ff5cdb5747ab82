#include "connectors.h"

#include "motors.h"
#include "protocol.h"

#define CONNECTOR_MOTOR(c) ((uint8_t)(SLG_COUNT + (c)))

typedef struct {
    uint8_t phase;
    uint8_t action; /* CONN_LOCK or CONN_RELEASE while running */
    uint32_t start_ms;
    uint16_t t1_ms, t2_ms, t3_ms;
} connector_t;

static connector_t g_conn[CONNECTOR_COUNT];

void connectors_init(void)
{
    for (uint8_t c = 0; c < CONNECTOR_COUNT; c++) {
        g_conn[c].phase = PHASE_IDLE;
        g_conn[c].action = CONN_ABORT;
    }
}

uint8_t connectors_busy(uint8_t c) { return g_conn[c].action != CONN_ABORT; }

static void abort_one(uint8_t c, uint32_t now_ms)
{
    connector_t *k = &g_conn[c];
    /* Abort with nothing running leaves IDLE (or the last result) as it is. */
    if (k->action != CONN_ABORT)
        k->phase = PHASE_ABORTED;
    k->action = CONN_ABORT;
    motors_stop(CONNECTOR_MOTOR(c), now_ms);
}

void connectors_command(const connector_cmd_t *cmd, uint32_t now_ms)
{
    connector_t *k = &g_conn[cmd->connector];
    if (cmd->action == CONN_ABORT) {
        abort_one(cmd->connector, now_ms);
        return;
    }
    k->action = cmd->action;
    k->start_ms = now_ms;
    k->t1_ms = cmd->t1_ms;
    k->t2_ms = cmd->t2_ms;
    k->t3_ms = cmd->t3_ms;
    uint16_t total = (uint16_t)(cmd->t1_ms + cmd->t2_ms + cmd->t3_ms); /* <= 15000 */
    motors_run(CONNECTOR_MOTOR(cmd->connector),
               cmd->action == CONN_LOCK ? DIR_EXTEND : DIR_CONTRACT, total, now_ms);
    connectors_tick(now_ms);
}

void connectors_abort_all(uint32_t now_ms)
{
    for (uint8_t c = 0; c < CONNECTOR_COUNT; c++)
        abort_one(c, now_ms);
}

void connectors_tick(uint32_t now_ms)
{
    for (uint8_t c = 0; c < CONNECTOR_COUNT; c++) {
        connector_t *k = &g_conn[c];
        if (k->action == CONN_ABORT)
            continue;
        uint32_t t = now_ms - k->start_ms;
        if (k->action == CONN_RELEASE) {
            k->phase = t < k->t1_ms ? PHASE_RELEASING : PHASE_RELEASED;
        } else if (t < k->t1_ms) {
            k->phase = PHASE_THRUST;
        } else if (t < (uint32_t)k->t1_ms + k->t2_ms) {
            k->phase = PHASE_ROTATE;
        } else if (t < (uint32_t)k->t1_ms + k->t2_ms + k->t3_ms) {
            k->phase = PHASE_HOLD;
        } else {
            k->phase = PHASE_LOCKED;
        }
        if (k->phase == PHASE_LOCKED || k->phase == PHASE_RELEASED) {
            k->action = CONN_ABORT; /* finished: no longer busy */
            motors_stop(CONNECTOR_MOTOR(c), now_ms);
        }
    }
}

uint8_t connectors_phase(uint8_t c) { return g_conn[c].phase; }
