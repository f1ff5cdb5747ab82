/* The six AS5600 angle sensors, one per SLG, behind the TCA9548A multiplexer. */
#ifndef MODUR_SENSORS_H
#define MODUR_SENSORS_H

#include <stdint.h>

/* Read every sensor now: status[k] (enum sensor_status) and raw[k] (RAW ANGLE
 * 0..4095, RAW_INVALID unless the status is OK). Leaves the multiplexer with no
 * channel selected. Bounded in time: each bus transaction has its own limit. */
void sensors_read_all(uint8_t status[], uint16_t raw[]);

#endif
