/* The six AS5600 angle sensors, one per SLG, behind the TCA9548A multiplexer. */
#ifndef MODUR_SENSORS_H
#define MODUR_SENSORS_H

#include <stdint.h>

/* Read every sensor now: status[k] (enum sensor_status) and raw[k] (RAW ANGLE
 * 0..4095, RAW_INVALID unless the status is OK). Leaves the multiplexer with no
 * channel selected. Bounded in time: each bus transaction has its own limit. */
void sensors_read_all(uint8_t status[], uint16_t raw[]);
/* One plausible reading of channel k (a rejected one is read again; IMPLAUSIBLE when
 * that is rejected too). timeouts counts timed-out transactions of the caller's pass. */
uint8_t sensors_sample(uint8_t k, uint16_t *raw, uint8_t *timeouts);
/* Select no mux channel (skipped on a hung bus). */
void sensors_deselect(uint8_t timeouts);
/* Readings rejected as implausible since reset (saturates). */
uint16_t sensors_rejected(void);
/* A difference of two counts the shorter way round: -2048..2047. */
int16_t sensors_wrap(int16_t diff);

#endif
