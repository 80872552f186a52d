"""C templates of the export (``string.Template``: ``$name`` is filled in, C braces stay).

The source mirrors ``flexlink.control`` operation by operation, in the same order and
with the same floating-point expressions, so that a C compiler that neither contracts
``a * b + c`` into a fused multiply-add nor reorders arithmetic (``-ffp-contract=off``,
no ``-ffast-math``) computes bit-identical numbers. Python reference for each function:

    sos_step                 blocks.SecondOrderSection.step
    controller_step          controller.TwoStageController.step (+ stages, supervisor)
    controller_set_reference controller.TwoStageController.set_reference
    flexlink_step            safety.SafetySupervisor.step
"""

HEADER = r"""/* flexlink_controller.h: the two-stage controller of a single-link flexible manipulator
 * with its safety supervisor, exported by flexlink $version. Generated file: do not edit,
 * export again (flexlink export-c). See README.md beside this file.
 * $summary
 */
#ifndef FLEXLINK_CONTROLLER_H
#define FLEXLINK_CONTROLLER_H

#ifdef __cplusplus
extern "C" {
#endif

#define FLEXLINK_SAMPLE_TIME_S $sample_time_s
#define FLEXLINK_N_FILTERS $n_filters
#define FLEXLINK_SWITCH_N $switch_n
#define FLEXLINK_LOST_WINDOW $lost_window
#define FLEXLINK_OVERRUN_WINDOW $overrun_window
#define FLEXLINK_STALL_SAMPLES $stall_samples

/* stages (flexlink.control.supervisor.Stage) */
enum { FLEXLINK_IDLE = 0, FLEXLINK_STAGE1 = 1, FLEXLINK_BRAKE = 2, FLEXLINK_STAGE2 = 3, FLEXLINK_DONE = 4,
       FLEXLINK_FAULT = 5 };

/* reactions, ordered (flexlink.control.safety_policy.Reaction) */
enum { FLEXLINK_NONE = 0, FLEXLINK_TOLERATE = 1, FLEXLINK_HOLD = 2, FLEXLINK_SAFE_STOP = 3,
       FLEXLINK_LATCHED = 4 };

/* fault codes (flexlink.control.safety_policy.FaultCode); bit (1 << code) in flexlink_output.active */
enum {
$code_enum
};

typedef struct { double s1, s2; } flexlink_sos;

/* what TwoStageController remembers (ControllerState) */
typedef struct {
    flexlink_sos outer, c1, c2;
    flexlink_sos piezo[FLEXLINK_N_FILTERS];
    int stage;
    long samples_in_stage;
    double abs_V_m[FLEXLINK_SWITCH_N]; /* |V_m| of the last stage-1 samples, oldest at abs_head */
    int abs_count, abs_head;
    long hold_count, quiet_count;
    double reference_rad;
    int new_reference;
} flexlink_controller_state;

typedef struct { double theta_m, gamma_coup, v_tip; int v_tip_valid; } flexlink_measurement;

typedef struct { double V_m, V_p; int brake; int stage; } flexlink_command;

/* one sample of the rig: values [rad, N m, m/s], timestamps [s, the loop's clock], flags (0/1) */
typedef struct {
    double theta_m, theta_m_t_s;
    double gamma_coup, gamma_coup_t_s;
    double v_tip, v_tip_t_s;
    int v_tip_valid, theta_m_valid, gamma_coup_valid;
    int estop, drive_tripped, packet_lost, overrun, reset;
} flexlink_reading;

typedef struct {
    flexlink_command command; /* finite, within the limits: send it to the actuators */
    int fault;                /* reported fault code (the latched one in FLEXLINK_FAULT) */
    int reaction;             /* FLEXLINK_NONE .. FLEXLINK_LATCHED */
    unsigned long active;     /* bit (1 << code) of every condition detected this sample */
    int policy_stage;         /* stage the sample was judged in */
    int stepped;              /* the controller was stepped this sample */
} flexlink_output;

/* the controller plus the safety supervisor's memory (SafetyState) */
typedef struct {
    flexlink_controller_state ctrl;
    int latched, latched_code, reset_prev;
    long hold_count;
    flexlink_command last_command;
    unsigned char lost_ring[FLEXLINK_LOST_WINDOW];
    int lost_index, lost_count;
    unsigned char overrun_ring[FLEXLINK_OVERRUN_WINDOW];
    int overrun_index, overrun_count;
    long sat_m_count, sat_p_count, stall_count;
    double stall_ring[FLEXLINK_STALL_SAMPLES];
    int stall_index;
    int envelope_active;
    double envelope_lo_rad, envelope_hi_rad;
    double theta_m_last, gamma_coup_last;
} flexlink_state;

/* safety supervisor around the controller: the normal entry points */
void flexlink_init(flexlink_state *s);
int flexlink_set_reference(flexlink_state *s, double theta_t_ref_rad); /* -1: not finite, ignored */
void flexlink_trip(flexlink_state *s, int code);                       /* latch a fault from outside */
void flexlink_step(flexlink_state *s, const flexlink_reading *r, double now_s, flexlink_output *out);

/* the bare controller (no checks, no limits beyond its own clips): for tests and own supervisors */
void flexlink_controller_init(flexlink_controller_state *c);
int flexlink_controller_set_reference(flexlink_controller_state *c, double theta_t_ref_rad);
void flexlink_controller_step(flexlink_controller_state *c, const flexlink_measurement *m, int allow_switch,
                              flexlink_command *out);

unsigned long flexlink_state_size(void);
unsigned long flexlink_controller_state_size(void);

#ifdef __cplusplus
}
#endif

#endif /* FLEXLINK_CONTROLLER_H */
"""

