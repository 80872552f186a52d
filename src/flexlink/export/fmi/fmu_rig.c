/* fmu_rig.c: the rig (DC motor with stick-slip friction and brake, modal link) as an FMU
 * model (hooks of fmu_model.h). Port of flexlink.sim.stepper.HybridStepper: between two
 * samples the inputs are held (zero-order hold); in each motor regime (slipping in
 * direction d with friction d Gamma_c, or locked: stuck or braked) the plant is linear
 * and advanced with its exact ZOH propagators Phi(Ts / 2^k), Gamma(Ts / 2^k), computed
 * by flexlink at export (matrix exponentials) and written into flexlink_rig_parameters.h.
 * Regime changes (omega_m reaching zero; the drive torque n K_m V_m - Gamma_hub leaving
 * the static band) are bracketed by the same binary search on the dyadic grid, to
 * Ts / 2^FLEXLINK_RIG_LEVELS.
 *
 * Outputs at a communication point: theta_m, gamma_coup (the strain reading sees the PEA
 * voltage applied over the last step), theta_t (eq. 8), v_tip (eq. 9) and v_tip_valid
 * (the vibrometer, aimed at theta_t_aim, sees the tip within FLEXLINK_RIG_WINDOW_RAD).
 */
#include <string.h>
#include "flexlink_rig_parameters.h"
#include "fmu_model.h"

#define N FLEXLINK_RIG_N_STATES
#define STUCK 0

static double fabs_(double v) { return v < 0.0 ? -v : v; } /* no libm */

enum { VR_V_M = 0, VR_V_P = 1, VR_AIM = 2, VR_THETA_M = 10, VR_GAMMA_COUP = 11, VR_THETA_T = 12, VR_V_TIP = 13 };
enum { VR_THETA_M0 = 20, VR_SAMPLE_TIME = 30, VR_OMEGA_M = 40 };
enum { VR_BRAKE = 100, VR_V_TIP_VALID = 110 };
enum { VR_REGIME = 200 };

typedef struct {
    double x[N];
    int regime;
    double V_m, V_p, aim_rad; /* inputs */
    int brake;
    double V_p_applied;       /* saturated V_p over the last step */
    double theta_m0_rad;
} Model;

size_t fmu_model_size(void) { return sizeof(Model); }

void fmu_model_reset(void *mm) {
    Model *m = (Model *)mm;
    memset(m, 0, sizeof *m);
    m->brake = 1;
    m->regime = STUCK;
}

int fmu_model_initialize(void *mm, double t0_s, const char **msg) {
    Model *m = (Model *)mm;
    (void)t0_s;
    (void)msg;
    memset(m->x, 0, sizeof m->x);
    m->x[0] = m->theta_m0_rad;
    m->regime = STUCK;
    m->V_p_applied = 0.0;
    return FMU_OK;
}

/* y = Phi x + Gamma u, as numpy's phi @ x + gam @ u */
static void propagate(const double phi[N][N], const double gam[N][3], const double *x, const double *u, double *y) {
    int i, j;
    for (i = 0; i < N; i++) {
        double a = 0.0, b = 0.0;
        for (j = 0; j < N; j++) a += phi[i][j] * x[j];
        for (j = 0; j < 3; j++) b += gam[i][j] * u[j];
        y[i] = a + b;
    }
}

static double drive_torque(const double *x, double V_m, double V_p) {
    double hub = 0.0;
    int i;
    for (i = 0; i < FLEXLINK_RIG_N_MODES; i++) hub += FLEXLINK_RIG_COUPLING[i] * x[2 + 2 * i];
    hub += FLEXLINK_RIG_HUB_PEA * V_p;
    return FLEXLINK_RIG_NKM * V_m - hub;
}

static int leave_rest(const double *x, double V_m, double V_p) {
    double torque = drive_torque(x, V_m, V_p);
    if (fabs_(torque) > FLEXLINK_RIG_BREAKAWAY) return torque > 0 ? 1 : -1;
    return STUCK;
}

static int bit_length(long v) {
    int n = 0;
    while (v) {
        n++;
        v >>= 1;
    }
    return n;
}

static int advance_with_events(double *x, int regime, double V_m, double V_p) {
    const long full = 1L << FLEXLINK_RIG_LEVELS;
    long j = 0, cap = full;
    double x_try[N], u[3];
    while (j < full) {
        long low = j & -j;
        long size = low ? low : full;
        int k, event;
        if (cap < size) size = cap;
        k = FLEXLINK_RIG_LEVELS - bit_length(size) + 1;
        u[0] = V_m;
        u[1] = V_p;
        u[2] = regime * FLEXLINK_RIG_COULOMB;
        if (regime == STUCK)
            propagate(FLEXLINK_RIG_PHI_LOCKED[k], FLEXLINK_RIG_GAMMA_LOCKED[k], x, u, x_try);
        else
            propagate(FLEXLINK_RIG_PHI_SLIP[k], FLEXLINK_RIG_GAMMA_SLIP[k], x, u, x_try);
        if (regime == STUCK)
            event = fabs_(drive_torque(x_try, V_m, V_p)) > FLEXLINK_RIG_BREAKAWAY;
        else
            event = x_try[1] * regime <= 0.0;
        if (!event) {
            memcpy(x, x_try, sizeof x_try);
            j += size;
            continue;
        }
        if (size > 1) {
            cap = size / 2;
            continue;
        }
        memcpy(x, x_try, sizeof x_try);
        j += 1;
        cap = full;
        if (regime == STUCK) {
            regime = drive_torque(x, V_m, V_p) > 0 ? 1 : -1;
        } else {
            x[1] = 0.0;
            regime = leave_rest(x, V_m, V_p);
        }
    }
    return regime;
}

