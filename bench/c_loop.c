/* Plain C version of flexlink's sampled-data loop (flexlink/sim/kernel.py, plain-loop path).
 *
 * bench/run.py fills in the constants of one plant, controller and set-point schedule
 * (line "@CONSTANTS@"), compiles this file with `cc -O2` and runs it. The loop is the
 * kernel's, operation for operation (same propagators, same sums left to right, no FMA
 * at -O2 on x86-64), so its results equal the kernel's plain-loop path bit for bit; main()
 * times REPEATS runs with clock_gettime (wall and this process's CPU time) and prints JSON.
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

/*@CONSTANTS@*/

enum { IDLE = 0, STAGE1 = 1, BRAKE = 2, STAGE2 = 3, DONE = 4 };
enum { SLIP = 0, LOCKED = 1 };
#define FULL (1L << LEVELS)

typedef struct {
    double sos_state[3 + N_FILTERS][2];
    double window[WIN_N];
    int stage, samples, wlen, whead, hold, quiet, newref;
    double reference;
} Ctrl;

static double sos_step(Ctrl *c, int row, double u) {
    const double *k = SOS[row];
    double y = k[0] * u + c->sos_state[row][0];
    double s1 = k[1] * u - k[3] * y + c->sos_state[row][1];
    double s2 = k[2] * u - k[4] * y;
    c->sos_state[row][0] = s1;
    c->sos_state[row][1] = s2;
    return y;
}

static double clip(double v, double lim) {
    if (v > lim) return lim;
    if (v < -lim) return -lim;
    return v;
}

static void enter(Ctrl *c, int stage) {
    c->stage = stage;
    c->samples = c->wlen = c->whead = c->hold = c->quiet = 0;
}

static int motor_settled(Ctrl *c, double V_m) {
    if (c->wlen < WIN_N) {
        int slot = c->whead + c->wlen;
        c->window[slot >= WIN_N ? slot - WIN_N : slot] = fabs(V_m);
        c->wlen++;
    } else {
        c->window[c->whead] = fabs(V_m);
        c->whead = c->whead + 1 < WIN_N ? c->whead + 1 : 0;
    }
    if (c->wlen != WIN_N) return 0;
    double total = 0.0;
    int i = c->whead;
    for (int n = 0; n < c->wlen; n++) {
        total += c->window[i];
        if (++i == WIN_N) i = 0;
    }
    return total <= MU_N;
}

static int should_switch(Ctrl *c, double V_m, double err, int valid) {
    int settled = motor_settled(c, V_m);
    if (!GUARDED) return settled;
    if (settled && fabs(err) <= POS_TOL && valid)
        c->hold++;
    else
        c->hold = 0;
    return c->hold >= HOLD;
}

static int vibration_gone(Ctrl *c, double v_tip) {
    c->quiet = fabs(v_tip) <= DONE_V ? c->quiet + 1 : 0;
    return c->quiet >= DONE_HOLD || c->samples >= TIMEOUT;
}

static void set_reference(Ctrl *c, double r) {
    if (c->stage == STAGE1 && !c->newref) {
        c->reference = r;
        return;
    }
    if (r != c->reference || c->stage == IDLE) {
        c->reference = r;
        c->newref = 1;
    }
}

static int controller_step(Ctrl *c, double theta_m, double gamma, double v_tip, int valid, double *V_m_out,
                           double *V_p_out, int *brake_out) {
    if (c->newref) {
        c->newref = 0;
        if (c->stage != STAGE1) c->sos_state[0][0] = c->sos_state[0][1] = 0.0; /* restart C(s) */
        enter(c, STAGE1);
    } else if (c->stage == BRAKE && c->samples >= BRAKE_N) {
        enter(c, STAGE2_ON ? STAGE2 : DONE);
        for (int i = 0; i < N_FILTERS; i++) c->sos_state[3 + i][0] = c->sos_state[3 + i][1] = 0.0;
    }
    double V_m = 0.0, V_p = 0.0;
    int brake = 1;
    if (c->stage == STAGE1) {
        brake = 0;
        double correction = sos_step(c, 0, gamma);
        double theta_m_ref = c->reference - correction;
        double u1 = sos_step(c, 1, theta_m_ref - theta_m);
        double u2 = sos_step(c, 2, theta_m);
        V_m = clip(u1 - u2 + gamma * DECOUPLING, VM_MAX);
        if (should_switch(c, V_m, c->reference - theta_m, valid)) {
            enter(c, BRAKE);
            V_m = 0.0;
            brake = 1;
        }
    } else if (c->stage == STAGE2) {
        if (valid) {
            double total = 0.0;
            for (int i = 0; i < N_FILTERS; i++) total += sos_step(c, 3 + i, v_tip);
            V_p = -KP * total;
        }
        if (vibration_gone(c, valid ? v_tip : 0.0)) {
            enter(c, DONE);
            V_p = 0.0;
        }
    }
    c->samples++;
    *V_m_out = V_m;
    *V_p_out = clip(V_p, VP_MAX);
    *brake_out = brake;
    return c->stage;
}