SOURCE = r"""/* flexlink_controller.c: exported by flexlink $version. Generated file: do not edit.
 * $summary
 * No allocation, no libm beyond fabs. Compile as C99 without -ffast-math and with
 * -ffp-contract=off to reproduce the Python controller bit for bit.
 */
#include <math.h>
#include "flexlink_controller.h"

/* ---- controller parameters (discrete, $method, Ts = $sample_time_s s) ---- */
$coefficients

/* ---- safety limits (SafetyLimits) ---- */
$limits

static const unsigned char POLICY[$n_codes][5] = {
$policy
};

#define DBL_LARGEST 1.7976931348623157e308

static int is_finite(double x) { return x == x && x >= -DBL_LARGEST && x <= DBL_LARGEST; }

static double clip(double x, double limit) { return x > limit ? limit : (x < -limit ? -limit : x); }

/* transposed direct form II: y = b0 u + s1; s1' = b1 u - a1 y + s2; s2' = b2 u - a2 y */
static double sos_step(flexlink_sos *st, const double *c, double u) {
    double y = c[0] * u + st->s1;
    double s1 = c[1] * u - c[3] * y + st->s2;
    double s2 = c[2] * u - c[4] * y;
    st->s1 = s1;
    st->s2 = s2;
    return y;
}

static void enter(flexlink_controller_state *c, int stage) {
    c->stage = stage;
    c->samples_in_stage = 0;
    c->abs_count = 0;
    c->abs_head = 0;
    c->hold_count = 0;
    c->quiet_count = 0;
}

void flexlink_controller_init(flexlink_controller_state *c) {
    int i;
    c->outer.s1 = c->outer.s2 = c->c1.s1 = c->c1.s2 = c->c2.s1 = c->c2.s2 = 0.0;
    for (i = 0; i < FLEXLINK_N_FILTERS; i++) c->piezo[i].s1 = c->piezo[i].s2 = 0.0;
    for (i = 0; i < FLEXLINK_SWITCH_N; i++) c->abs_V_m[i] = 0.0;
    enter(c, FLEXLINK_IDLE);
    c->reference_rad = 0.0;
    c->new_reference = 0;
}

int flexlink_controller_set_reference(flexlink_controller_state *c, double theta_t_ref_rad) {
    if (!is_finite(theta_t_ref_rad)) return -1;
    if (c->stage == FLEXLINK_STAGE1 && !c->new_reference) {
        c->reference_rad = theta_t_ref_rad; /* retarget the move in progress */
        return 0;
    }
    if (theta_t_ref_rad != c->reference_rad || c->stage == FLEXLINK_IDLE) {
        c->reference_rad = theta_t_ref_rad;
        c->new_reference = 1;
    }
    return 0;
}

/* eq. (20): mean of |V_m| over the last N stage-1 samples <= mu (summed oldest first) */
static int motor_settled(flexlink_controller_state *c, double V_m) {
    double total = 0.0;
    int i;
    if (c->abs_count < FLEXLINK_SWITCH_N) {
        c->abs_V_m[(c->abs_head + c->abs_count) % FLEXLINK_SWITCH_N] = fabs(V_m);
        c->abs_count += 1;
    } else {
        c->abs_V_m[c->abs_head] = fabs(V_m);
        c->abs_head = (c->abs_head + 1) % FLEXLINK_SWITCH_N;
    }
    if (c->abs_count < FLEXLINK_SWITCH_N) return 0;
    for (i = 0; i < FLEXLINK_SWITCH_N; i++) total += c->abs_V_m[(c->abs_head + i) % FLEXLINK_SWITCH_N];
    return total <= MU_TIMES_N;
}

/* paper rule: eq. (20) alone; guarded rule (or a refused switch): also near the set-point with a
   valid vibrometer for HOLD_SAMPLES in a row */
static int should_switch(flexlink_controller_state *c, double V_m, double error_rad, int v_tip_valid,
                         int allow_switch) {
    int settled = motor_settled(c, V_m);
    if (!GUARDED && allow_switch) return settled;
    if (settled && fabs(error_rad) <= POSITION_TOL_RAD && v_tip_valid)
        c->hold_count += 1;
    else
        c->hold_count = 0;
    return c->hold_count >= HOLD_SAMPLES;
}

static int vibration_gone(flexlink_controller_state *c, double v_tip, int v_tip_valid) {
    /* only a valid reading counts as quiet (Supervisor.vibration_gone) */
    c->quiet_count = (v_tip_valid && fabs(v_tip) <= DONE_V_TIP_M_S) ? c->quiet_count + 1 : 0;
    return c->quiet_count >= DONE_HOLD_SAMPLES || c->samples_in_stage >= STAGE2_TIMEOUT_SAMPLES;
}

void flexlink_controller_step(flexlink_controller_state *c, const flexlink_measurement *m, int allow_switch,
                              flexlink_command *out) {
    double V_m = 0.0, V_p = 0.0;
    int brake = 1, i;
    if (c->new_reference) {
        c->new_reference = 0;
        /* a new move restarts the integrator of C(s) (see TwoStageController.step) */
        if (c->stage != FLEXLINK_STAGE1) c->outer.s1 = c->outer.s2 = 0.0;
        enter(c, FLEXLINK_STAGE1);
    } else if (c->stage == FLEXLINK_BRAKE && c->samples_in_stage >= BRAKE_SAMPLES) {
        enter(c, STAGE2_ENABLED ? FLEXLINK_STAGE2 : FLEXLINK_DONE);
        for (i = 0; i < FLEXLINK_N_FILTERS; i++) c->piezo[i].s1 = c->piezo[i].s2 = 0.0;
    }
    if (c->stage == FLEXLINK_STAGE1) {
        /* eqs. (25), (22)-(23), (12) */
        double correction = sos_step(&c->outer, OUTER, m->gamma_coup);
        double theta_m_ref = c->reference_rad - correction;
        double u1 = sos_step(&c->c1, C1, theta_m_ref - m->theta_m);
        double u2 = sos_step(&c->c2, C2, m->theta_m);
        brake = 0;
        V_m = u1 - u2 + m->gamma_coup * DECOUPLING_V_PER_N_M;
        V_m = clip(V_m, V_M_MAX);
        if (should_switch(c, V_m, c->reference_rad - m->theta_m, m->v_tip_valid, allow_switch)) {
            enter(c, FLEXLINK_BRAKE);
            V_m = 0.0;
            brake = 1;
        }
    } else if (c->stage == FLEXLINK_STAGE2) {
        if (m->v_tip_valid) { /* eq. (27) */
            double total = 0.0;
            for (i = 0; i < FLEXLINK_N_FILTERS; i++) total += sos_step(&c->piezo[i], PIEZO[i], m->v_tip);
            V_p = -KP * total;
        }
        if (vibration_gone(c, m->v_tip, m->v_tip_valid)) {
            enter(c, FLEXLINK_DONE);
            V_p = 0.0;
        }
    }
    if (c->samples_in_stage < 2000000000L) c->samples_in_stage += 1;
    out->V_m = V_m;
    out->V_p = clip(V_p, V_P_MAX);
    out->brake = brake;
    out->stage = c->stage;
}

/* ---- safety supervisor ---- */

static void safe_command(flexlink_command *c, int stage) {
    c->V_m = 0.0;
    c->V_p = 0.0;
    c->brake = 1;
    c->stage = stage;
}

void flexlink_init(flexlink_state *s) {
    int i;
    flexlink_controller_init(&s->ctrl);
    s->latched = 0;
    s->latched_code = FLEXLINK_CODE_NONE;
    s->reset_prev = 0;
    s->hold_count = 0;
    safe_command(&s->last_command, FLEXLINK_IDLE);
    for (i = 0; i < FLEXLINK_LOST_WINDOW; i++) s->lost_ring[i] = 0;
    for (i = 0; i < FLEXLINK_OVERRUN_WINDOW; i++) s->overrun_ring[i] = 0;
    for (i = 0; i < FLEXLINK_STALL_SAMPLES; i++) s->stall_ring[i] = 0.0;
    s->lost_index = s->lost_count = s->overrun_index = s->overrun_count = 0;
    s->sat_m_count = s->sat_p_count = s->stall_count = 0;
    s->stall_index = 0;
    s->envelope_active = 0;
    s->envelope_lo_rad = s->envelope_hi_rad = 0.0;
    s->theta_m_last = s->gamma_coup_last = 0.0;
}

int flexlink_set_reference(flexlink_state *s, double theta_t_ref_rad) {
    return flexlink_controller_set_reference(&s->ctrl, theta_t_ref_rad);
}

static void abort_move(flexlink_state *s) {
    flexlink_controller_init(&s->ctrl);
    s->hold_count = s->sat_m_count = s->sat_p_count = s->stall_count = 0;
    s->envelope_active = 0;
}

static void latch(flexlink_state *s, int code) {
    s->latched = 1;
    s->latched_code = code;
    abort_move(s);
}

void flexlink_trip(flexlink_state *s, int code) {
    if (!s->latched) latch(s, code);
}

/* 0 usable, 1 invalid (flag, non-finite, out of range), 2 stale (too old or ahead of now) */
static int sensor_code(double value, double t_s, int valid, double now_s, double range, double max_age_s) {
    double age_s;
    if (!valid || !is_finite(value) || fabs(value) > range) return 1;
    age_s = now_s - t_s;
    if (!(age_s <= max_age_s && age_s >= -CLOCK_TOLERANCE_S)) return 2;
    return 0;
}

static void push(unsigned char *ring, int size, int *index, int *count, int event) {
    int value = event ? 1 : 0;
    *count += value - ring[*index];
    ring[*index] = (unsigned char)value;
    *index += 1;
    if (*index == size) *index = 0;
}

static int output_checks(flexlink_state *s, const flexlink_command *raw, int stage_in, double theta_m) {
    int stalled = 0, i;
    if (!(is_finite(raw->V_m) && is_finite(raw->V_p))) return FLEXLINK_CODE_COMMAND_NON_FINITE;
    s->sat_m_count = fabs(raw->V_m) >= V_M_MAX ? s->sat_m_count + 1 : 0;
    s->sat_p_count = fabs(raw->V_p) >= V_P_MAX ? s->sat_p_count + 1 : 0;
    if (stage_in == FLEXLINK_STAGE1 && raw->stage == FLEXLINK_STAGE1 && fabs(raw->V_m) >= STALL_V) {
        s->stall_ring[s->stall_index] = theta_m;
        s->stall_index = s->stall_index + 1 == FLEXLINK_STALL_SAMPLES ? 0 : s->stall_index + 1;
        s->stall_count = s->stall_count + 1 < FLEXLINK_STALL_SAMPLES ? s->stall_count + 1 : FLEXLINK_STALL_SAMPLES;
        if (s->stall_count == FLEXLINK_STALL_SAMPLES) {
            double lo = s->stall_ring[0], hi = s->stall_ring[0];
            for (i = 1; i < FLEXLINK_STALL_SAMPLES; i++) {
                if (s->stall_ring[i] > hi) hi = s->stall_ring[i];
                if (s->stall_ring[i] < lo) lo = s->stall_ring[i];
            }
            stalled = hi - lo <= STALL_TOL_RAD;
        }
    } else {
        s->stall_count = 0;
    }
    if (s->sat_m_count >= SATURATION_SAMPLES) return FLEXLINK_CODE_V_M_SATURATED;
    if (s->sat_p_count >= SATURATION_SAMPLES) return FLEXLINK_CODE_V_P_SATURATED;
    if (stalled) return FLEXLINK_CODE_MOTOR_STALL;
    return FLEXLINK_CODE_NONE;
}

void flexlink_step(flexlink_state *s, const flexlink_reading *r, double now_s, flexlink_output *out) {
    flexlink_controller_state *c = &s->ctrl;
    flexlink_command cmd, raw;
    unsigned long active = 0;
    int reset_edge = r->reset && !s->reset_prev;
    int starting = c->new_reference;
    int stage_in = starting ? FLEXLINK_STAGE1 : c->stage;
    int th, ga, vt, code = FLEXLINK_CODE_NONE, reaction = FLEXLINK_NONE, i, stepped = 0;

    s->reset_prev = r->reset ? 1 : 0;
    th = sensor_code(r->theta_m, r->theta_m_t_s, r->theta_m_valid, now_s, THETA_M_RANGE_RAD, THETA_M_MAX_AGE_S);
    ga = sensor_code(r->gamma_coup, r->gamma_coup_t_s, r->gamma_coup_valid, now_s, GAMMA_COUP_RANGE_N_M,
                     GAMMA_COUP_MAX_AGE_S);
    vt = sensor_code(r->v_tip, r->v_tip_t_s, 1, now_s, V_TIP_RANGE_M_S, V_TIP_MAX_AGE_S);
    push(s->lost_ring, FLEXLINK_LOST_WINDOW, &s->lost_index, &s->lost_count, r->packet_lost);
    push(s->overrun_ring, FLEXLINK_OVERRUN_WINDOW, &s->overrun_index, &s->overrun_count, r->overrun);
    if (th == 0) s->theta_m_last = r->theta_m;
    if (ga == 0) s->gamma_coup_last = r->gamma_coup;

    if (r->estop) active |= 1UL << FLEXLINK_CODE_ESTOP;
    if (r->drive_tripped) active |= 1UL << FLEXLINK_CODE_DRIVE_TRIPPED;
    if (s->lost_count > MAX_LOST) active |= 1UL << FLEXLINK_CODE_PACKETS_LOST;
    if (s->overrun_count > MAX_OVERRUNS) active |= 1UL << FLEXLINK_CODE_OVERRUNS;
    if (s->envelope_active && th == 0) {
        if (r->theta_m < s->envelope_lo_rad - ENVELOPE_MARGIN_RAD ||
            r->theta_m > s->envelope_hi_rad + ENVELOPE_MARGIN_RAD)
            active |= 1UL << FLEXLINK_CODE_OUT_OF_ENVELOPE;
    }
    if (th) active |= 1UL << (th == 1 ? FLEXLINK_CODE_THETA_M_INVALID : FLEXLINK_CODE_THETA_M_STALE);
    if (ga) active |= 1UL << (ga == 1 ? FLEXLINK_CODE_GAMMA_COUP_INVALID : FLEXLINK_CODE_GAMMA_COUP_STALE);
    if (!r->v_tip_valid)
        active |= 1UL << FLEXLINK_CODE_V_TIP_UNAVAILABLE;
    else if (vt)
        active |= 1UL << (vt == 1 ? FLEXLINK_CODE_V_TIP_INVALID : FLEXLINK_CODE_V_TIP_STALE);
    if (r->packet_lost) active |= 1UL << FLEXLINK_CODE_PACKET_LOST;
    if (r->overrun) active |= 1UL << FLEXLINK_CODE_OVERRUN;
    for (i = 1; i < $n_codes; i++) { /* worst reaction, lowest code on ties */
        if ((active >> i) & 1UL) {
            int rr = POLICY[i][stage_in];
            if (rr > reaction) {
                code = i;
                reaction = rr;
            }
        }
    }

    if (s->latched) {
        if (reset_edge && reaction < FLEXLINK_LATCHED) {
            s->latched = 0;
            s->latched_code = FLEXLINK_CODE_NONE;
            abort_move(s);
            safe_command(&cmd, FLEXLINK_IDLE);
        } else {
            code = s->latched_code;
            reaction = FLEXLINK_LATCHED;
            safe_command(&cmd, FLEXLINK_FAULT);
        }
    } else if (reaction == FLEXLINK_LATCHED) {
        latch(s, code);
        safe_command(&cmd, FLEXLINK_FAULT);
    } else if (reaction == FLEXLINK_HOLD && s->hold_count >= HOLD_MAX_SAMPLES) {
        reaction = FLEXLINK_SAFE_STOP;
        abort_move(s);
        safe_command(&cmd, FLEXLINK_IDLE);
    } else if (reaction == FLEXLINK_HOLD && (starting || stage_in == FLEXLINK_BRAKE)) {
        s->hold_count += 1; /* a move does not start, nor stage 2, on held readings */
        cmd = s->last_command;
    } else {
        flexlink_measurement m;
        int v_ok = r->v_tip_valid && vt == 0;
        int post;
        s->hold_count = reaction == FLEXLINK_HOLD ? s->hold_count + 1 : 0;
        m.theta_m = th == 0 ? r->theta_m : s->theta_m_last;
        m.gamma_coup = ga == 0 ? r->gamma_coup : s->gamma_coup_last;
        m.v_tip = v_ok ? r->v_tip : 0.0;
        m.v_tip_valid = v_ok;
        flexlink_controller_step(c, &m, v_ok, &raw);
        stepped = 1;
        post = output_checks(s, &raw, stage_in, m.theta_m);
        if (post != FLEXLINK_CODE_NONE) {
            active |= 1UL << post;
            code = post;
            reaction = FLEXLINK_LATCHED;
            latch(s, post);
            safe_command(&cmd, FLEXLINK_FAULT);
        } else {
            if (starting) {
                s->envelope_active = 1;
                s->envelope_lo_rad = s->envelope_hi_rad = m.theta_m;
            }
            if (stage_in == FLEXLINK_STAGE1) {
                double ref = c->reference_rad;
                if (ref < s->envelope_lo_rad) s->envelope_lo_rad = ref;
                if (ref > s->envelope_hi_rad) s->envelope_hi_rad = ref;
            }
            cmd = raw;
        }
    }
    /* limit LAST: finite, clipped */
    cmd.V_m = is_finite(cmd.V_m) ? clip(cmd.V_m, V_M_MAX) : 0.0;
    cmd.V_p = is_finite(cmd.V_p) ? clip(cmd.V_p, V_P_MAX) : 0.0;
    cmd.brake = cmd.brake ? 1 : 0;
    s->last_command = cmd;
    out->command = cmd;
    out->fault = code;
    out->reaction = reaction;
    out->active = active;
    out->policy_stage = stage_in;
    out->stepped = stepped;
}

unsigned long flexlink_state_size(void) { return (unsigned long)sizeof(flexlink_state); }

unsigned long flexlink_controller_state_size(void) { return (unsigned long)sizeof(flexlink_controller_state); }
"""
