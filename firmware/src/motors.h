/* The ten motors behind their relays (an H-bridge of two SPDT relays each), with a
 * hard time limit on every run and a dead time before reversing. Motor indices and
 * relay pins come from the generated channel map (channel_map.h). */
#ifndef MODUR_MOTORS_H
#define MODUR_MOTORS_H

#include <stdint.h>

/* Every relay released and its pin driven to the inactive level. Call first. */
void motors_init(void);
/* Run motor i forward (dir 1) or reverse (dir 2) for at most duration_ms from now;
 * an opposite run is released first and waits out the reversal dead time, which
 * counts towards the duration. dir 0 stops the motor. */
void motors_run(uint8_t i, uint8_t dir, uint16_t duration_ms, uint32_t now_ms);
void motors_stop(uint8_t i, uint32_t now_ms);
void motors_stop_all(uint32_t now_ms);
/* Close relays whose dead time ended, open those whose time ran out. */
void motors_tick(uint32_t now_ms);
/* Bit i: motor i's relay energised now; reverse: the reverse relay. */
uint16_t motors_on_mask(void);
uint16_t motors_reverse_mask(void);
/* Bit i: motor i commanded to run (energised or waiting out its dead time). */
uint16_t motors_running_mask(void);

#endif
