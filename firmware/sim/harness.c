/* The simulated module around the real firmware image: simavr's ATmega2560 at 16 MHz,
 * UART0 on a pseudo-terminal (uart_pty), the relay pins driving the module model of
 * docs/simulated-device.md, and the TWI bus with a TCA9548A and six AS5600.
 *
 * Usage: modur-fw-sim --elf FILE [--module-id ID] [--speed X] [--seed N]
 *          [--start-deg a,b,c,d,e,f] [--locked MASK] [--removed MASK]
 *          [--boot-delay-ms N] [--no-reset-on-open]
 *
 * stdout carries JSON lines only (simavr's own notes go to stderr):
 *   {"event":"ready","pty":"/dev/pts/N",...}   once, first
 *   {"event":"relays","t_ns":..,"on":..,"reverse":..,"last_rx_ns":..}  on every change
 *   {"event":"reset","t_ns":..,"cause":..}     the chip was reset (DTR or watchdog)
 *   {"event":"state",...}                      in answer to "state"
 * stdin takes one command a line (knobs.c): state, quit, and the fault knobs.
 * Simulated time runs at --speed times the wall clock (1 = real time, 0 = unpaced).
 */
#define _GNU_SOURCE
#include <errno.h>
#include <math.h>
#include <poll.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/inotify.h>
#include <time.h>
#include <unistd.h>

#include "avr_eeprom.h"
#include "avr_ioport.h"
#include "avr_uart.h"
#include "sim_avr.h"
#include "sim_elf.h"

#include "harness.h"

harness_t H;

#define MCUSR_ADDR 0x54 /* data-space address of MCUSR on the ATmega2560 */

/* simavr may restart its cycle count at a reset; harness time runs on across resets. */
static uint64_t now_cycles(void) { return H.cycle_base + H.avr->cycle; }

uint64_t harness_now_ns(void) { return now_cycles() * 1000ull / (F_CPU_HZ / 1000000ull); }

static uint64_t wall_ns(void)
{
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return (uint64_t)t.tv_sec * 1000000000ull + (uint64_t)t.tv_nsec;
}

static void emit_relays(void)
{
    fprintf(H.events,
            "{\"event\":\"relays\",\"t_ns\":%llu,\"on\":%u,\"reverse\":%u,\"last_rx_ns\":%llu}\n",
            (unsigned long long)harness_now_ns(), H.motors_on, H.motors_reverse,
            (unsigned long long)(H.last_rx_cycle * 1000ull / (F_CPU_HZ / 1000000ull)));
    fflush(H.events);
}

/* Relay r of the map is energised when its pin is an output at the active level. */
static void update_relays(void)
{
    uint16_t on = 0, reverse = 0;
    uint8_t energised[CM_RELAY_COUNT];
    for (int r = 0; r < CM_RELAY_COUNT; r++) {
        avr_ioport_state_t st;
        avr_ioctl(H.avr, AVR_IOCTL_IOPORT_GETSTATE(RELAY[r].port), &st);
        int out = (st.ddr >> RELAY[r].bit) & 1u, level = (st.port >> RELAY[r].bit) & 1u;
        energised[r] = out && (RELAY[r].active_low ? !level : level);
    }
    for (int i = 0; i < MODEL_MOTORS; i++) {
        uint8_t fwd = energised[2 * i], rev = energised[2 * i + 1];
        /* Both SPDT relays energised put both motor terminals on the supply: no drive. */
        if (fwd != rev) {
            on |= (uint16_t)(1u << i);
            if (rev)
                reverse |= (uint16_t)(1u << i);
        }
    }
    if (on == H.motors_on && reverse == H.motors_reverse)
        return;
    H.motors_on = on;
    H.motors_reverse = reverse;
    module_model_set_relays(&H.model, on, reverse);
    emit_relays();
}

static void on_port_change(struct avr_irq_t *irq, uint32_t value, void *param)
{
    (void)irq, (void)value, (void)param;
    update_relays();
}

