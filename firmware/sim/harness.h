/* Shared state of the simulation harness (harness.c, args.c, knobs.c). */
#ifndef MODUR_SIM_HARNESS_H
#define MODUR_SIM_HARNESS_H

#include <signal.h>
#include <stdint.h>
#include <stdio.h>

#include "sim_avr.h"
#include "uart_pty.h"

#include "channel_map.h"
#include "module_model.h"
#include "twi_bus.h"

#define F_CPU_HZ 16000000ull

typedef struct {
    char port; /* 'A'.. */
    uint8_t bit, active_low;
} relay_pin_t;

#define X_RELAY(m, s, L, b, low, pin) {(#L)[0], (b), (low)},
static const relay_pin_t RELAY[CM_RELAY_COUNT] = {CM_RELAYS(X_RELAY)};

typedef struct {
    const char *elf;
    char module_id[17];
    double speed;
    unsigned long seed;
    double start_rad[MODEL_SLGS];
    int have_start;
    unsigned locked;
    uint16_t removed;
    long boot_delay_ms;
    int reset_on_open;
} harness_args_t;

typedef struct {
    avr_t *avr;
    FILE *events;
    uart_pty_t pty;
    twi_bus_t bus;
    module_model_t model;
    uint16_t motors_on, motors_reverse;
    uint64_t ticks, next_tick; /* model ticks done; harness cycle of the next */
    uint64_t cycle_base; /* cycles before the last restart of simavr's count */
    uint64_t last_rx_cycle, rx_bytes;
    /* Reply latency: from a received delimiter to the next byte sent (cycles). */
    uint64_t delimiter_cycle, reply_count, reply_sum_cycles, reply_max_cycles;
    int awaiting_reply;
    uint64_t starved_ns; /* simulated time not caught up after the harness was starved */
    double speed;
    long boot_delay_ms;
    int inotify_fd;
    int port_opened; /* the chip's output reaches the port (see on_uart_out) */
    volatile sig_atomic_t stop;
} harness_t;

extern harness_t H;

uint64_t harness_now_ns(void);
/* Reset the chip with MCUSR = cause and report it. */
void harness_reset(uint8_t cause, const char *why);
/* Returns 0, or prints the usage and returns -1. */
int harness_parse_args(int argc, char **argv, harness_args_t *out);
/* Commands on stdin, one a line; see knobs.c. */
void knobs_poll_stdin(void);
/* After every instruction: undo an injected hang once the watchdog has reset the chip. */
void knobs_after_step(void);

#endif
