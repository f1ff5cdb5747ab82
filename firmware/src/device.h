/* The protocol's device side (docs/protocol.md, sections 3 to 5): sequence window
 * and stored reply, command execution, latched faults and the dead-man. */
#ifndef MODUR_DEVICE_H
#define MODUR_DEVICE_H

#include <stdint.h>

#include "frame.h"

/* Initialise, and send HELLO. Motors, connectors and the TWI must be initialised. */
void device_init(uint32_t now_ms);
/* A frame that passed COBS, size and CRC, received at now_ms. Sends its reply. */
void device_frame(const frame_t *frame, uint32_t now_ms);
/* Time-driven work: the dead-man. */
void device_tick(uint32_t now_ms);

#endif