static void on_uart_rx(struct avr_irq_t *irq, uint32_t value, void *param)
{
    (void)irq, (void)param;
    H.last_rx_cycle = now_cycles();
    H.rx_bytes++;
    if ((value & 0xFFu) == 0) { /* a delimiter: the reply latency counts from here */
        H.delimiter_cycle = H.last_rx_cycle;
        H.awaiting_reply = 1;
    }
}

/* The first byte the chip sends after a delimiter arrived: one reply-latency sample. */
static void on_uart_tx(struct avr_irq_t *irq, uint32_t value, void *param)
{
    (void)irq, (void)value, (void)param;
    if (!H.awaiting_reply)
        return;
    uint64_t cycles = now_cycles() - H.delimiter_cycle;
    H.awaiting_reply = 0;
    H.reply_count++;
    H.reply_sum_cycles += cycles;
    if (cycles > H.reply_max_cycles)
        H.reply_max_cycles = cycles;
}

#define TICK_CYCLES ((uint64_t)(F_CPU_HZ * MODEL_TICK_S))

/* The model ticks on harness time, not on a simavr cycle timer: a reset cancels
 * those, and the robot does not stop moving because its controller rebooted. */
static void model_ticks_due(void)
{
    while (now_cycles() >= H.next_tick) {
        module_model_tick(&H.model);
        H.ticks++;
        H.next_tick += TICK_CYCLES;
    }
}

/* A no-op timer every 100 us: a sleeping core jumps to its next timer at once, and
 * without this the next timer is the image's 1 ms tick, so a byte from the host
 * would be stamped (and delivered) up to 1 ms late in simulated time. */
#define QUANTUM_CYCLES (F_CPU_HZ / 10000u)

static avr_cycle_count_t on_quantum(avr_t *avr, avr_cycle_count_t when, void *param)
{
    (void)avr, (void)param;
    return when + QUANTUM_CYCLES;
}

static void arm_quantum(void) { avr_cycle_timer_register(H.avr, QUANTUM_CYCLES, on_quantum, NULL); }

static uint16_t bus_angle(void *ctx, int ch) { return module_model_sensor_raw(ctx, ch); }

/* simavr's default sleep callback usleeps; pacing keeps time instead. */
static void sleep_none(avr_t *avr, avr_cycle_count_t how_long) { (void)avr, (void)how_long; }

static void write_eeprom_id(const char *module_id)
{
    /* docs/protocol.md, SET_ID: 'M', '1', length, id. */
    uint8_t image[3 + 16];
    size_t n = strlen(module_id);
    image[0] = 0x4D, image[1] = 0x31, image[2] = (uint8_t)n;
    memcpy(image + 3, module_id, n);
    avr_eeprom_desc_t d = {.ee = image, .offset = 0, .size = (uint32_t)(3 + n)};
    avr_ioctl(H.avr, AVR_IOCTL_EEPROM_SET, &d);
}

static void watch_registers(void)
{
    char seen[8] = {0};
    for (int r = 0; r < CM_RELAY_COUNT; r++) {
        char port = RELAY[r].port;
        avr_irq_register_notify(
            avr_io_getirq(H.avr, AVR_IOCTL_IOPORT_GETIRQ(port), RELAY[r].bit), on_port_change, NULL);
        if (!strchr(seen, port) && strlen(seen) < sizeof seen - 1) {
            seen[strlen(seen)] = port;
            avr_irq_register_notify(
                avr_io_getirq(H.avr, AVR_IOCTL_IOPORT_GETIRQ(port), IOPORT_IRQ_DIRECTION_ALL),
                on_port_change, NULL);
        }
    }
    avr_irq_register_notify(avr_io_getirq(H.avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_INPUT),
                            on_uart_rx, NULL);
    avr_irq_register_notify(avr_io_getirq(H.avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_OUTPUT),
                            on_uart_tx, NULL);
}