static void propagate(int set, int level, const double *x, double V_m, double V_p, double gf, double *out) {
    const double(*phi)[N_STATES] = PHI[set][level];
    const double(*gam)[3] = GAM[set][level];
    int i = 0;
    for (; i + 4 <= N_STATES; i += 4) {
        double a0 = 0.0, a1 = 0.0, a2 = 0.0, a3 = 0.0;
        for (int j = 0; j < N_STATES; j++) {
            double xj = x[j];
            a0 += phi[i][j] * xj;
            a1 += phi[i + 1][j] * xj;
            a2 += phi[i + 2][j] * xj;
            a3 += phi[i + 3][j] * xj;
        }
        out[i] = a0, out[i + 1] = a1, out[i + 2] = a2, out[i + 3] = a3;
    }
    for (; i < N_STATES; i++) {
        double a0 = 0.0;
        for (int j = 0; j < N_STATES; j++) a0 += phi[i][j] * x[j];
        out[i] = a0;
    }
    for (i = 0; i < N_STATES; i++) out[i] = out[i] + (gam[i][0] * V_m + gam[i][1] * V_p + gam[i][2] * gf);
}

static double drive_torque(const double *x, double V_m, double V_p) {
    double acc = 0.0;
    for (int i = 0; i < N_MODES; i++) acc += COUPLING[i] * x[2 + 2 * i];
    return NKM * V_m - (acc + HUB_PEA * V_p);
}

static int leave_rest(const double *x, double V_m, double V_p) {
    double t = drive_torque(x, V_m, V_p);
    if (fabs(t) > FS) return t > 0 ? 1 : -1;
    return 0;
}

static int advance(double *x, int regime, double V_m, double V_p, int braked) {
    double x_try[N_STATES];
    if (-VM_MAX_PLANT > V_m) V_m = -VM_MAX_PLANT;
    if (VM_MAX_PLANT < V_m) V_m = VM_MAX_PLANT;
    if (-VP_MAX_PLANT > V_p) V_p = -VP_MAX_PLANT;
    if (VP_MAX_PLANT < V_p) V_p = VP_MAX_PLANT;
    if (braked) {
        x[1] = 0.0;
        propagate(LOCKED, 0, x, V_m, V_p, 0.0, x_try);
        memcpy(x, x_try, sizeof x_try);
        return 0;
    }
    if (FRICTIONLESS) {
        int r = x[1] >= 0 ? 1 : -1;
        propagate(SLIP, 0, x, V_m, V_p, 0.0, x_try);
        memcpy(x, x_try, sizeof x_try);
        return r;
    }
    if (regime == 0 || x[1] == 0.0) {
        regime = leave_rest(x, V_m, V_p);
        if (regime == 0 && x[1] != 0.0) x[1] = 0.0;
    }
    long j = 0, cap = FULL;
    while (j < FULL) {
        long low = j & -j;
        long size = low ? low : FULL;
        if (cap < size) size = cap;
        int level = LEVELS;
        for (long s = size; s > 1; s >>= 1) level--;
        propagate(regime == 0 ? LOCKED : SLIP, level, x, V_m, V_p, regime * FC, x_try);
        int event = regime == 0 ? fabs(drive_torque(x_try, V_m, V_p)) > FS : x_try[1] * regime <= 0.0;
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
        cap = FULL;
        if (regime == 0) {
            regime = drive_torque(x, V_m, V_p) > 0 ? 1 : -1;
        } else {
            x[1] = 0.0;
            regime = leave_rest(x, V_m, V_p);
        }
    }
    return regime;
}

typedef struct {
    double switch_time_s, settling_time_s, residual, final_error, peak_V_m, peak_V_p, theta_t_sum;
} Metrics;

