/* Connector sequences: lock = thrust, rotate-to-lock, hold (one motor forward, the
 * phases timed, not sensed); release = the motor in reverse. Connector c drives
 * motor 6 + c; its time limit is the sum of the phase times. */
#ifndef MODUR_CONNECTORS_H
#define MODUR_CONNECTORS_H

#include <stdint.h>

#include "wire.h"

void connectors_init(void);
/* 1 while a lock or release runs on connector c. */
uint8_t connectors_busy(uint8_t c);
/* Start (lock, release) or abort a checked command. */
void connectors_command(const connector_cmd_t *cmd, uint32_t now_ms);
/* Abort every running sequence (STOP, dead-man): phase ABORTED, motor off. */
void connectors_abort_all(uint32_t now_ms);
/* Advance the phases; finished sequences turn their motor off. */
void connectors_tick(uint32_t now_ms);
uint8_t connectors_phase(uint8_t c);

#endif
