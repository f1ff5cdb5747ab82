#define _GNU_SOURCE
#include "module_model.h"

#include "model_params.h"

#include <math.h>
#include <string.h>

#define DEG (M_PI / 180.0)
#define SLG_MIN (60.0 * DEG)
#define SLG_MAX (180.0 * DEG)
#define JAC_STEP 1e-6

/* SLG i joins connectors PAIR_I[i] and PAIR_J[i] (0..3 = A..D): AB AC AD BC BD CD. */
static const int PAIR_I[MODEL_SLGS] = {0, 0, 0, 1, 1, 2};
static const int PAIR_J[MODEL_SLGS] = {1, 2, 3, 2, 3, 3};

/* The defaults are hw_bridge/sim/model_params.json's, the Python device's table
 * (generated into model_params.h by tools/gen_model_params.py). */
void module_model_default_params(model_params_t *p)
{
    static const double mounting_deg[MODEL_SLGS] = MP_MOUNTING_ERROR_DEG;
    static const double gravity_dir[3] = MP_GRAVITY_DIR;
    memset(p, 0, sizeof *p);
    p->slg_rate_rad_s = MP_SLG_RATE_DEG_S * DEG;
    p->stall_conflict_rad = MP_STALL_CONFLICT_DEG * DEG;
    p->gravity_weight = MP_GRAVITY_WEIGHT;
    for (int k = 0; k < 3; k++)
        p->gravity_dir[k] = gravity_dir[k];
    for (int i = 0; i < MODEL_SLGS; i++)
        p->offset_rad[i] = MP_SENSOR_OFFSET_DEG * DEG + mounting_deg[i] * DEG;
    p->noise_lsb = MP_NOISE_LSB;
    p->hook_lock_s = MP_HOOK_LOCK_S;
    p->hook_release_s = MP_HOOK_RELEASE_S;
}

static void unit(double phi, double theta, double v[3])
{
    v[0] = cos(phi) * cos(theta);
    v[1] = cos(phi) * sin(theta);
    v[2] = sin(phi);
}

/* Connector vectors A, B, C, D of a pose with input D (docs/model.md). */
static void vectors(const double pose[5], double v[4][3])
{
    unit(pose[0], 0.0, v[0]);
    unit(pose[1], pose[2], v[1]);
    unit(pose[3], pose[4], v[2]);
    v[3][0] = 0.0, v[3][1] = 0.0, v[3][2] = -1.0;
}

static void pose_to_slg(const double pose[5], double delta[MODEL_SLGS])
{
    double v[4][3];
    vectors(pose, v);
    for (int i = 0; i < MODEL_SLGS; i++) {
        const double *p = v[PAIR_I[i]], *q = v[PAIR_J[i]];
        double cx = p[1] * q[2] - p[2] * q[1], cy = p[2] * q[0] - p[0] * q[2],
               cz = p[0] * q[1] - p[1] * q[0];
        /* atan2 of |p x q| and p . q: accurate near 0 and near pi. */
        delta[i] = atan2(sqrt(cx * cx + cy * cy + cz * cz), p[0] * q[0] + p[1] * q[1] + p[2] * q[2]);
    }
}

/* G(p) = -sum over A, B, C of p_X . g: the free connectors' height against gravity. */
static double gravity_height(const module_model_t *m, const double pose[5])
{
    double v[4][3], h = 0.0;
    vectors(pose, v);
    for (int x = 0; x < 3; x++)
        for (int k = 0; k < 3; k++)
            h -= v[x][k] * m->params.gravity_dir[k];
    return h;
}

/* Solve the 5x5 system a x = b in place (Gaussian elimination, partial pivoting). */
static void solve5(double a[5][5], double b[5])
{
    for (int c = 0; c < 5; c++) {
        int piv = c;
        for (int r = c + 1; r < 5; r++)
            if (fabs(a[r][c]) > fabs(a[piv][c]))
                piv = r;
        for (int k = 0; k < 5; k++) {
            double t = a[c][k];
            a[c][k] = a[piv][k], a[piv][k] = t;
        }
        double t = b[c];
        b[c] = b[piv], b[piv] = t;
        for (int r = c + 1; r < 5; r++) {
            double f = a[r][c] / a[c][c];
            for (int k = c; k < 5; k++)
                a[r][k] -= f * a[c][k];
            b[r] -= f * b[c];
        }
    }
    for (int c = 4; c >= 0; c--) {
        for (int k = c + 1; k < 5; k++)
            b[c] -= a[c][k] * b[k];
        b[c] /= a[c][c];
    }
}

/* Damped Gauss-Newton on E(p) = sum k_i (delta_i(p) - s_i)^2 + c_g G(p), from the
 * current pose (docs/simulated-device.md, "Compliance"). */
static void settle(module_model_t *m, int max_iter)
{
    for (int it = 0; it < max_iter; it++) {
        double r[MODEL_SLGS], jac[MODEL_SLGS][5], dg[5], w[MODEL_SLGS];
        pose_to_slg(m->pose, r);
        double g0 = gravity_height(m, m->pose);
        for (int i = 0; i < MODEL_SLGS; i++) {
            r[i] -= m->s[i];
            w[i] = (m->removed >> i) & 1u ? 0.0 : 1.0;
        }
        for (int k = 0; k < 5; k++) {
            double p[5], d[MODEL_SLGS];
            memcpy(p, m->pose, sizeof p);
            p[k] += JAC_STEP;
            pose_to_slg(p, d);
            for (int i = 0; i < MODEL_SLGS; i++)
                jac[i][k] = (d[i] - m->s[i] - r[i]) / JAC_STEP;
            dg[k] = (gravity_height(m, p) - g0) / JAC_STEP;
        }
        double hess[5][5], grad[5];
        for (int a = 0; a < 5; a++) {
            grad[a] = m->params.gravity_weight * dg[a];
            for (int i = 0; i < MODEL_SLGS; i++)
                grad[a] += 2.0 * jac[i][a] * w[i] * r[i];
            for (int b = 0; b < 5; b++) {
                hess[a][b] = a == b ? 1e-6 : 0.0;
                for (int i = 0; i < MODEL_SLGS; i++)
                    hess[a][b] += 2.0 * jac[i][a] * w[i] * jac[i][b];
            }
        }
        solve5(hess, grad);
        double biggest = 0.0;
        for (int k = 0; k < 5; k++) {
            m->pose[k] -= grad[k];
            biggest = fmax(biggest, fabs(grad[k]));
        }
        if (biggest < 1e-7)
            break;
    }
}

