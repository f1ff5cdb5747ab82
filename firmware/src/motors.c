#include "motors.h"

#include <avr/io.h>

#include "channel_map.h"
#include "protocol.h"

typedef struct {
    uint8_t dir;          /* commanded: DIR_OFF, DIR_EXTEND (forward), DIR_CONTRACT (reverse) */
    uint8_t energised;    /* the relay of dir is closed now */
    uint32_t start_ms;    /* when the relay may close (after the dead time) */
    uint32_t end_ms;      /* when the run ends, dead time included */
    uint32_t released_ms; /* when a relay of this motor last opened */
    uint8_t released_dir; /* which one */
} motor_t;

static motor_t g_motor[MOTOR_COUNT];

#define X_PORT(m, s, L, b, low, pin) &PORT##L,
#define X_DDR(m, s, L, b, low, pin) &DDR##L,
#define X_BIT(m, s, L, b, low, pin) (uint8_t)(1u << (b)),
#define X_LOW(m, s, L, b, low, pin) (low),
/* Relay r belongs to motor r / 2; even r is forward, odd r reverse (channel_map.h order). */
static volatile uint8_t *const relay_port[CM_RELAY_COUNT] = {CM_RELAYS(X_PORT)};
static volatile uint8_t *const relay_ddr[CM_RELAY_COUNT] = {CM_RELAYS(X_DDR)};
static const uint8_t relay_bit[CM_RELAY_COUNT] = {CM_RELAYS(X_BIT)};
static const uint8_t relay_low[CM_RELAY_COUNT] = {CM_RELAYS(X_LOW)};

static void relay_set(uint8_t r, uint8_t on)
{
    /* Active-low boards energise on a low pin. */
    uint8_t high = relay_low[r] ? !on : on;
    if (high)
        *relay_port[r] |= relay_bit[r];
    else
        *relay_port[r] &= (uint8_t)~relay_bit[r];
}

static void release(uint8_t i, uint32_t now_ms)
{
    motor_t *m = &g_motor[i];
    relay_set((uint8_t)(2u * i), 0);
    relay_set((uint8_t)(2u * i + 1u), 0);
    if (m->energised) {
        m->released_ms = now_ms;
        m->released_dir = m->dir;
    }
    m->energised = 0;
}

void motors_init(void)
{
    for (uint8_t r = 0; r < CM_RELAY_COUNT; r++) {
        /* Inactive level on the port latch before the pin becomes an output, so the
         * pin goes straight from input (relay released) to inactive, never active. */
        relay_set(r, 0);
        *relay_ddr[r] |= relay_bit[r];
    }
    for (uint8_t i = 0; i < MOTOR_COUNT; i++) {
        g_motor[i].dir = DIR_OFF;
        g_motor[i].energised = 0;
        g_motor[i].released_dir = DIR_OFF;
    }
}

void motors_stop(uint8_t i, uint32_t now_ms)
{
    if (i >= MOTOR_COUNT)
        return;
    release(i, now_ms);
    g_motor[i].dir = DIR_OFF;
}

void motors_stop_all(uint32_t now_ms)
{
    for (uint8_t i = 0; i < MOTOR_COUNT; i++)
        motors_stop(i, now_ms);
}

void motors_run(uint8_t i, uint8_t dir, uint16_t duration_ms, uint32_t now_ms)
{
    if (i >= MOTOR_COUNT)
        return;
    motor_t *m = &g_motor[i];
    if (dir == DIR_OFF) {
        motors_stop(i, now_ms);
        return;
    }
    m->end_ms = now_ms + duration_ms;
    if (m->dir == dir) {
        if (m->energised)
            return; /* same direction: keeps running, the timer restarted */
    } else {
        release(i, now_ms);
        m->dir = dir;
    }
    /* Reversing: both relays stay open for the dead time after the other one opened. */
    uint8_t opposite = (uint8_t)(dir == DIR_EXTEND ? DIR_CONTRACT : DIR_EXTEND);
    uint32_t since = now_ms - m->released_ms;
    if (m->released_dir == opposite && since < REVERSAL_DEAD_TIME_MS)
        m->start_ms = m->released_ms + REVERSAL_DEAD_TIME_MS;
    else
        m->start_ms = now_ms;
    motors_tick(now_ms);
}

void motors_tick(uint32_t now_ms)
{
    for (uint8_t i = 0; i < MOTOR_COUNT; i++) {
        motor_t *m = &g_motor[i];
        if (m->dir == DIR_OFF)
            continue;
        /* Signed differences: correct across the 32-bit wrap of the clock. */
        if ((int32_t)(now_ms - m->end_ms) >= 0) {
            release(i, now_ms);
            m->dir = DIR_OFF;
        } else if (!m->energised && (int32_t)(now_ms - m->start_ms) >= 0) {
            relay_set((uint8_t)(2u * i + (m->dir == DIR_CONTRACT)), 1);
            m->energised = 1;
        }
    }
}

uint16_t motors_on_mask(void)
{
    uint16_t mask = 0;
    for (uint8_t i = 0; i < MOTOR_COUNT; i++)
        if (g_motor[i].energised)
            mask |= (uint16_t)(1u << i);
    return mask;
}

uint16_t motors_reverse_mask(void)
{
    uint16_t mask = 0;
    for (uint8_t i = 0; i < MOTOR_COUNT; i++)
        if (g_motor[i].energised && g_motor[i].dir == DIR_CONTRACT)
            mask |= (uint16_t)(1u << i);
    return mask;
}

uint16_t motors_running_mask(void)
{
    uint16_t mask = 0;
    for (uint8_t i = 0; i < MOTOR_COUNT; i++)
        if (g_motor[i].dir != DIR_OFF)
            mask |= (uint16_t)(1u << i);
    return mask;
}
