/* Commands on the harness's stdin, one a line:
 *   state                     print the module's state as a JSON line
 *   quit                      end the simulation
 *   stuck I                   sensor I answers OK with its angle frozen
 *   sensor_fail I:CODE        sensor I fails as status CODE 1..5 (protocol section 7)
 *   sensor_ok I               sensor I healthy again
 *   mux off | mux on          the TCA9548A stops or starts answering
 *   stall I | unstall I       motor I runs without moving (or moves again)
 *   hang                      the image stops in its loop; the watchdog must reset it
 *   bus_hang | bus_ok         the TWI never completes a step (SCL held low, as a hung
 *                             slave does): the image's time limits must fire
 *   spike P                   each sensor read is off by 30 deg with probability P
 * The names follow the Python simulated device's fault knobs. */
#define _GNU_SOURCE
#include <math.h>
#include <poll.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "harness.h"

static char g_line[256];
static size_t g_len;
static struct {
    int active;
    uint32_t addr;
    uint8_t saved[2];
} g_hang;

static int g_bus_hang;

static void emit_error(const char *what, const char *line)
{
    fprintf(H.events, "{\"event\":\"error\",\"message\":\"%s: %s\"}\n", what, line);
    fflush(H.events);
}

static void emit_state(void)
{
    double actual[MODEL_SLGS];
    module_model_slg(&H.model, actual);
    fprintf(H.events,
            "{\"event\":\"state\",\"t_ns\":%llu,\"on\":%u,\"reverse\":%u,\"rx_bytes\":%llu,"
            "\"twi_transactions\":%u,\"hung\":%s,\"ticks\":%llu,\"starved_ns\":%llu,"
            "\"drive_deg\":[",
            (unsigned long long)harness_now_ns(), H.motors_on, H.motors_reverse,
            (unsigned long long)H.rx_bytes, H.bus.transactions, g_hang.active ? "true" : "false", (unsigned long long)H.ticks,
            (unsigned long long)H.starved_ns);
    for (int i = 0; i < MODEL_SLGS; i++)
        fprintf(H.events, "%s%.6f", i ? "," : "", H.model.s[i] * 180.0 / M_PI);
    fprintf(H.events, "],\"slg_deg\":[");
    for (int i = 0; i < MODEL_SLGS; i++)
        fprintf(H.events, "%s%.6f", i ? "," : "", actual[i] * 180.0 / M_PI);
    fprintf(H.events, "],\"reply_latency_us\":{\"count\":%llu,\"mean\":%.1f,\"max\":%.1f}",
            (unsigned long long)H.reply_count,
            H.reply_count ? (double)H.reply_sum_cycles / (double)H.reply_count / 16.0 : 0.0,
            (double)H.reply_max_cycles / 16.0);
    fprintf(H.events, ",\"hooks\":[");
    for (int c = 0; c < MODEL_CONNECTORS; c++)
        fprintf(H.events, "%s%.4f", c ? "," : "", H.model.hook[c]);
    fprintf(H.events, "]}\n");
    fflush(H.events);
}

/* A hung loop: RJMP .-2 at the next instruction, so only interrupts still run and
 * nothing feeds the watchdog. The original word comes back when the chip resets. */
static void hang(void)
{
    if (g_hang.active)
        return;
    g_hang.addr = H.avr->pc;
    memcpy(g_hang.saved, H.avr->flash + g_hang.addr, 2);
    H.avr->flash[g_hang.addr] = 0xFF;
    H.avr->flash[g_hang.addr + 1] = 0xCF;
    g_hang.active = 1;
}

void knobs_after_step(void)
{
    /* A hung bus: the TWI interrupt never arrives, because TWIE (TWCR bit 0, data
     * address 0xBC) is cleared as soon as the image sets it. */
    if (g_bus_hang)
        H.avr->data[0xBC] &= (uint8_t)~1u;
    /* simavr's watchdog reset sets WDRF in MCUSR (0x54); the image clears it in its
     * first instructions, so this sees it at least once. */
    if (g_hang.active && (H.avr->data[0x54] & 0x08u)) {
        memcpy(H.avr->flash + g_hang.addr, g_hang.saved, 2);
        g_hang.active = 0;
        fprintf(H.events, "{\"event\":\"reset\",\"t_ns\":%llu,\"cause\":8,\"why\":\"watchdog\"}\n",
                (unsigned long long)harness_now_ns());
        fflush(H.events);
    }
}

static int channel(const char *text, int limit)
{
    char *end;
    long ch = strtol(text, &end, 10);
    return (end != text && ch >= 0 && ch < limit) ? (int)ch : -1;
}

static void command(const char *line)
{
    int ch;
    const char *arg = strchr(line, ' ');
    arg = arg ? arg + 1 : "";
    if (strcmp(line, "state") == 0) {
        emit_state();
    } else if (strcmp(line, "quit") == 0) {
        H.stop = 1;
    } else if (strcmp(line, "hang") == 0 || strcmp(line, "reboot") == 0) {
        hang();
    } else if (strcmp(line, "bus_hang") == 0 || strcmp(line, "bus_ok") == 0) {
        g_bus_hang = strcmp(line, "bus_hang") == 0;
    } else if (strcmp(line, "mux off") == 0 || strcmp(line, "mux on") == 0) {
        H.bus.mux_present = strcmp(line, "mux on") == 0;
    } else if (strncmp(line, "stuck ", 6) == 0 && (ch = channel(arg, BUS_SENSORS)) >= 0) {
        twi_bus_set_frozen(&H.bus, ch, 1);
    } else if (strncmp(line, "sensor_ok ", 10) == 0 && (ch = channel(arg, BUS_SENSORS)) >= 0) {
        twi_bus_set_frozen(&H.bus, ch, 0);
        twi_bus_set_fault(&H.bus, ch, 0);
    } else if (strncmp(line, "sensor_fail ", 12) == 0 && (ch = channel(arg, BUS_SENSORS)) >= 0 &&
               strchr(arg, ':') && atoi(strchr(arg, ':') + 1) >= 1 &&
               atoi(strchr(arg, ':') + 1) <= 5) {
        twi_bus_set_fault(&H.bus, ch, atoi(strchr(arg, ':') + 1));
    } else if (strncmp(line, "spike ", 6) == 0 && atof(arg) >= 0.0 && atof(arg) <= 1.0) {
        twi_bus_set_spikes(&H.bus, atof(arg));
    } else if (strncmp(line, "stall ", 6) == 0 && (ch = channel(arg, MODEL_MOTORS)) >= 0) {
        H.model.stalled |= (uint16_t)(1u << ch);
    } else if (strncmp(line, "unstall ", 8) == 0 && (ch = channel(arg, MODEL_MOTORS)) >= 0) {
        H.model.stalled &= (uint16_t)~(1u << ch);
    } else {
        emit_error("unknown command", line);
    }
}

void knobs_poll_stdin(void)
{
    struct pollfd p = {.fd = 0, .events = POLLIN};
    if (poll(&p, 1, 0) <= 0)
        return;
    ssize_t n = read(0, g_line + g_len, sizeof g_line - 1 - g_len);
    if (n <= 0) { /* the parent went away: end with it */
        H.stop = 1;
        return;
    }
    g_len += (size_t)n;
    char *nl;
    while ((nl = memchr(g_line, '\n', g_len)) != NULL) {
        *nl = 0;
        command(g_line);
        size_t used = (size_t)(nl - g_line) + 1;
        memmove(g_line, nl + 1, g_len - used);
        g_len -= used;
    }
    if (g_len == sizeof g_line - 1)
        g_len = 0; /* an overlong line: drop it */
}
