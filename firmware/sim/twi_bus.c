#include "twi_bus.h"

#include <string.h>

#include "avr_twi.h"
#include "channel_map.h"

/* AS5600 registers (datasheet, section 8.2). */
#define REG_STATUS 0x0B
#define REG_RAW_ANGLE_H 0x0C
#define REG_ANGLE_H 0x0E
#define REG_AGC 0x1A
#define STATUS_MH 0x08
#define STATUS_ML 0x10
#define STATUS_MD 0x20

static int sensor_on_bus(const twi_bus_t *bus, int k, uint8_t addr)
{
    const as5600_t *s = &bus->sensor[k];
    return bus->mux_present && (bus->mux_ctrl & (1u << s->mux_channel)) && s->addr == addr &&
           s->fault != BUS_SENSOR_NACK;
}

static uint8_t status_byte(const as5600_t *s)
{
    switch (s->fault) {
    case BUS_NO_MAGNET:
        return 0;
    case BUS_MAGNET_WEAK:
        return STATUS_MD | STATUS_ML;
    case BUS_MAGNET_STRONG:
        return STATUS_MD | STATUS_MH;
    default:
        return STATUS_MD;
    }
}

static double uniform01(twi_bus_t *bus)
{
    bus->rng ^= bus->rng >> 12;
    bus->rng ^= bus->rng << 25;
    bus->rng ^= bus->rng >> 27;
    return (double)((bus->rng * 0x2545F4914F6CDD1Dull) >> 11) / 9007199254740992.0;
}

/* The angle the chip holds for this transaction: the AS5600 samples its output
 * registers once and a burst read returns both bytes of that one sample (reading
 * the bytes from two samples would tear the value by up to 256 counts). */
static uint16_t sample_raw(twi_bus_t *bus, int k)
{
    as5600_t *s = &bus->sensor[k];
    if (s->fault == BUS_NO_MAGNET)
        return 0;
    if (s->frozen)
        return s->frozen_raw;
    int raw = bus->angle(bus->angle_ctx, k) & 0x0FFF;
    if (bus->spike_p > 0 && uniform01(bus) < bus->spike_p)
        raw += uniform01(bus) < 0.5 ? 341 : -341; /* 30 deg */
    return (uint16_t)(((raw % 4096) + 4096) % 4096);
}

static uint8_t sensor_read_byte(twi_bus_t *bus, int k)
{
    as5600_t *s = &bus->sensor[k];
    uint8_t reg = s->reg++;
    if (!s->latched) {
        s->latched_raw = sample_raw(bus, k);
        s->latched = 1;
    }
    uint16_t raw = s->latched_raw;
    switch (reg) {
    case REG_STATUS:
        return status_byte(s);
    case REG_RAW_ANGLE_H:
    case REG_ANGLE_H:
        return (uint8_t)(raw >> 8);
    case REG_RAW_ANGLE_H + 1:
    case REG_ANGLE_H + 1:
        return (uint8_t)(raw & 0xFFu);
    case REG_AGC:
        return 0x80;
    default:
        return 0;
    }
}

static int device_acks(twi_bus_t *bus, uint8_t sla)
{
    uint8_t addr = (uint8_t)(sla >> 1);
    if (addr == bus->mux_addr)
        return bus->mux_present;
    for (int k = 0; k < BUS_SENSORS; k++)
        if (sensor_on_bus(bus, k, addr))
            return 1;
    return 0;
}

/* Returns 1 to acknowledge the byte. */
static int on_write(twi_bus_t *bus, uint8_t data)
{
    uint8_t addr = (uint8_t)(bus->addressed >> 1);
    if (addr == bus->mux_addr) {
        for (int k = 0; k < BUS_SENSORS; k++)
            if (bus->sensor[k].fault == BUS_MUX_NACK && (data & (1u << bus->sensor[k].mux_channel)))
                return 0;
        bus->mux_ctrl = data;
    } else if (bus->expect_reg) {
        for (int k = 0; k < BUS_SENSORS; k++)
            if (sensor_on_bus(bus, k, addr))
                bus->sensor[k].reg = data;
        bus->expect_reg = 0;
    }
    return 1;
}

