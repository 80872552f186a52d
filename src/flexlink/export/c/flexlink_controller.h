/* flexlink_controller.h: the two-stage controller of a single-link flexible manipulator
 * with its safety supervisor (flexlink export-c). The design's numbers (sizes, fault
 * codes, coefficients) are in the generated flexlink_parameters.h beside this file: to
 * change the controller, export again rather than editing them. See README.md.
 */
#ifndef FLEXLINK_CONTROLLER_H
#define FLEXLINK_CONTROLLER_H

#include "flexlink_parameters.h"

#ifdef __cplusplus
extern "C" {
#endif

/* stages (flexlink.control.supervisor.Stage) */
enum { FLEXLINK_IDLE = 0, FLEXLINK_STAGE1 = 1, FLEXLINK_BRAKE = 2, FLEXLINK_STAGE2 = 3, FLEXLINK_DONE = 4,
       FLEXLINK_FAULT = 5 };

/* reactions, ordered (flexlink.control.safety_policy.Reaction) */
enum { FLEXLINK_NONE = 0, FLEXLINK_TOLERATE = 1, FLEXLINK_HOLD = 2, FLEXLINK_SAFE_STOP = 3,
       FLEXLINK_LATCHED = 4 };

/* fault codes (flexlink.control.safety_policy.FaultCode); bit (1 << code) in flexlink_output.active */
enum { FLEXLINK_FAULT_CODES };

typedef struct { double s1, s2; } flexlink_sos;

/* the scalars an integrator may retune between samples (defaults: the exported design) */
typedef struct {
    double kp;               /* stage-2 gain K_p, eq. (27) */
    double mu_V;             /* eq. (20) threshold on the mean |V_m| [V] */
    double position_tol_rad; /* guarded rule: |theta_t_ref - theta_m| at the switch */
    double done_v_tip_m_s;   /* stage 2 done below this tip speed */
    double V_m_max;          /* motor command limit [V] */
    double V_p_max;          /* PEA command limit [V] */
} flexlink_tuning;

/* what TwoStageController remembers (ControllerState), plus its tuning */
typedef struct {
    flexlink_sos outer, c1, c2;
    flexlink_sos piezo[FLEXLINK_N_FILTERS];
    int stage;
    long samples_in_stage;
    double abs_V_m[FLEXLINK_SWITCH_N]; /* |V_m| of the last stage-1 samples, oldest at abs_head */
    int abs_count, abs_head;
    long hold_count, quiet_count;
    double reference_rad;       /* the set-point: where the move ends */
    int new_reference;
    double reference_start_rad; /* where the reference profile of this move started */
    long profile_samples;       /* stage-1 samples into the profile (stops at its end) */
    flexlink_tuning tuning; /* set by flexlink_controller_init, kept by a safety abort */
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

/* the exported design's tuning; a retune is checked (-1 and kept: a value not finite, K_p or a threshold
   negative, a limit not positive) */
void flexlink_default_tuning(flexlink_tuning *t);
int flexlink_set_tuning(flexlink_controller_state *c, const flexlink_tuning *t);

unsigned long flexlink_state_size(void);
unsigned long flexlink_controller_state_size(void);

#ifdef __cplusplus
}
#endif

#endif /* FLEXLINK_CONTROLLER_H */