/* Closed-form start from five angles (AD, BD, CD, AB, AC): C at theta in (0, pi),
 * B in (pi, 2 pi), as kinematics.module does. */
static void initial_pose(const double s[MODEL_SLGS], double pose[5])
{
    double phi_a = s[2] - M_PI / 2, phi_b = s[4] - M_PI / 2, phi_c = s[5] - M_PI / 2;
    double den_b = cos(phi_a) * cos(phi_b), den_c = cos(phi_a) * cos(phi_c);
    double cb = (cos(s[0]) - sin(phi_a) * sin(phi_b)) / (fabs(den_b) > 1e-9 ? den_b : 1e-9);
    double cc = (cos(s[1]) - sin(phi_a) * sin(phi_c)) / (fabs(den_c) > 1e-9 ? den_c : 1e-9);
    pose[0] = phi_a;
    pose[1] = phi_b;
    pose[2] = 2 * M_PI - acos(fmax(-1.0, fmin(1.0, cb)));
    pose[3] = phi_c;
    pose[4] = acos(fmax(-1.0, fmin(1.0, cc)));
}

void module_model_init(module_model_t *m, const model_params_t *p, const double *start_rad,
                       unsigned locked_mask, uint16_t removed, uint64_t seed)
{
    memset(m, 0, sizeof *m);
    m->params = *p;
    for (int i = 0; i < MODEL_SLGS; i++) {
        double s = start_rad ? start_rad[i] : acos(-1.0 / 3.0);
        m->s[i] = fmin(SLG_MAX, fmax(SLG_MIN, s));
    }
    for (int c = 0; c < MODEL_CONNECTORS; c++)
        m->hook[c] = (locked_mask >> c) & 1u ? 1.0 : 0.0;
    m->removed = removed;
    m->rng = seed * 0x9E3779B97F4A7C15ull + 0x2545F4914F6CDD1Dull;
    initial_pose(m->s, m->pose);
    settle(m, 50);
}

void module_model_set_relays(module_model_t *m, uint16_t on, uint16_t reverse)
{
    for (int i = 0; i < MODEL_MOTORS; i++)
        m->dir[i] = (int8_t)(!((on >> i) & 1u) ? 0 : ((reverse >> i) & 1u) ? -1 : 1);
}

void module_model_slg(const module_model_t *m, double out[MODEL_SLGS])
{
    pose_to_slg(m->pose, out);
}

void module_model_tick(module_model_t *m)
{
    double actual[MODEL_SLGS];
    pose_to_slg(m->pose, actual);
    int moved = 0;
    for (int i = 0; i < MODEL_SLGS; i++) {
        int d = m->dir[i];
        /* Load stall: pushing further against the structure's conflict. */
        if (!d || ((m->removed | m->stalled) >> i) & 1u ||
            d * (m->s[i] - actual[i]) >= m->params.stall_conflict_rad)
            continue;
        double s = fmin(SLG_MAX, fmax(SLG_MIN, m->s[i] + d * m->params.slg_rate_rad_s * MODEL_TICK_S));
        moved |= s != m->s[i];
        m->s[i] = s;
    }
    for (int c = 0; c < MODEL_CONNECTORS; c++) {
        int d = m->dir[MODEL_SLGS + c];
        if ((m->stalled >> (MODEL_SLGS + c)) & 1u)
            continue;
        if (d > 0)
            m->hook[c] = fmin(1.0, m->hook[c] + MODEL_TICK_S / m->params.hook_lock_s);
        else if (d < 0)
            m->hook[c] = fmax(0.0, m->hook[c] - MODEL_TICK_S / m->params.hook_release_s);
    }
    if (moved)
        settle(m, 8);
}

/* xorshift64* and Box-Muller: any generator with the same distribution conforms. */
static double uniform01(module_model_t *m)
{
    m->rng ^= m->rng >> 12;
    m->rng ^= m->rng << 25;
    m->rng ^= m->rng >> 27;
    return ((double)((m->rng * 0x2545F4914F6CDD1Dull) >> 11) + 0.5) / 9007199254740992.0;
}

static double normal(module_model_t *m)
{
    return sqrt(-2.0 * log(uniform01(m))) * cos(2.0 * M_PI * uniform01(m));
}

uint16_t module_model_sensor_raw(module_model_t *m, int i)
{
    double angle = m->s[i];
    if ((m->removed >> i) & 1u) {
        double actual[MODEL_SLGS];
        pose_to_slg(m->pose, actual);
        angle = actual[i]; /* the free linkage: no load in it */
    }
    double lsb = (angle - m->params.offset_rad[i]) / (2.0 * M_PI) * 4096.0;
    long raw = lround(lsb + m->params.noise_lsb * normal(m));
    return (uint16_t)(((raw % 4096) + 4096) % 4096);
}