static void run(Metrics *m) {
    Ctrl c;
    memset(&c, 0, sizeof c);
    double x[N_STATES] = {0};
    double t_last = (N_SAMPLES - 1) * TS, target = SP_V[0];
    for (int i = 0; i < N_SP; i++)
        if (SP_T[i] <= t_last + 1e-12) target = SP_V[i];
    double tail_start = t_last - RESIDUAL_WINDOW;
    long first_brake = -1, last_outside = -1;
    double residual = 0.0, peak_vm = 0.0, peak_vp = 0.0, theta_t = 0.0, theta_t_sum = 0.0, vp_applied = 0.0;
    double aim = SP_V[0];
    int regime = 0, next_sp = 0;
    for (long k = 0; k < N_SAMPLES; k++) {
        double t = k * TS;
        while (next_sp < N_SP && SP_T[next_sp] <= t + 1e-12) {
            aim = SP_V[next_sp++];
            set_reference(&c, aim);
        }
        double o0 = 0.0, o1 = 0.0, o2 = 0.0, o3 = 0.0;
        for (int j = 0; j < N_STATES; j++) {
            o0 += C_OUT[0][j] * x[j];
            o1 += C_OUT[1][j] * x[j];
            o2 += C_OUT[2][j] * x[j];
            o3 += C_OUT[3][j] * x[j];
        }
        double theta_m = o0 + D_VP[0] * vp_applied, gamma = o1 + D_VP[1] * vp_applied;
        theta_t = o2 + D_VP[2] * vp_applied;
        double v_tip = o3 + D_VP[3] * vp_applied;
        int valid = fabs(theta_t - aim) <= WINDOW_RAD;
        double V_m, V_p;
        int brake;
        int stage = controller_step(&c, theta_m, gamma, valid ? v_tip : 0.0, valid, &V_m, &V_p, &brake);
        theta_t_sum += theta_t;
        if (stage == BRAKE && first_brake < 0) first_brake = k;
        if (t >= 0.0 && fabs(theta_t - target) > SETTLING_TOL) last_outside = k;
        if (t >= tail_start && fabs(v_tip) > residual) residual = fabs(v_tip);
        if (fabs(V_m) > peak_vm) peak_vm = fabs(V_m);
        if (fabs(V_p) > peak_vp) peak_vp = fabs(V_p);
        vp_applied = V_p;
        regime = advance(x, regime, V_m, V_p, brake);
    }
    m->switch_time_s = first_brake >= 0 ? first_brake * TS : NAN;
    m->settling_time_s = last_outside < 0 ? 0.0 : last_outside == N_SAMPLES - 1 ? NAN : (last_outside + 1) * TS;
    m->residual = residual;
    m->final_error = theta_t - target;
    m->peak_V_m = peak_vm;
    m->peak_V_p = peak_vp;
    m->theta_t_sum = theta_t_sum;
}

static int cmp(const void *a, const void *b) {
    double d = *(const double *)a - *(const double *)b;
    return (d > 0) - (d < 0);
}

int main(void) {
    static double times[REPEATS], cpu[REPEATS];
    Metrics m;
    for (int r = 0; r < REPEATS; r++) {
        struct timespec t0, t1, c0, c1;
        clock_gettime(CLOCK_MONOTONIC, &t0);
        clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &c0);
        run(&m);
        clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &c1);
        clock_gettime(CLOCK_MONOTONIC, &t1);
        times[r] = (t1.tv_sec - t0.tv_sec) + 1e-9 * (t1.tv_nsec - t0.tv_nsec);
        cpu[r] = (c1.tv_sec - c0.tv_sec) + 1e-9 * (c1.tv_nsec - c0.tv_nsec);
    }
    qsort(times, REPEATS, sizeof times[0], cmp);
    qsort(cpu, REPEATS, sizeof cpu[0], cmp);
    printf("{\"repeats\": %d, \"median_s\": %.9e, \"min_s\": %.9e, \"cpu_median_s\": %.9e, \"cpu_min_s\": %.9e, "
           "\"switch_time_s\": %.17g, "
           "\"settling_time_s\": %.17g, \"residual_v_tip_m_s\": %.17g, \"final_error_rad\": %.17g, "
           "\"peak_V_m\": %.17g, \"peak_V_p\": %.17g, \"theta_t_sum\": %.17g}\n",
           REPEATS, times[REPEATS / 2], times[0], cpu[REPEATS / 2], cpu[0], m.switch_time_s, m.settling_time_s, m.residual, m.final_error,
           m.peak_V_m, m.peak_V_p, m.theta_t_sum);
    return 0;
}
