/* The module's own SLG loop (docs/protocol.md, "Setpoint streaming"): the queue of
 * time-stamped setpoint segments, and at every control pass a relay decision per
 * SLG on its own encoder. hw_bridge/sim/tracker.py is the same algorithm. */
#ifndef MODUR_TRACKER_H
#define MODUR_TRACKER_H

#include <stdint.h>

#include "wire.h"

/* NACK reason for queueing s at now_ms, or NACK_NONE. */
uint8_t tracker_refusal(const segment_t *s, uint32_t now_ms);
void tracker_push(const segment_t *s);
/* Empty the queue; the motors the tracker drives stop. */
void tracker_halt(uint32_t now_ms);
uint8_t tracker_queued(void);
/* Id of the segment whose window holds now_ms, 0xFFFF if none. */
uint16_t tracker_active_id(uint32_t now_ms);
/* One control pass: returns fault bits to latch (FAULT_STALL, FAULT_SENSOR) or 0. */
uint16_t tracker_control(uint32_t now_ms);
uint8_t tracker_fault_slg(void);
void tracker_clear_fault_slg(void);
uint16_t tracker_loops(void);

#endif