static uint8_t on_read(twi_bus_t *bus)
{
    uint8_t addr = (uint8_t)(bus->addressed >> 1);
    if (addr == bus->mux_addr)
        return bus->mux_ctrl;
    uint8_t wired_and = 0xFF;
    for (int k = 0; k < BUS_SENSORS; k++)
        if (sensor_on_bus(bus, k, addr))
            wired_and &= sensor_read_byte(bus, k);
    return wired_and;
}

/* simavr's TWI master sends START (with the address), WRITE, READ and STOP messages
 * and expects a slave to answer synchronously: an ACK message, or the data read. */
static void on_master(struct avr_irq_t *irq, uint32_t value, void *param)
{
    (void)irq;
    twi_bus_t *bus = param;
    avr_twi_msg_irq_t v;
    v.u.v = value;
    uint8_t msg = v.u.twi.msg;

    if (msg & (TWI_COND_STOP | TWI_COND_START)) {
        for (int k = 0; k < BUS_SENSORS; k++)
            bus->sensor[k].latched = 0; /* the next read samples anew */
    }
    if (msg & TWI_COND_STOP) {
        bus->addressed = 0;
        bus->expect_reg = 0;
    }
    if (msg & TWI_COND_START) {
        bus->addressed = 0;
        if (device_acks(bus, v.u.twi.addr)) {
            bus->addressed = v.u.twi.addr;
            bus->expect_reg = !(v.u.twi.addr & 1u);
            bus->transactions++;
            avr_raise_irq(bus->to_master, avr_twi_irq_msg(TWI_COND_ACK, v.u.twi.addr, 1));
        }
    }
    if (!bus->addressed)
        return;
    if ((msg & TWI_COND_WRITE) && on_write(bus, v.u.twi.data))
        avr_raise_irq(bus->to_master, avr_twi_irq_msg(TWI_COND_ACK, bus->addressed, 1));
    if (msg & TWI_COND_READ)
        avr_raise_irq(bus->to_master, avr_twi_irq_msg(TWI_COND_READ, bus->addressed, on_read(bus)));
}

#define X_SENSOR(k, ch, addr) {(ch), (addr)},
static const uint8_t MAP[BUS_SENSORS][2] = {CM_SENSORS(X_SENSOR)};

void twi_bus_attach(twi_bus_t *bus, avr_t *avr, bus_angle_fn angle, void *ctx)
{
    memset(bus, 0, sizeof *bus);
    bus->avr = avr;
    bus->mux_present = 1;
    bus->mux_addr = CM_MUX_ADDR;
    bus->angle = angle;
    bus->angle_ctx = ctx;
    bus->rng = 0x9E3779B97F4A7C15ull;
    for (int k = 0; k < BUS_SENSORS; k++) {
        bus->sensor[k].mux_channel = MAP[k][0];
        bus->sensor[k].addr = MAP[k][1];
    }
    bus->to_master = avr_io_getirq(avr, AVR_IOCTL_TWI_GETIRQ(0), TWI_IRQ_INPUT);
    avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_TWI_GETIRQ(0), TWI_IRQ_OUTPUT), on_master,
                            bus);
}

void twi_bus_set_fault(twi_bus_t *bus, int k, int fault) { bus->sensor[k].fault = (uint8_t)fault; }

void twi_bus_set_spikes(twi_bus_t *bus, double p) { bus->spike_p = p; }

void twi_bus_set_frozen(twi_bus_t *bus, int k, int frozen)
{
    as5600_t *s = &bus->sensor[k];
    if (frozen && !s->frozen)
        s->frozen_raw = (uint16_t)(bus->angle(bus->angle_ctx, k) & 0x0FFFu);
    s->frozen = (uint8_t)(frozen != 0);
}
