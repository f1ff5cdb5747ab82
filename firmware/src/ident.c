#include "ident.h"

#include <avr/eeprom.h>
#include <avr/io.h>
#include <avr/wdt.h>
#include <string.h>

#define EE_MAGIC0 0x4Du /* 'M' */
#define EE_MAGIC1 0x31u /* '1' */
#define EE_IMAGE (3u + MAX_ID_LENGTH)

static uint8_t g_reset_cause __attribute__((section(".noinit")));
static uint8_t g_image[EE_IMAGE];
static uint8_t g_next, g_end; /* bytes [g_next, g_end) of g_image still to write */

/* Runs before main and before the C runtime clears memory: after a watchdog reset
 * the watchdog stays enabled (WDRF keeps WDE set) and would fire again during
 * start-up unless it is turned off this early. */
void ident_capture_reset(void) __attribute__((naked, used, section(".init3")));
void ident_capture_reset(void)
{
    g_reset_cause = MCUSR;
    MCUSR = 0;
    wdt_disable();
}

uint8_t ident_reset_cause(void) { return g_reset_cause & 0x1Fu; }

void ident_load(module_id_t *id)
{
    uint8_t head[3];
    eeprom_read_block(head, (const void *)0, 3);
    id->len = 0;
    if (head[0] != EE_MAGIC0 || head[1] != EE_MAGIC1 || head[2] > MAX_ID_LENGTH)
        return;
    eeprom_read_block(id->id, (const void *)3, head[2]);
    if (wire_id_chars_ok(id->id, head[2]))
        id->len = head[2];
}

void ident_store(const module_id_t *id)
{
    g_image[0] = EE_MAGIC0;
    g_image[1] = EE_MAGIC1;
    g_image[2] = id->len;
    memcpy(g_image + 3, id->id, id->len);
    g_next = 0;
    g_end = (uint8_t)(3u + id->len);
}

void ident_tick(void)
{
    while (g_next < g_end && eeprom_is_ready()) {
        uint8_t *addr = (uint8_t *)(uintptr_t)g_next;
        if (eeprom_read_byte(addr) != g_image[g_next]) {
            eeprom_write_byte(addr, g_image[g_next++]);
            return; /* one write at a time, without waiting for it */
        }
        g_next++;
    }
}

uint8_t ident_writing(void) { return g_next < g_end; }
