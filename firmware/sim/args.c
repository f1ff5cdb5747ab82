#define _GNU_SOURCE
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "harness.h"

static void usage(void)
{
    fprintf(stderr,
            "usage: modur-fw-sim --elf FILE [--module-id ID] [--speed X] [--seed N]\n"
            "         [--start-deg a,b,c,d,e,f] [--locked MASK] [--removed MASK]\n"
            "         [--boot-delay-ms N] [--no-reset-on-open]\n");
}

static int id_ok(const char *id)
{
    size_t n = strlen(id);
    if (n > 16)
        return 0;
    for (size_t i = 0; i < n; i++) {
        char c = id[i];
        if (!((c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9') ||
              c == '_' || c == '-'))
            return 0;
    }
    return 1;
}

static int parse_start(const char *text, double out[MODEL_SLGS])
{
    char *end;
    for (int i = 0; i < MODEL_SLGS; i++) {
        double deg = strtod(text, &end);
        if (end == text || deg < 60.0 || deg > 180.0)
            return -1;
        out[i] = deg * M_PI / 180.0;
        text = end;
        if (i < MODEL_SLGS - 1) {
            if (*text != ',')
                return -1;
            text++;
        }
    }
    return *text ? -1 : 0;
}

int harness_parse_args(int argc, char **argv, harness_args_t *a)
{
    memset(a, 0, sizeof *a);
    a->speed = 1.0;
    a->boot_delay_ms = 50;
    a->reset_on_open = 1;
    for (int i = 1; i < argc; i++) {
        const char *k = argv[i], *v = i + 1 < argc ? argv[i + 1] : NULL;
        int ok = 1;
        if (strcmp(k, "--no-reset-on-open") == 0) {
            a->reset_on_open = 0;
            continue;
        }
        if (!v)
            ok = 0;
        else if (strcmp(k, "--elf") == 0)
            a->elf = v;
        else if (strcmp(k, "--module-id") == 0 && id_ok(v))
            strcpy(a->module_id, v);
        else if (strcmp(k, "--speed") == 0)
            a->speed = atof(v);
        else if (strcmp(k, "--seed") == 0)
            a->seed = strtoul(v, NULL, 10);
        else if (strcmp(k, "--start-deg") == 0)
            ok = parse_start(v, a->start_rad) == 0, a->have_start = 1;
        else if (strcmp(k, "--locked") == 0)
            a->locked = (unsigned)strtoul(v, NULL, 0) & 0xFu;
        else if (strcmp(k, "--removed") == 0)
            a->removed = (uint16_t)(strtoul(v, NULL, 0) & 0x3Fu);
        else if (strcmp(k, "--boot-delay-ms") == 0)
            a->boot_delay_ms = strtol(v, NULL, 10);
        else
            ok = 0;
        if (!ok) {
            fprintf(stderr, "modur-fw-sim: bad argument %s %s\n", k, v ? v : "");
            usage();
            return -1;
        }
        i++;
    }
    if (!a->elf) {
        usage();
        return -1;
    }
    return 0;
}
