"""Both stages at once: the loop the paper rules out (Section III, "sequential actuation").

The paper runs stage 1 (motor, strain feedback, Fig. 3) and stage 2 (PEA, tip-speed
feedback, Fig. 4) one after the other because the strain reading ``Gamma_coup`` "is
strongly influenced by the induced piezoelectric moment". This module closes both
loops at once on a physical plant (``flexlink.model.physical``), with the vibrometer
assumed to see the tip throughout, and with the PEA's distortion of the strain reading
``D`` on or off (``distortion=False``: the gauge reads the hub torque exactly).

The plant's hub torque includes the PEA term ``h V_p``
(``ModalLink.hub_pea_N_m_per_V``, the angular momentum balance of the truncated
modes): with the motor free, ``theta_m''`` gains ``-h V_p / J0`` and every mode
``+gamma_i h V_p / J0``. The reading is ``Gamma_meas = Gamma_hub + D V_p``.
"""

from __future__ import annotations

import control as ct
import numpy as np

from flexlink.analysis import loops
from flexlink.control.parameters import ControllerParameters
from flexlink.model.plant import OUTPUT_NAMES, FlexibleLinkPlant


def rig_with_pea_hub_torque(plant: FlexibleLinkPlant, distortion: bool = True) -> ct.StateSpace:
    """Linear rig ``[V_m, V_p] -> [theta_m, gamma_coup, theta_t, v_tip]``; ``distortion=False`` drops ``D``."""
    rig = plant.linear_ss(locked=False)
    d = np.array(rig.D, dtype=float)
    if not distortion:
        d[1, 1] = plant.link.hub_pea_N_m_per_V
    return ct.ss(rig.A, rig.B, rig.C, d, inputs=["V_m", "V_p"], outputs=list(OUTPUT_NAMES), name="rig")


def simultaneous_closed_loop(
    plant: FlexibleLinkPlant, params: ControllerParameters, distortion: bool = True
) -> ct.StateSpace:
    """Stage 1 and stage 2 closed at once: ``theta_t_ref -> [theta_m, gamma_coup, theta_t, v_tip, V_m, V_p]``."""
    rig = rig_with_pea_hub_torque(plant, distortion)
    dec = ct.summing_junction(inputs=["V_c", "dec"], output="V_m", name="decouple")
    dec_gain = ct.ss([], [], [], [[params.decoupling_V_per_N_m]], inputs="gamma_coup", outputs="dec", name="dec")
    pea = ct.ss(-loops.filter_bank(params.piezo), inputs="v_tip", outputs="V_p", name="pea")
    return ct.interconnect(
        [rig, dec, dec_gain, pea, *loops.stage1_controller_blocks(params.servo, params.outer)],
        inputs="theta_t_ref",
        outputs=["theta_m", "gamma_coup", "theta_t", "v_tip", "V_m", "V_p"],
    )


def loop_summary(p: np.ndarray) -> dict[str, float | bool]:
    """Stability, largest real part [1/s] and smallest modal damping of the poles ``p``."""
    return {
        "stable": bool(np.max(p.real) < 0.0),
        "max_real_per_s": float(np.max(p.real)),
        "min_damping": loops.min_modal_damping(p),
    }


def simultaneous_case(
    plant: FlexibleLinkPlant, params: ControllerParameters, step_rad: float = 0.5, duration_s: float = 8.0
) -> dict[str, object]:
    """Sequential loops versus both at once (distortion off / on), with the linear step response."""
    s1 = loops.hidden_origin_mode_removed(loops.poles(loops.stage1_closed_loop_plant(plant, params)))
    s2 = loops.poles(loops.stage2_closed_loop(loops.stage2_plant_rig(plant), params.piezo))
    out: dict[str, object] = {
        "n_modes": plant.link.n_modes,
        "tip_mass_ratio": float(plant.notes.get("tip_mass_ratio", float("nan"))),
        "strain_distortion_N_m_per_V": float(plant.notes.get("strain_distortion_N_m_per_V", 0.0)),
        "hub_pea_N_m_per_V": float(plant.notes.get("hub_pea_N_m_per_V", 0.0)),
        "stage1_alone": loop_summary(s1),
        "stage2_alone": loop_summary(s2),
    }
    t = np.arange(0.0, duration_s, params.sample_time_s)
    poles_by_case = {}
    for label, dist in (("both_no_distortion", False), ("both_with_distortion", True)):
        cl = simultaneous_closed_loop(plant, params, dist)
        p = loops.hidden_origin_mode_removed(loops.poles(cl))
        poles_by_case[label] = loops.upper_half(p)
        summary: dict[str, object] = dict(loop_summary(p))
        if summary["stable"]:
            y = ct.forced_response(cl, t, np.full(t.size, step_rad)).outputs
            summary["peak_V_p"] = float(np.max(np.abs(y[5])))
            summary["peak_V_m"] = float(np.max(np.abs(y[4])))
            summary["final_error_rad"] = float(y[2, -1] - step_rad)
        out[label] = summary
    a, b = poles_by_case["both_no_distortion"], poles_by_case["both_with_distortion"]
    if a.size == b.size:
        # the slowest poles (the stage-1 design's) under the distortion
        k = min(4, a.size)
        out["slow_poles_no_distortion"] = [[float(z.real), float(z.imag)] for z in a[:k]]
        out["slow_poles_with_distortion"] = [[float(z.real), float(z.imag)] for z in b[:k]]
    return out
