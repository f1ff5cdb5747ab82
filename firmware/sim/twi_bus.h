/* The module's I2C bus as the firmware sees it: a TCA9548A multiplexer with one
 * AS5600 magnetic angle sensor behind each of six channels (the channel map's).
 * Devices are open-drain: when several answer at once (two channels enabled) the
 * master reads the wired AND of their bytes, as on a real bus. */
#ifndef MODUR_SIM_TWI_BUS_H
#define MODUR_SIM_TWI_BUS_H

#include <stdint.h>

#include "sim_avr.h"

#define BUS_SENSORS 6

/* A sensor's failure, numbered as the protocol's sensor status it should produce. */
enum bus_fault {
    BUS_OK = 0,
    BUS_MUX_NACK = 1,  /* the mux refuses a control byte that selects this channel */
    BUS_SENSOR_NACK = 2, /* the AS5600 does not acknowledge (unplugged, broken wire) */
    BUS_NO_MAGNET = 3, /* STATUS.MD clear */
    BUS_MAGNET_WEAK = 4,
    BUS_MAGNET_STRONG = 5,
};

/* Raw 12-bit angle (0..4095) that sensor k measures now. */
typedef uint16_t (*bus_angle_fn)(void *ctx, int k);

typedef struct {
    uint8_t mux_channel, addr; /* from the channel map */
    uint8_t reg;               /* register pointer */
    uint8_t fault;             /* enum bus_fault */
    uint8_t frozen;            /* answers OK with frozen_raw */
    uint16_t frozen_raw;
    uint8_t latched;           /* a read transaction runs: its angle was sampled */
    uint16_t latched_raw;
} as5600_t;

typedef struct {
    avr_t *avr;
    avr_irq_t *to_master;
    int mux_present;
    uint8_t mux_addr, mux_ctrl;
    as5600_t sensor[BUS_SENSORS];
    bus_angle_fn angle;
    void *angle_ctx;
    uint8_t addressed; /* SLA+R/W of the current transaction, 0 if none */
    int expect_reg;    /* next written byte sets an AS5600 register pointer */
    uint32_t transactions;
    double spike_p; /* probability that a read's angle is off by 30 deg (fault knob) */
    uint64_t rng;
} twi_bus_t;

void twi_bus_attach(twi_bus_t *bus, avr_t *avr, bus_angle_fn angle, void *ctx);
void twi_bus_set_fault(twi_bus_t *bus, int k, int fault);
void twi_bus_set_frozen(twi_bus_t *bus, int k, int frozen);
void twi_bus_set_spikes(twi_bus_t *bus, double p);

#endif