void harness_reset(uint8_t cause, const char *why)
{
    avr_reset(H.avr);
    arm_quantum();
    H.avr->data[MCUSR_ADDR] = cause;
    fprintf(H.events, "{\"event\":\"reset\",\"t_ns\":%llu,\"cause\":%u,\"why\":\"%s\"}\n",
            (unsigned long long)harness_now_ns(), cause, why);
    fflush(H.events);
    update_relays();
}

/* The host opening the port toggles DTR, which resets a real Mega; its bootloader
 * then runs before the image, and bytes sent meanwhile are lost. */
static void check_port_opened(uint64_t *t0_wall)
{
    char buf[4096];
    if (H.inotify_fd < 0 || read(H.inotify_fd, buf, sizeof buf) <= 0)
        return;
    harness_reset(0x02, "dtr");
    if (H.boot_delay_ms > 0) {
        struct timespec d = {H.boot_delay_ms / 1000, (long)(H.boot_delay_ms % 1000) * 1000000L};
        nanosleep(&d, NULL);
        *t0_wall += (uint64_t)H.boot_delay_ms * 1000000ull; /* the chip did not run */
    }
    __sync_synchronize();
    H.pty.pty.in.read = H.pty.pty.in.write; /* drop what the chip sent before its reset */
    H.port_opened = 1;
}

/* With reset on open, the chip's bytes reach the port only after a host opened it and
 * so reset the chip, as on a Mega whose host only listens from its open on. Until the
 * harness has seen the open (a loaded machine can delay that by many milliseconds) the
 * power-on HELLO would otherwise reach the host before the reset's, with the wrong
 * reset cause. */
static void on_uart_out(struct avr_irq_t *irq, uint32_t value, void *param)
{
    (void)irq, (void)param;
    if (H.port_opened)
        avr_raise_irq(H.pty.irq + IRQ_UART_PTY_BYTE_IN, value);
}

/* Catching up unpaced after the harness was starved of CPU is limited to this much
 * simulated time. Unpaced, the chip runs about 20 times faster than real time, so
 * catching up a long stall would compress it: every byte the host sent during the
 * stall waits in the pty and arrives at once where simulated time stopped, and the
 * chip then lives through the whole stall in a few wall-clock milliseconds without
 * a byte from a host that never stopped talking (its dead-man would trip on a
 * silence that did not happen). Beyond this bound the chip's clock resumes where it
 * stopped, as if the whole world had paused with it; its clock then runs behind
 * the wall clock, which the host follows from the STATE replies (a real module's
 * crystal never stops, so this is the simulator's business alone). */
#define CATCH_UP_MAX_NS 100000000ull

static void pace(uint64_t *t0_wall)
{
    if (H.speed <= 0)
        return;
    uint64_t sim = harness_now_ns();
    uint64_t wall = (uint64_t)((double)(wall_ns() - *t0_wall) * H.speed);
    if (sim > wall + 200000ull) {
        uint64_t ahead = (uint64_t)((double)(sim - wall) / H.speed);
        struct timespec d = {(time_t)(ahead / 1000000000ull), (long)(ahead % 1000000000ull)};
        nanosleep(&d, NULL);
    } else if (wall > sim + CATCH_UP_MAX_NS) {
        uint64_t excess = wall - sim - CATCH_UP_MAX_NS; /* simulated ns not caught up */
        *t0_wall += (uint64_t)((double)excess / H.speed);
        H.starved_ns += excess;
    }
}

static void on_signal(int sig) { (void)sig, H.stop = 1; }

