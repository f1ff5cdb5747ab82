/* The mechanics of one MODUR module around the chip, as docs/simulated-device.md
 * specifies them for every simulated device: SLG drive angles moved by the relays
 * at a fixed rate, the compliant equilibrium pose with gravity sag, the load stall,
 * the connector hooks, and what the AS5600s measure (offset and noise). Radians. */
#ifndef MODUR_SIM_MODULE_MODEL_H
#define MODUR_SIM_MODULE_MODEL_H

#include <stdint.h>

#define MODEL_SLGS 6
#define MODEL_CONNECTORS 4
#define MODEL_MOTORS (MODEL_SLGS + MODEL_CONNECTORS)
#define MODEL_TICK_S 0.005

typedef struct {
    double slg_rate_rad_s;     /* omega */
    double stall_conflict_rad; /* e_stall */
    double gravity_weight;     /* c_g */
    double gravity_dir[3];     /* unit, module frame {O} */
    double offset_rad[MODEL_SLGS]; /* o[i] = 2 alpha + u[i] */
    double noise_lsb;
    double hook_lock_s, hook_release_s;
} model_params_t;

typedef struct {
    model_params_t params;
    double s[MODEL_SLGS];    /* drive angles */
    double pose[5];          /* phi_A, phi_B, theta_B, phi_C, theta_C (input D) */
    double hook[MODEL_CONNECTORS];
    int8_t dir[MODEL_MOTORS]; /* -1, 0, +1 from the relays */
    uint16_t removed;         /* bit i: SLG motor i not fitted (its SLG is free) */
    uint16_t stalled;         /* bit i: motor i energised but not moving (fault knob) */
    uint64_t rng;
} module_model_t;

void module_model_default_params(model_params_t *p);
/* Start at drive angles start_rad (NULL: the regular tetrahedron), hooks locked
 * per bit of locked_mask. Settles the pose. */
void module_model_init(module_model_t *m, const model_params_t *p, const double *start_rad,
                       unsigned locked_mask, uint16_t removed, uint64_t seed);
/* Relay state: bit i of on = motor i energised, bit i of reverse = in reverse. */
void module_model_set_relays(module_model_t *m, uint16_t on, uint16_t reverse);
/* Advance one tick of MODEL_TICK_S. */
void module_model_tick(module_model_t *m);
/* The actual six SLG angles delta_i(p) of the equilibrium pose. */
void module_model_slg(const module_model_t *m, double out[MODEL_SLGS]);
/* RAW ANGLE (0..4095) that sensor i reads now, noise included. */
uint16_t module_model_sensor_raw(module_model_t *m, int i);

#endif
