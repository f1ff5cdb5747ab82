#include "sensors.h"

#include "channel_map.h"
#include "clock.h"
#include "protocol.h"
#include "twi.h"

/* AS5600 registers: STATUS (0x0B) is followed by RAW ANGLE high and low (0x0C,
 * 0x0D), so one three-byte read gets the magnet state and the angle together. */
#define AS5600_STATUS 0x0Bu
#define STATUS_MH 0x08u
#define STATUS_ML 0x10u
#define STATUS_MD 0x20u

#define X_MUXCH(k, ch, addr) (ch),
#define X_ADDR(k, ch, addr) (addr),
static const uint8_t mux_channel[SLG_COUNT] = {CM_SENSORS(X_MUXCH)};
static const uint8_t sensor_addr[SLG_COUNT] = {CM_SENSORS(X_ADDR)};

/* After this many timed-out transactions in one READ_STATE the bus counts as hung
 * (a device holding SDA or SCL blocks every channel) and the remaining channels are
 * reported without trying: the reply must start within 5 ms. */
#define MAX_TIMEOUTS 2u

static uint8_t read_one(uint8_t k, uint16_t *raw, uint8_t *timeouts)
{
    uint8_t select = (uint8_t)(1u << mux_channel[k]);
    twi_result_t r = twi_write(CM_MUX_ADDR, &select, 1);
    if (r != TWI_OK) {
        *timeouts += r == TWI_TIMEOUT;
        return SENSOR_STATUS_MUX_NACK;
    }
    uint8_t b[3];
    r = twi_read_reg(sensor_addr[k], AS5600_STATUS, b, 3);
    if (r != TWI_OK) {
        *timeouts += r == TWI_TIMEOUT;
        return SENSOR_STATUS_SENSOR_NACK;
    }
    if (!(b[0] & STATUS_MD))
        return SENSOR_STATUS_NO_MAGNET;
    if (b[0] & STATUS_ML)
        return SENSOR_STATUS_MAGNET_WEAK;
    if (b[0] & STATUS_MH)
        return SENSOR_STATUS_MAGNET_STRONG;
    *raw = (uint16_t)(((uint16_t)(b[1] & 0x0Fu) << 8) | b[2]);
    return SENSOR_STATUS_OK;
}

/* The last accepted reading per channel: a new one that jumped further than an
 * SLG can move since then is rejected and read again (docs/protocol.md). */
static struct {
    uint16_t raw;
    uint32_t t_ms;
    uint8_t valid;
} g_last[SLG_COUNT];
static uint16_t g_rejected;

int16_t sensors_wrap(int16_t diff) { return (int16_t)((diff + 2048) & 0x0FFF) - 2048; }

static uint8_t plausible(uint8_t k, uint16_t raw, uint32_t now_ms)
{
    if (g_last[k].valid) {
        uint32_t dt = now_ms - g_last[k].t_ms;
        if (dt > 10000u)
            dt = 10000u; /* the bound is a full turn by then anyway */
        uint32_t bound = MAX_RATE_COUNTS_PER_S * dt / 1000u + PLAUSIBLE_MARGIN_COUNTS;
        int16_t jump = sensors_wrap((int16_t)(raw - g_last[k].raw));
        if ((uint32_t)(jump < 0 ? -jump : jump) > bound) {
            if (g_rejected != 0xFFFFu)
                g_rejected++;
            return 0;
        }
    }
    g_last[k].raw = raw;
    g_last[k].t_ms = now_ms;
    g_last[k].valid = 1;
    return 1;
}

uint8_t sensors_sample(uint8_t k, uint16_t *raw, uint8_t *timeouts)
{
    *raw = RAW_INVALID;
    if (!(CM_SENSOR_MASK & (1u << k)))
        return SENSOR_STATUS_NOT_FITTED;
    if (*timeouts >= MAX_TIMEOUTS)
        return SENSOR_STATUS_MUX_NACK; /* hung bus: not tried */
    for (uint8_t attempt = 0; attempt < 2; attempt++) { /* a rejected one is read again */
        uint16_t value = RAW_INVALID;
        uint8_t status = read_one(k, &value, timeouts);
        if (status != SENSOR_STATUS_OK)
            return status;
        if (plausible(k, value, clock_ms())) {
            *raw = value;
            return SENSOR_STATUS_OK;
        }
    }
    return SENSOR_STATUS_IMPLAUSIBLE;
}

void sensors_deselect(uint8_t timeouts)
{
    if (timeouts < MAX_TIMEOUTS) {
        uint8_t none = 0;
        (void)twi_write(CM_MUX_ADDR, &none, 1);
    }
}

uint16_t sensors_rejected(void) { return g_rejected; }

void sensors_read_all(uint8_t status[], uint16_t raw[])
{
    uint8_t timeouts = 0;
    for (uint8_t k = 0; k < SLG_COUNT; k++)
        status[k] = sensors_sample(k, &raw[k], &timeouts);
    sensors_deselect(timeouts);
}
