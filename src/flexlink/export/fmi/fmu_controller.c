/* fmu_controller.c: the two-stage controller with its safety supervisor as an FMU model
 * (hooks of fmu_model.h), on the exported flexlink_controller.c.
 *
 * The controller is sampled at the communication points: fmi2DoStep(t, Ts) runs
 * flexlink_step on the inputs set for t. Its outputs are that command, available both
 * ways a master may ask: after setting the inputs and before fmi2DoStep (direct
 * feedthrough: a get computes the step on a copy of the state, which fmi2DoStep then
 * commits) and after fmi2DoStep until an input is set again. A master that reads the
 * command and then steps the plant with it over [t, t + Ts) reproduces flexlink's
 * sampled-data loop (no computation delay); a master that steps every FMU before
 * exchanging values delays the command by one sample. The set-point is passed to
 * flexlink_set_reference at the first sample and whenever its value changes. Readings are
 * stamped with the communication time (always fresh); the sensor flags, e-stop, drive
 * trip and reset are inputs.
 */
#include <string.h>
#include "flexlink_controller.h"
#include "fmu_model.h"

/* value references (modelDescription.xml) */
enum { VR_THETA_M = 0, VR_GAMMA_COUP = 1, VR_V_TIP = 2, VR_THETA_T_REF = 3, VR_V_M = 10, VR_V_P = 11 };
enum { VR_KP = 20, VR_MU = 21, VR_POSITION_TOL = 22, VR_DONE_V_TIP = 23, VR_V_M_MAX = 24, VR_V_P_MAX = 25 };
enum { VR_SAMPLE_TIME = 30 };
enum { VR_V_TIP_VALID = 100, VR_THETA_M_VALID = 101, VR_GAMMA_COUP_VALID = 102, VR_ESTOP = 103,
       VR_DRIVE_TRIPPED = 104, VR_RESET = 105, VR_BRAKE = 110 };
enum { VR_STAGE = 200, VR_FAULT = 201, VR_REACTION = 202 };

typedef struct {
    flexlink_state committed; /* after the last fmi2DoStep */
    flexlink_state next;      /* committed + the step for the current inputs */
    flexlink_output out;      /* that step's output */
    int fresh;                /* next/out are up to date with the inputs */
    int held;                 /* no value set since the last step: out is that step's command */
    int started;              /* a set-point has been passed */
    double reference_rad;     /* the set-point last passed */
    double now_s;
    flexlink_reading in;
    double theta_t_ref_rad;
} Model;

size_t fmu_model_size(void) { return sizeof(Model); }

void fmu_model_reset(void *mm) {
    Model *m = (Model *)mm;
    memset(m, 0, sizeof *m);
    flexlink_init(&m->committed);
    m->in.theta_m_valid = m->in.gamma_coup_valid = m->in.v_tip_valid = 1;
    m->reference_rad = 0.0;
    m->theta_t_ref_rad = 0.0;
}

int fmu_model_initialize(void *mm, double t0_s, const char **msg) {
    Model *m = (Model *)mm;
    (void)msg;
    m->now_s = t0_s;
    m->fresh = 0;
    return FMU_OK;
}

static void compute(Model *m) {
    if (m->fresh) return;
    m->next = m->committed;
    if (!m->started || m->theta_t_ref_rad != m->reference_rad)
        flexlink_set_reference(&m->next, m->theta_t_ref_rad);
    m->in.theta_m_t_s = m->in.gamma_coup_t_s = m->in.v_tip_t_s = m->now_s;
    flexlink_step(&m->next, &m->in, m->now_s, &m->out);
    m->fresh = 1;
}

/* the outputs: the step for the inputs set since the last fmi2DoStep, else that step's command */
static void output(Model *m) {
    if (!m->held) compute(m);
}

static int set_tuning(Model *m, unsigned vr, double v, const char **msg) {
    flexlink_tuning t = m->committed.ctrl.tuning;
    switch (vr) {
    case VR_KP: t.kp = v; break;
    case VR_MU: t.mu_V = v; break;
    case VR_POSITION_TOL: t.position_tol_rad = v; break;
    case VR_DONE_V_TIP: t.done_v_tip_m_s = v; break;
    case VR_V_M_MAX: t.V_m_max = v; break;
    case VR_V_P_MAX: t.V_p_max = v; break;
    default: return FMU_UNKNOWN;
    }
    if (flexlink_set_tuning(&m->committed.ctrl, &t) != 0) {
        *msg = "tuning refused: values must be finite, K_p and thresholds >= 0, V_m_max, V_p_max > 0";
        return FMU_REFUSED;
    }
    m->fresh = m->held = 0;
    return FMU_OK;
}

