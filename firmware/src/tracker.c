#include "tracker.h"

#include "channel_map.h"
#include "motors.h"
#include "protocol.h"
#include "sensors.h"

/* A tracked motor's run is renewed every pass; were the passes to stop, it would
 * stop by itself after this long (and the watchdog would reset the chip). */
#define TRACK_RUN_MS 30u

static segment_t g_queue[QUEUE_SLOTS];
static uint8_t g_head, g_len;
static int8_t g_dir[SLG_COUNT];
static struct {
    uint16_t raw;
    uint32_t t_ms;
} g_progress[SLG_COUNT];
static uint8_t g_fault_slg = NO_SLG;
static uint8_t g_implausible[SLG_COUNT]; /* implausible samples in a row */
#define IMPLAUSIBLE_IN_A_ROW 3u
static uint16_t g_loops;

static const segment_t *at(uint8_t n) { return &g_queue[(uint8_t)(g_head + n) % QUEUE_SLOTS]; }

uint8_t tracker_refusal(const segment_t *s, uint32_t now_ms)
{
    if (s->mask & ~CM_MOTOR_MASK & 0x3Fu)
        return NACK_NO_MOTOR;
    if ((int32_t)(s->t1_ms - now_ms) <= 0)
        return NACK_LATE;
    if (s->t1_ms - now_ms > HORIZON_MS)
        return NACK_BAD_VALUE;
    if (g_len && (int32_t)(s->t0_ms - at((uint8_t)(g_len - 1u))->t1_ms) < 0)
        return NACK_BAD_VALUE;
    if (g_len >= QUEUE_SLOTS)
        return NACK_BUSY;
    return NACK_NONE;
}

void tracker_push(const segment_t *s)
{
    g_queue[(uint8_t)(g_head + g_len) % QUEUE_SLOTS] = *s;
    g_len++;
}

void tracker_halt(uint32_t now_ms)
{
    g_len = 0;
    for (uint8_t i = 0; i < SLG_COUNT; i++) {
        if (g_dir[i])
            motors_stop(i, now_ms);
        g_dir[i] = 0;
    }
}

uint8_t tracker_queued(void) { return g_len; }

static const segment_t *active(uint32_t now_ms)
{
    while (g_len && (int32_t)(now_ms - g_queue[g_head].t1_ms) >= 0) {
        g_head = (uint8_t)((g_head + 1u) % QUEUE_SLOTS);
        g_len--;
    }
    if (g_len && (int32_t)(now_ms - g_queue[g_head].t0_ms) >= 0)
        return &g_queue[g_head];
    return 0;
}

uint16_t tracker_active_id(uint32_t now_ms)
{
    const segment_t *s = active(now_ms);
    return s ? s->id : 0xFFFFu;
}

/* Sets g_dir[i]; 1 when the motor made no progress for STALL_MS. */
static uint8_t decide(uint8_t i, int16_t err, uint16_t raw, uint32_t now_ms)
{
    int8_t before = g_dir[i], d = before;
    if (d == 0 && (err > START_COUNTS || err < -START_COUNTS))
        d = err > 0 ? 1 : -1;
    else if (d != 0 && d * err <= STOP_COUNTS)
        d = 0;
    g_dir[i] = d;
    if (d == 0)
        return 0;
    int16_t moved = (int16_t)(d * sensors_wrap((int16_t)(raw - g_progress[i].raw)));
    if (d != before || moved >= STALL_STEP_COUNTS) {
        g_progress[i].raw = raw;
        g_progress[i].t_ms = now_ms;
    } else if (now_ms - g_progress[i].t_ms >= STALL_MS) {
        return 1;
    }
    return 0;
}

static uint16_t fail(uint16_t fault, uint8_t slg, uint32_t now_ms)
{
    tracker_halt(now_ms);
    g_fault_slg = slg;
    return fault;
}

/* One tracked SLG: its reading and decision. Returns fault bits (0 if none). */
static uint16_t track_one(uint8_t i, const segment_t *s, uint8_t *timeouts, uint32_t now_ms)
{
    uint16_t raw;
    uint8_t status = sensors_sample(i, &raw, timeouts);
    if (status == SENSOR_STATUS_IMPLAUSIBLE && ++g_implausible[i] < IMPLAUSIBLE_IN_A_ROW)
        return 0; /* the last decision stands for one more pass */
    if (status != SENSOR_STATUS_OK)
        return fail(FAULT_SENSOR, i, now_ms);
    g_implausible[i] = 0;
    if (decide(i, sensors_wrap((int16_t)(s->target[i] - raw)), raw, now_ms))
        return fail(FAULT_STALL, i, now_ms);
    return 0;
}

uint16_t tracker_control(uint32_t now_ms)
{
    g_loops++;
    const segment_t *s = active(now_ms);
    uint8_t timeouts = 0;
    for (uint8_t i = 0; i < SLG_COUNT; i++) {
        int8_t was = g_dir[i];
        if (!s || !(s->mask & (1u << i))) {
            g_dir[i] = 0;
        } else {
            uint16_t fault = track_one(i, s, &timeouts, now_ms);
            if (fault) {
                sensors_deselect(timeouts);
                return fault;
            }
        }
        if (g_dir[i])
            motors_run(i, g_dir[i] > 0 ? DIR_EXTEND : DIR_CONTRACT, TRACK_RUN_MS, now_ms);
        else if (was)
            motors_stop(i, now_ms);
    }
    if (s)
        sensors_deselect(timeouts);
    return 0;
}

uint8_t tracker_fault_slg(void) { return g_fault_slg; }

void tracker_clear_fault_slg(void) { g_fault_slg = NO_SLG; }

uint16_t tracker_loops(void) { return g_loops; }