static int start(const harness_args_t *a)
{
    elf_firmware_t fw;
    memset(&fw, 0, sizeof fw);
    if (elf_read_firmware(a->elf, &fw) != 0) {
        fprintf(stderr, "modur-fw-sim: cannot read %s\n", a->elf);
        return -1;
    }
    H.avr = avr_make_mcu_by_name("atmega2560");
    if (!H.avr)
        return -1;
    avr_init(H.avr);
    H.avr->frequency = (uint32_t)F_CPU_HZ;
    avr_load_firmware(H.avr, &fw);
    H.avr->sleep = sleep_none;
    H.avr->data[MCUSR_ADDR] = 0x01; /* simavr leaves PORF clear at power-on */
    if (a->module_id[0])
        write_eeprom_id(a->module_id);

    model_params_t params;
    module_model_default_params(&params);
    /* A motor the channel map marks unfitted leaves its SLG free. */
    uint16_t removed = (uint16_t)(a->removed | (~CM_MOTOR_MASK & 0x3Fu));
    module_model_init(&H.model, &params, a->have_start ? a->start_rad : NULL, a->locked, removed,
                      a->seed);
    twi_bus_attach(&H.bus, H.avr, bus_angle, &H.model);
    watch_registers();
    H.next_tick = TICK_CYCLES;
    arm_quantum();
    uart_pty_init(H.avr, &H.pty);
    uart_pty_connect(&H.pty, '0');
    H.port_opened = !a->reset_on_open;
    if (a->reset_on_open) { /* the chip's output passes the gate of on_uart_out */
        avr_irq_t *out = avr_io_getirq(H.avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_OUTPUT);
        avr_unconnect_irq(out, H.pty.irq + IRQ_UART_PTY_BYTE_IN);
        avr_irq_register_notify(out, on_uart_out, NULL);
    }

    H.inotify_fd = -1;
    if (a->reset_on_open) {
        H.inotify_fd = inotify_init1(IN_NONBLOCK | IN_CLOEXEC);
        if (H.inotify_fd >= 0 && inotify_add_watch(H.inotify_fd, H.pty.pty.slavename, IN_OPEN) < 0)
            fprintf(stderr, "modur-fw-sim: cannot watch %s: %s\n", H.pty.pty.slavename,
                    strerror(errno));
    }
    return 0;
}

int main(int argc, char **argv)
{
    harness_args_t args;
    if (harness_parse_args(argc, argv, &args) != 0)
        return 2;
    /* JSON events keep the real stdout; simavr's printf notes go to stderr. */
    H.events = fdopen(dup(1), "w");
    dup2(2, 1);
    H.speed = args.speed;
    H.boot_delay_ms = args.boot_delay_ms;
    if (start(&args) != 0)
        return 1;
    signal(SIGTERM, on_signal);
    signal(SIGINT, on_signal);
    signal(SIGPIPE, SIG_IGN);
    fprintf(H.events,
            "{\"event\":\"ready\",\"pty\":\"%s\",\"module_id\":\"%s\",\"pid\":%d,\"t_ns\":0}\n",
            H.pty.pty.slavename, args.module_id, (int)getpid());
    fflush(H.events);

    uint64_t t0 = wall_ns();
    uint64_t next_check = 0;
    avr_cycle_count_t last_cycle = 0;
    while (!H.stop) {
        int state = avr_run(H.avr);
        if (state == cpu_Done || state == cpu_Crashed) {
            fprintf(stderr, "modur-fw-sim: the core stopped (state %d)\n", state);
            break;
        }
        if (H.avr->cycle < last_cycle) { /* a reset restarted the count, cancelled timers */
            H.cycle_base += last_cycle;
            arm_quantum();
        }
        last_cycle = H.avr->cycle;
        knobs_after_step();
        model_ticks_due();
        /* Every 100 us of simulated time: keep pace, look at stdin and the port. */
        if (now_cycles() >= next_check) {
            next_check = now_cycles() + F_CPU_HZ / 10000u;
            pace(&t0);
            knobs_poll_stdin();
            check_port_opened(&t0);
        }
    }
    /* No uart_pty_stop: its thread can sit in a blocking read of the pty; the
     * process exit ends it and closes the pty. */
    fflush(H.events);
    return 0;
}
