/* flexlink_controller.c: the two-stage controller and its safety supervisor (flexlink export-c).
 *
 * Mirrors flexlink.control operation by operation, in the same order and with the same
 * floating-point expressions, so that a compiler that neither contracts a * b + c into
 * a fused multiply-add nor reorders arithmetic (-ffp-contract=off, no -ffast-math)
 * computes the Python controller's numbers bit for bit. Python reference per function:
 *
 *   sos_step                          blocks.SecondOrderSection.step
 *   profiled_reference                controller.TwoStageController.profiled_reference_rad
 *   flexlink_controller_step          controller.TwoStageController.step (+ stages, supervisor)
 *   flexlink_controller_set_reference controller.TwoStageController.set_reference
 *   flexlink_step                     safety.SafetySupervisor.step
 *
 * No allocation, no libm beyond fabs. The design's numbers come from the generated
 * flexlink_parameters.h.
 */
#include <math.h>
#include "flexlink_controller.h"

/* ---- controller parameters (discrete, eqs. 12, 20, 22-27) ---- */
static const double OUTER[5] = FLEXLINK_OUTER;     /* C(z), eq. (25): b0 b1 b2 a1 a2 */
static const double C1[5] = FLEXLINK_C1;           /* C1(z), eq. (22) */
static const double C2[5] = FLEXLINK_C2;           /* C2(z), eq. (23) */
static const double PIEZO[FLEXLINK_N_FILTERS][5] = FLEXLINK_PIEZO; /* F_i(z), eq. (27) */
static const unsigned char POLICY[FLEXLINK_N_CODES][5] = FLEXLINK_POLICY; /* reaction by code and stage */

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

/* the dynamic state, not the tuning */
static void controller_reset(flexlink_controller_state *c) {
    int i;
    c->outer.s1 = c->outer.s2 = c->c1.s1 = c->c1.s2 = c->c2.s1 = c->c2.s2 = 0.0;
    for (i = 0; i < FLEXLINK_N_FILTERS; i++) c->piezo[i].s1 = c->piezo[i].s2 = 0.0;
    for (i = 0; i < FLEXLINK_SWITCH_N; i++) c->abs_V_m[i] = 0.0;
    enter(c, FLEXLINK_IDLE);
    c->reference_rad = 0.0;
    c->new_reference = 0;
    c->reference_start_rad = 0.0;
    c->profile_samples = 0;
}

/* the reference stage 1 follows: a minimum-jerk move of FLEXLINK_PROFILE_SAMPLES samples from
   reference_start_rad to reference_rad (0 samples: a step; flexlink.control.reference) */
static double profiled_reference(const flexlink_controller_state *c) {
    double k = (double)c->profile_samples, n = FLEXLINK_PROFILE_SAMPLES, tau, share;
    if (k >= n) return c->reference_rad;
    tau = k / n;
    share = tau * tau * tau * (10.0 + tau * (-15.0 + 6.0 * tau));
    return c->reference_start_rad + (c->reference_rad - c->reference_start_rad) * share;
}

void flexlink_default_tuning(flexlink_tuning *t) {
    t->kp = FLEXLINK_KP;
    t->mu_V = FLEXLINK_MU_V;
    t->position_tol_rad = FLEXLINK_POSITION_TOL_RAD;
    t->done_v_tip_m_s = FLEXLINK_DONE_V_TIP_M_S;
    t->V_m_max = FLEXLINK_V_M_MAX;
    t->V_p_max = FLEXLINK_V_P_MAX;
}

int flexlink_set_tuning(flexlink_controller_state *c, const flexlink_tuning *t) {
    if (!(is_finite(t->kp) && is_finite(t->mu_V) && is_finite(t->position_tol_rad) && is_finite(t->done_v_tip_m_s) &&
          is_finite(t->V_m_max) && is_finite(t->V_p_max)))
        return -1;
    if (t->kp < 0.0 || t->mu_V < 0.0 || t->position_tol_rad < 0.0 || t->done_v_tip_m_s < 0.0 || !(t->V_m_max > 0.0) ||
        !(t->V_p_max > 0.0))
        return -1;
    c->tuning = *t;
    return 0;
}

void flexlink_controller_init(flexlink_controller_state *c) {
    flexlink_default_tuning(&c->tuning);
    controller_reset(c);
}