static double clip(double v, double limit) { return v < -limit ? -limit : (v > limit ? limit : v); }

/* one sample: HybridStepper.advance */
static void advance(Model *m) {
    double V_m = clip(m->V_m, FLEXLINK_RIG_V_M_MAX);
    double V_p = clip(m->V_p, FLEXLINK_RIG_V_P_MAX);
    double u[3], y[N];
    u[0] = V_m;
    u[1] = V_p;
    u[2] = 0.0;
    if (m->brake) {
        m->x[1] = 0.0;
        propagate(FLEXLINK_RIG_PHI_LOCKED[0], FLEXLINK_RIG_GAMMA_LOCKED[0], m->x, u, y);
        memcpy(m->x, y, sizeof y);
        m->regime = STUCK;
    } else if (FLEXLINK_RIG_FRICTIONLESS) {
        m->regime = m->x[1] >= 0 ? 1 : -1;
        propagate(FLEXLINK_RIG_PHI_SLIP[0], FLEXLINK_RIG_GAMMA_SLIP[0], m->x, u, y);
        memcpy(m->x, y, sizeof y);
    } else {
        if (m->regime == STUCK || m->x[1] == 0.0) {
            m->regime = leave_rest(m->x, V_m, V_p);
            if (m->regime == STUCK && m->x[1] != 0.0) m->x[1] = 0.0;
        }
        m->regime = advance_with_events(m->x, m->regime, V_m, V_p);
    }
    m->V_p_applied = V_p;
}

static double output(const Model *m, int row) {
    double y = 0.0;
    int j;
    for (j = 0; j < N; j++) y += FLEXLINK_RIG_C[row][j] * m->x[j];
    return y + FLEXLINK_RIG_D_VP[row] * m->V_p_applied;
}

static int finite(double v) { return v == v && v - v == 0.0; }

int fmu_model_set_real(void *mm, unsigned vr, double v, int phase, const char **msg) {
    Model *m = (Model *)mm;
    if (!finite(v)) {
        *msg = "inputs and parameters of the rig must be finite";
        return FMU_REFUSED;
    }
    switch (vr) {
    case VR_V_M: m->V_m = v; return FMU_OK;
    case VR_V_P: m->V_p = v; return FMU_OK;
    case VR_AIM: m->aim_rad = v; return FMU_OK;
    case VR_THETA_M0:
        if (phase == FMU_PHASE_STEP) {
            *msg = "theta_m0 is fixed: set it before fmi2ExitInitializationMode";
            return FMU_NOT_NOW;
        }
        m->theta_m0_rad = v;
        return FMU_OK;
    case VR_SAMPLE_TIME:
        *msg = "sample_time_s is a constant of the exported rig (export again for another)";
        return FMU_NOT_NOW;
    }
    return FMU_UNKNOWN;
}

int fmu_model_set_integer(void *mm, unsigned vr, int v, int phase, const char **msg) {
    (void)mm;
    (void)vr;
    (void)v;
    (void)phase;
    (void)msg;
    return FMU_UNKNOWN;
}

int fmu_model_set_boolean(void *mm, unsigned vr, int v, int phase, const char **msg) {
    Model *m = (Model *)mm;
    (void)phase;
    (void)msg;
    if (vr != VR_BRAKE) return FMU_UNKNOWN;
    m->brake = v ? 1 : 0;
    return FMU_OK;
}

int fmu_model_get_real(void *mm, unsigned vr, double *v) {
    Model *m = (Model *)mm;
    switch (vr) {
    case VR_V_M: *v = m->V_m; return FMU_OK;
    case VR_V_P: *v = m->V_p; return FMU_OK;
    case VR_AIM: *v = m->aim_rad; return FMU_OK;
    case VR_THETA_M: *v = output(m, 0); return FMU_OK;
    case VR_GAMMA_COUP: *v = output(m, 1); return FMU_OK;
    case VR_THETA_T: *v = output(m, 2); return FMU_OK;
    case VR_V_TIP: *v = output(m, 3); return FMU_OK;
    case VR_THETA_M0: *v = m->theta_m0_rad; return FMU_OK;
    case VR_SAMPLE_TIME: *v = FLEXLINK_RIG_SAMPLE_TIME_S; return FMU_OK;
    case VR_OMEGA_M: *v = m->x[1]; return FMU_OK;
    }
    return FMU_UNKNOWN;
}

int fmu_model_get_integer(void *mm, unsigned vr, int *v) {
    Model *m = (Model *)mm;
    if (vr != VR_REGIME) return FMU_UNKNOWN;
    *v = m->regime;
    return FMU_OK;
}

int fmu_model_get_boolean(void *mm, unsigned vr, int *v) {
    Model *m = (Model *)mm;
    double e;
    switch (vr) {
    case VR_BRAKE: *v = m->brake; return FMU_OK;
    case VR_V_TIP_VALID:
        e = output(m, 2) - m->aim_rad;
        *v = fabs_(e) <= FLEXLINK_RIG_WINDOW_RAD;
        return FMU_OK;
    }
    return FMU_UNKNOWN;
}

int fmu_model_do_step(void *mm, double t_s, double h_s, const char **msg) {
    Model *m = (Model *)mm;
    double ratio = h_s / FLEXLINK_RIG_SAMPLE_TIME_S;
    long n = (long)(ratio + 0.5), i;
    (void)t_s;
    if (n < 1 || fabs_(ratio - (double)n) > 1e-9 * (double)n) {
        *msg = "the communication step must be a whole number of the rig's sample times (sample_time_s)";
        return FMU_REFUSED;
    }
    if (!(finite(m->V_m) && finite(m->V_p))) {
        *msg = "V_m and V_p must be finite";
        return FMU_REFUSED;
    }
    for (i = 0; i < n; i++) advance(m);
    return FMU_OK;
}
