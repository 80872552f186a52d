"""README.md written beside the exported C files (``string.Template``)."""

README = r"""# flexlink controller in C

Exported by flexlink $version. $summary

`flexlink_controller.h` / `flexlink_controller.c` (fixed C sources) with the generated
`flexlink_parameters.h` (this design's sizes, coefficients and limits) are the
two-stage controller of the
single-link flexible manipulator (decoupling, stage 1, stage 2, the switching
supervisor) and the safety supervisor around it, generated from the Python objects
`TwoStageController` and `SafetySupervisor`. The flexlink test suite compiles this
code and checks it against the Python controller on golden vectors (a step, a chirp,
switches under both rules, fault scenarios): equal to 1e-9 (in practice bit for bit).

## Build

Plain C99, no allocation, no libm beyond `fabs`, doubles throughout:

    cc -std=c99 -O2 -ffp-contract=off -c flexlink_controller.c

Do not use `-ffast-math` (it removes the NaN checks) and keep `-ffp-contract=off`
(fused multiply-adds change the last bits; the loop still works, but the outputs no
longer match the Python reference bit for bit). The target needs an IEEE-754 `double`
(on a Cortex-M4F, doubles are emulated in software: measure the step time). The state
is `sizeof(flexlink_state)` bytes (`flexlink_state_size()`), mostly the lost-packet
and overrun windows; put it in static memory. Keep the three C files in one directory.

## Use, once per sample (every $sample_time_s s)

```c
#include "flexlink_controller.h"

static flexlink_state state;

void on_start(void) { flexlink_init(&state); }

void on_setpoint(double theta_t_rad) { flexlink_set_reference(&state, theta_t_rad); }

void on_sample(double now_s) {
    flexlink_reading r;
    flexlink_output out;
    r.theta_m = encoder_rad();        r.theta_m_t_s = encoder_time_s();    r.theta_m_valid = encoder_ok();
    r.gamma_coup = strain_N_m();      r.gamma_coup_t_s = strain_time_s();  r.gamma_coup_valid = strain_ok();
    r.v_tip = vibrometer_m_s();       r.v_tip_t_s = vibrometer_time_s();   r.v_tip_valid = vibrometer_sees_tip();
    r.estop = estop_pressed();        r.drive_tripped = drive_tripped();
    r.packet_lost = !new_sensor_data(); r.overrun = previous_cycle_late(); r.reset = reset_button();
    flexlink_step(&state, &r, now_s, &out);
    drive_motor(out.command.V_m);     drive_pea(out.command.V_p);          brake(out.command.brake);
    log_row(out.command.stage, out.fault, out.reaction);
}
```

Timestamps and `now_s` must come from the same clock, in seconds. `out.command` is
always finite and within +/-V_m_max, +/-V_p_max: write it to the actuators as it is.

## What the step does

`flexlink_step` runs, in this order, exactly as `flexlink.control.safety.SafetySupervisor.step`:
the sensor checks (flag, finite, plausible range, freshness), the link checks (e-stop,
drive trip, lost packets and overruns counted over a window), the envelope of the move;
the worst reaction over the detected conditions (`POLICY`, the table in the flexlink
docs `docs/faults.md`): latched fault, safe stop, hold (last command again), or a
controller step with unusable readings masked and the switch to stage 2 refused
without a usable vibrometer; the output checks (non-finite, saturation time, stall);
and last the limiting. Stages: `FLEXLINK_IDLE`, `_STAGE1`, `_BRAKE`, `_STAGE2`,
`_DONE`, `_FAULT`. A latched fault (`out.reaction == FLEXLINK_LATCHED`) re-arms only on
a rising edge of `r.reset` in a sample without a fault-level condition; then the
controller is idle and waits for a set-point.

`flexlink_controller_step` is the bare controller (as `TwoStageController.step`), for
a target that brings its own supervision; `allow_switch = 0` refuses the switch to
stage 2 in that sample.

## Numbers

Coefficients are the discrete blocks of the Python controller ($method), written as
the shortest decimal that reads back as the same double. Durations are whole samples.
To change the controller, design it in flexlink, save it as a controller file and
export again: `flexlink export-c --controller controller.toml --out DIR`. A few scalars
can be retuned at run time without a new export (`flexlink_set_tuning`: K_p, mu, the
position tolerance, the done tip speed, V_m_max, V_p_max); `flexlink_init` starts with
the exported values.
"""