int flexlink_controller_set_reference(flexlink_controller_state *c, double theta_t_ref_rad) {
    if (!is_finite(theta_t_ref_rad)) return -1;
    if (c->stage == FLEXLINK_STAGE1 && !c->new_reference) {
        if (theta_t_ref_rad != c->reference_rad) { /* retarget the move in progress */
            c->reference_start_rad = profiled_reference(c);
            c->profile_samples = 0;
            c->reference_rad = theta_t_ref_rad;
        }
        return 0;
    }
    if (theta_t_ref_rad != c->reference_rad || c->stage == FLEXLINK_IDLE) {
        c->reference_start_rad = profiled_reference(c);
        c->profile_samples = 0;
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
    return total <= c->tuning.mu_V * FLEXLINK_SWITCH_N;
}

/* paper rule: eq. (20) alone; guarded rule (or a refused switch): also near the set-point with a
   valid vibrometer for FLEXLINK_HOLD_SAMPLES in a row */
static int should_switch(flexlink_controller_state *c, double V_m, double error_rad, int v_tip_valid,
                         int allow_switch) {
    int settled = motor_settled(c, V_m);
    if (!FLEXLINK_GUARDED && allow_switch) return settled;
    if (settled && fabs(error_rad) <= c->tuning.position_tol_rad && v_tip_valid)
        c->hold_count += 1;
    else
        c->hold_count = 0;
    return c->hold_count >= FLEXLINK_HOLD_SAMPLES;
}

static int vibration_gone(flexlink_controller_state *c, double v_tip, int v_tip_valid) {
    /* only a valid reading counts as quiet (Supervisor.vibration_gone) */
    c->quiet_count = (v_tip_valid && fabs(v_tip) <= c->tuning.done_v_tip_m_s) ? c->quiet_count + 1 : 0;
    return c->quiet_count >= FLEXLINK_DONE_HOLD_SAMPLES || c->samples_in_stage >= FLEXLINK_STAGE2_TIMEOUT_SAMPLES;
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
    } else if (c->stage == FLEXLINK_BRAKE && c->samples_in_stage >= FLEXLINK_BRAKE_SAMPLES) {
        enter(c, FLEXLINK_STAGE2_ENABLED ? FLEXLINK_STAGE2 : FLEXLINK_DONE);
        for (i = 0; i < FLEXLINK_N_FILTERS; i++) c->piezo[i].s1 = c->piezo[i].s2 = 0.0;
    }
    if (c->stage == FLEXLINK_STAGE1) {
        /* eqs. (25), (22)-(23), (12) */
        double reference_rad = profiled_reference(c);
        double correction, theta_m_ref;
        if ((double)c->profile_samples < FLEXLINK_PROFILE_SAMPLES) c->profile_samples += 1;
        correction = sos_step(&c->outer, OUTER, m->gamma_coup);
        theta_m_ref = reference_rad - correction;
        double u1 = sos_step(&c->c1, C1, theta_m_ref - m->theta_m);
        double u2 = sos_step(&c->c2, C2, m->theta_m);
        brake = 0;
        V_m = u1 - u2 + m->gamma_coup * FLEXLINK_DECOUPLING_V_PER_N_M;
        V_m = clip(V_m, c->tuning.V_m_max);
        if (should_switch(c, V_m, c->reference_rad - m->theta_m, m->v_tip_valid, allow_switch)) {
            enter(c, FLEXLINK_BRAKE);
            V_m = 0.0;
            brake = 1;
        }
    } else if (c->stage == FLEXLINK_STAGE2) {
        if (m->v_tip_valid) { /* eq. (27) */
            double total = 0.0;
            for (i = 0; i < FLEXLINK_N_FILTERS; i++) total += sos_step(&c->piezo[i], PIEZO[i], m->v_tip);
            V_p = -c->tuning.kp * total;
        }
        if (vibration_gone(c, m->v_tip, m->v_tip_valid)) {
            enter(c, FLEXLINK_DONE);
            V_p = 0.0;
        }
    }
    if (c->samples_in_stage < 2000000000L) c->samples_in_stage += 1;
    out->V_m = V_m;
    out->V_p = clip(V_p, c->tuning.V_p_max);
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
    controller_reset(&s->ctrl);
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
    if (!(age_s <= max_age_s && age_s >= -FLEXLINK_CLOCK_TOLERANCE_S)) return 2;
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
    s->sat_m_count = fabs(raw->V_m) >= s->ctrl.tuning.V_m_max ? s->sat_m_count + 1 : 0;
    s->sat_p_count = fabs(raw->V_p) >= s->ctrl.tuning.V_p_max ? s->sat_p_count + 1 : 0;
    if (stage_in == FLEXLINK_STAGE1 && raw->stage == FLEXLINK_STAGE1 && fabs(raw->V_m) >= FLEXLINK_STALL_V) {
        s->stall_ring[s->stall_index] = theta_m;
        s->stall_index = s->stall_index + 1 == FLEXLINK_STALL_SAMPLES ? 0 : s->stall_index + 1;
        s->stall_count = s->stall_count + 1 < FLEXLINK_STALL_SAMPLES ? s->stall_count + 1 : FLEXLINK_STALL_SAMPLES;
        if (s->stall_count == FLEXLINK_STALL_SAMPLES) {
            double lo = s->stall_ring[0], hi = s->stall_ring[0];
            for (i = 1; i < FLEXLINK_STALL_SAMPLES; i++) {
                if (s->stall_ring[i] > hi) hi = s->stall_ring[i];
                if (s->stall_ring[i] < lo) lo = s->stall_ring[i];
            }
            stalled = hi - lo <= FLEXLINK_STALL_TOL_RAD;
        }
    } else {
        s->stall_count = 0;
    }
    if (s->sat_m_count >= FLEXLINK_SATURATION_SAMPLES) return FLEXLINK_CODE_V_M_SATURATED;
    if (s->sat_p_count >= FLEXLINK_SATURATION_SAMPLES) return FLEXLINK_CODE_V_P_SATURATED;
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
    th = sensor_code(r->theta_m, r->theta_m_t_s, r->theta_m_valid, now_s, FLEXLINK_THETA_M_RANGE_RAD, FLEXLINK_THETA_M_MAX_AGE_S);
    ga = sensor_code(r->gamma_coup, r->gamma_coup_t_s, r->gamma_coup_valid, now_s, FLEXLINK_GAMMA_COUP_RANGE_N_M,
                     FLEXLINK_GAMMA_COUP_MAX_AGE_S);
    vt = sensor_code(r->v_tip, r->v_tip_t_s, 1, now_s, FLEXLINK_V_TIP_RANGE_M_S, FLEXLINK_V_TIP_MAX_AGE_S);
    push(s->lost_ring, FLEXLINK_LOST_WINDOW, &s->lost_index, &s->lost_count, r->packet_lost);
    push(s->overrun_ring, FLEXLINK_OVERRUN_WINDOW, &s->overrun_index, &s->overrun_count, r->overrun);
    if (th == 0) s->theta_m_last = r->theta_m;
    if (ga == 0) s->gamma_coup_last = r->gamma_coup;

    if (r->estop) active |= 1UL << FLEXLINK_CODE_ESTOP;
    if (r->drive_tripped) active |= 1UL << FLEXLINK_CODE_DRIVE_TRIPPED;
    if (s->lost_count > FLEXLINK_MAX_LOST) active |= 1UL << FLEXLINK_CODE_PACKETS_LOST;
    if (s->overrun_count > FLEXLINK_MAX_OVERRUNS) active |= 1UL << FLEXLINK_CODE_OVERRUNS;
    if (s->envelope_active && th == 0) {
        if (r->theta_m < s->envelope_lo_rad - FLEXLINK_ENVELOPE_MARGIN_RAD ||
            r->theta_m > s->envelope_hi_rad + FLEXLINK_ENVELOPE_MARGIN_RAD)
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
    for (i = 1; i < FLEXLINK_N_CODES; i++) { /* worst reaction, lowest code on ties */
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
    } else if (reaction == FLEXLINK_HOLD && s->hold_count >= FLEXLINK_HOLD_MAX_SAMPLES) {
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
    cmd.V_m = is_finite(cmd.V_m) ? clip(cmd.V_m, s->ctrl.tuning.V_m_max) : 0.0;
    cmd.V_p = is_finite(cmd.V_p) ? clip(cmd.V_p, s->ctrl.tuning.V_p_max) : 0.0;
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
