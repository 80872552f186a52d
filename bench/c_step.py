"""Time one step of the exported C controller (target: < 1 us per step).

Exports the paper controller (``flexlink.export.export_c``), compiles it with a small
C driver (``cc -O2 -ffp-contract=off``) and replays the sensor readings of a
closed-loop 0.5 rad move (6 s: stage 1, the brake, stage 2, done) through

- ``flexlink_step``: the safety supervisor with every check, then the controller;
- ``flexlink_controller_step``: the bare controller,

``--repeat`` times each. Prints the mean time per step of the fastest pass, the
median pass, and the slowest single step (timed one by one, clock overhead included).

Usage: python bench/c_step.py [--repeat 200] [--cc cc]
"""

from __future__ import annotations

import argparse
import shutil
import subprocess
import tempfile
from pathlib import Path

import numpy as np

from flexlink.control.controller import TwoStageController
from flexlink.control.paper import paper_controller_parameters
from flexlink.export import export_c
from flexlink.model.platform import paper_platform
from flexlink.sim.simulator import simulate

DRIVER = r"""
#define _POSIX_C_SOURCE 199309L
#include <stdio.h>
#include <stdlib.h>
#include <time.h>
#include "flexlink_controller.h"

static double now(void) {
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return (double)t.tv_sec + 1e-9 * (double)t.tv_nsec;
}

static int cmp(const void *a, const void *b) {
    double x = *(const double *)a, y = *(const double *)b;
    return x < y ? -1 : x > y;
}

int main(int argc, char **argv) {
    static double data[20000 * 5];
    static flexlink_reading readings[20000];
    static flexlink_measurement meas[20000];
    static double passes[2][10000];
    static flexlink_state state;
    static flexlink_controller_state ctrl;
    flexlink_output out;
    flexlink_command cmd;
    volatile double sink = 0.0;
    double worst[2] = {0.0, 0.0};
    int n, i, p, which, repeat = atoi(argv[2]);
    FILE *f = fopen(argv[1], "rb");
    n = (int)(fread(data, sizeof(double), 20000 * 5, f) / 5);
    fclose(f);
    for (i = 0; i < n; i++) {
        double *d = data + 5 * i;
        readings[i].theta_m = meas[i].theta_m = d[1];
        readings[i].gamma_coup = meas[i].gamma_coup = d[2];
        readings[i].v_tip = meas[i].v_tip = d[3];
        readings[i].v_tip_valid = meas[i].v_tip_valid = d[4] != 0.0;
        readings[i].theta_m_t_s = readings[i].gamma_coup_t_s = readings[i].v_tip_t_s = d[0];
        readings[i].theta_m_valid = readings[i].gamma_coup_valid = 1;
        readings[i].estop = readings[i].drive_tripped = readings[i].packet_lost = 0;
        readings[i].overrun = readings[i].reset = 0;
    }
    for (which = 0; which < 2; which++) {
        for (p = 0; p < repeat; p++) {
            double t0;
            flexlink_init(&state);
            flexlink_set_reference(&state, 0.5);
            flexlink_controller_init(&ctrl);
            flexlink_controller_set_reference(&ctrl, 0.5);
            t0 = now();
            if (which == 0)
                for (i = 0; i < n; i++) {
                    flexlink_step(&state, &readings[i], data[5 * i], &out);
                    sink += out.command.V_m;
                }
            else
                for (i = 0; i < n; i++) {
                    flexlink_controller_step(&ctrl, &meas[i], 1, &cmd);
                    sink += cmd.V_m;
                }
            passes[which][p] = (now() - t0) / n;
        }
        flexlink_init(&state);
        flexlink_set_reference(&state, 0.5);
        flexlink_controller_init(&ctrl);
        flexlink_controller_set_reference(&ctrl, 0.5);
        for (i = 0; i < n; i++) {
            double t0 = now(), dt;
            if (which == 0) flexlink_step(&state, &readings[i], data[5 * i], &out);
            else flexlink_controller_step(&ctrl, &meas[i], 1, &cmd);
            dt = now() - t0;
            if (dt > worst[which]) worst[which] = dt;
        }
        qsort(passes[which], (size_t)repeat, sizeof(double), cmp);
        printf("%s %.6e %.6e %.6e %d\n", which == 0 ? "safety" : "bare", passes[which][0],
               passes[which][repeat / 2], worst[which], n);
    }
    printf("stage %d sink %g state_bytes %lu\n", out.command.stage, sink, flexlink_state_size());
    return 0;
}
"""


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=200, help="passes over the 6 s move (default 200)")
    parser.add_argument("--cc", default=shutil.which("cc") or "cc", help="C compiler (default: cc)")
    args = parser.parse_args()
    params = paper_controller_parameters()
    res = simulate(paper_platform(), TwoStageController(params), 0.5, 6.0)
    data = np.column_stack([res.t, res.theta_m, res.gamma_coup, res.v_tip, res.v_tip_valid.astype(float)])
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        export_c(params, d)
        (d / "bench.c").write_text(DRIVER)
        data.astype(np.float64).tofile(d / "readings.bin")
        flags = ["-std=c99", "-O2", "-ffp-contract=off"]
        subprocess.run([args.cc, *flags, "bench.c", "flexlink_controller.c", "-o", "bench"], cwd=d, check=True)
        out = subprocess.run(
            [str(d / "bench"), str(d / "readings.bin"), str(args.repeat)], capture_output=True, text=True, check=True
        ).stdout
    lines = out.split("\n")
    cc_version = subprocess.run([args.cc, "--version"], capture_output=True, text=True).stdout.split("\n")[0]
    print(f"C step time, paper controller, {res.t.size} samples of a 0.5 rad move x {args.repeat} passes")
    print(f"compiler: {cc_version} ({' '.join(flags)})")
    for line in lines[:2]:
        name, best, median, worst, _ = line.split()
        best_ns, median_ns, worst_ns = (float(x) * 1e9 for x in (best, median, worst))
        what = "flexlink_step (safety + controller)" if name == "safety" else "flexlink_controller_step (bare)"
        print(
            f"  {what:38s} best pass {best_ns:6.1f} ns/step, median pass {median_ns:6.1f} ns/step, "
            f"slowest single step {worst_ns / 1e3:6.2f} us;  median / 1 us target = {median_ns / 1e3:.3f}"
        )
    print(f"  state: {lines[2].split()[-1]} bytes; final stage {lines[2].split()[1]} (4 = DONE)")


if __name__ == "__main__":
    main()
