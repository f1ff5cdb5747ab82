/* Who this board is: the reset cause captured before main, the module id in EEPROM. */
#ifndef MODUR_IDENT_H
#define MODUR_IDENT_H

#include <stdint.h>

#include "wire.h"

#define FW_MAJOR 2u
#define FW_MINOR 0u
#define FW_PATCH 0u

/* MCUSR at reset (0x01 power-on, 0x02 external, 0x04 brown-out, 0x08 watchdog, 0x10 JTAG). */
uint8_t ident_reset_cause(void);
/* Load the id from EEPROM (layout in docs/protocol.md, SET_ID); length 0 if none. */
void ident_load(module_id_t *id);
/* Queue the id for writing; the bytes go out one per ident_tick (EEPROM writes
 * take 3.4 ms each on the chip, too long to wait for inside a command). */
void ident_store(const module_id_t *id);
void ident_tick(void);
/* 1 while queued bytes remain. */
uint8_t ident_writing(void);

#endif