int fmu_model_set_real(void *mm, unsigned vr, double v, int phase, const char **msg) {
    Model *m = (Model *)mm;
    (void)phase;
    switch (vr) {
    case VR_THETA_M: m->in.theta_m = v; break;
    case VR_GAMMA_COUP: m->in.gamma_coup = v; break;
    case VR_V_TIP: m->in.v_tip = v; break;
    case VR_THETA_T_REF:
        if (!(v == v && v - v == 0.0)) {
            *msg = "theta_t_ref must be a finite angle in rad";
            return FMU_REFUSED;
        }
        m->theta_t_ref_rad = v;
        break;
    case VR_SAMPLE_TIME:
        *msg = "sample_time_s is a constant of the exported design";
        return FMU_NOT_NOW;
    default: return set_tuning(m, vr, v, msg);
    }
    m->fresh = m->held = 0;
    return FMU_OK;
}

int fmu_model_set_integer(void *mm, unsigned vr, int v, int phase, const char **msg) {
    (void)mm;
    (void)v;
    (void)phase;
    (void)msg;
    (void)vr;
    return FMU_UNKNOWN;
}

int fmu_model_set_boolean(void *mm, unsigned vr, int v, int phase, const char **msg) {
    Model *m = (Model *)mm;
    int b = v ? 1 : 0;
    (void)phase;
    (void)msg;
    switch (vr) {
    case VR_V_TIP_VALID: m->in.v_tip_valid = b; break;
    case VR_THETA_M_VALID: m->in.theta_m_valid = b; break;
    case VR_GAMMA_COUP_VALID: m->in.gamma_coup_valid = b; break;
    case VR_ESTOP: m->in.estop = b; break;
    case VR_DRIVE_TRIPPED: m->in.drive_tripped = b; break;
    case VR_RESET: m->in.reset = b; break;
    default: return FMU_UNKNOWN;
    }
    m->fresh = m->held = 0;
    return FMU_OK;
}

int fmu_model_get_real(void *mm, unsigned vr, double *v) {
    Model *m = (Model *)mm;
    const flexlink_tuning *t = &m->committed.ctrl.tuning;
    switch (vr) {
    case VR_THETA_M: *v = m->in.theta_m; return FMU_OK;
    case VR_GAMMA_COUP: *v = m->in.gamma_coup; return FMU_OK;
    case VR_V_TIP: *v = m->in.v_tip; return FMU_OK;
    case VR_THETA_T_REF: *v = m->theta_t_ref_rad; return FMU_OK;
    case VR_V_M: output(m); *v = m->out.command.V_m; return FMU_OK;
    case VR_V_P: output(m); *v = m->out.command.V_p; return FMU_OK;
    case VR_KP: *v = t->kp; return FMU_OK;
    case VR_MU: *v = t->mu_V; return FMU_OK;
    case VR_POSITION_TOL: *v = t->position_tol_rad; return FMU_OK;
    case VR_DONE_V_TIP: *v = t->done_v_tip_m_s; return FMU_OK;
    case VR_V_M_MAX: *v = t->V_m_max; return FMU_OK;
    case VR_V_P_MAX: *v = t->V_p_max; return FMU_OK;
    case VR_SAMPLE_TIME: *v = FLEXLINK_SAMPLE_TIME_S; return FMU_OK;
    }
    return FMU_UNKNOWN;
}

int fmu_model_get_integer(void *mm, unsigned vr, int *v) {
    Model *m = (Model *)mm;
    switch (vr) {
    case VR_STAGE: output(m); *v = m->out.command.stage; return FMU_OK;
    case VR_FAULT: output(m); *v = m->out.fault; return FMU_OK;
    case VR_REACTION: output(m); *v = m->out.reaction; return FMU_OK;
    }
    return FMU_UNKNOWN;
}

int fmu_model_get_boolean(void *mm, unsigned vr, int *v) {
    Model *m = (Model *)mm;
    switch (vr) {
    case VR_V_TIP_VALID: *v = m->in.v_tip_valid; return FMU_OK;
    case VR_THETA_M_VALID: *v = m->in.theta_m_valid; return FMU_OK;
    case VR_GAMMA_COUP_VALID: *v = m->in.gamma_coup_valid; return FMU_OK;
    case VR_ESTOP: *v = m->in.estop; return FMU_OK;
    case VR_DRIVE_TRIPPED: *v = m->in.drive_tripped; return FMU_OK;
    case VR_RESET: *v = m->in.reset; return FMU_OK;
    case VR_BRAKE: output(m); *v = m->out.command.brake; return FMU_OK;
    }
    return FMU_UNKNOWN;
}

int fmu_model_do_step(void *mm, double t_s, double h_s, const char **msg) {
    Model *m = (Model *)mm;
    double ts = FLEXLINK_SAMPLE_TIME_S;
    if (!(h_s > ts * (1.0 - 1e-9) && h_s < ts * (1.0 + 1e-9))) {
        *msg = "the communication step must be the controller's sample time (sample_time_s)";
        return FMU_REFUSED;
    }
    m->now_s = t_s;
    compute(m);
    m->committed = m->next;
    m->reference_rad = m->theta_t_ref_rad;
    m->started = 1;
    m->now_s = t_s + h_s;
    m->fresh = 0;
    m->held = 1;
    return FMU_OK;
}
