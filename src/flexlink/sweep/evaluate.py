"""One sweep case -> plant, controller, simulation, metrics (the worker side of a sweep).

Plant variants start from the sweep's model (``flexlink.sweep.base``: identified eqs.
21, 24, 26 and rig data, ``flexlink.model.platform.plant_from_identified``) and change
it the way the physics would:

* ``payload_scale`` multiplies the tip-mass ratio ``mu = m / (rho L)`` implied by the
  identified frequency ratios. Each modal quantity is multiplied by its
  Euler-Bernoulli ratio at the new and the identified ``mu`` (same ``rho``, ``EI``,
  ``L``; ``flexlink.model.beam``): frequency ``w_i``, base participation ``gamma_i``,
  root coupling ``c_i = -EI phi_i''(0)`` (eq. 2), tip deflection ``phi_i(L)`` (eq. 8)
  and PEA gain ``b_i``. The PEA is bonded at the base (Section II), taken short against
  the link, so ``b_i ~ k_p L_p phi_i''(0)`` scales like ``c_i``. Identified deviations
  from the beam (damping, the k_i misfit of modes 2-4) are kept.
* ``frequency_scale[_i]`` scales the stiffness of mode ``i``: ``w_i -> s w_i`` and
  ``c_i -> s^2 c_i`` (beam theory ``c_i = -w_i^2 gamma_i``), shapes unchanged, so the
  link's inertia seen by the hub (``sum gamma_i^2``) stays the same.
* ``damping_scale[_i]`` multiplies ``zeta_i``.
* ``J0_kg_m2`` keeps the identified ``n K_m / J0`` (eq. 21): it scales the effect of
  friction and of the coupling torque on the hub.

The controller is the sweep's (default: eqs. 22-27) with the case's gains, switching
parameters and sample time. Its decoupling gain (eq. 12) stays the nominal
``1 / (n K_m)`` unless ``controller.decoupling_V_per_N_m`` is swept, so a swept plant
inertia is a mismatch the controller does not know about.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Mapping, Sequence
from dataclasses import replace
from functools import lru_cache

import numpy as np

from flexlink.control.controller import TwoStageController
from flexlink.control.parameters import ControllerParameters, OuterLoopParameters
from flexlink.model.beam import BeamModes, BeamParameters, beam_modes
from flexlink.model.identified import IdentifiedLink
from flexlink.model.plant import FlexibleLinkPlant, ModalLink, MotorParameters
from flexlink.model.platform import plant_from_identified
from flexlink.sim.metrics import RunMetrics, run_metrics
from flexlink.sim.simulator import simulate
from flexlink.sweep.base import SweepBase
from flexlink.sweep.cases import Case
from flexlink.sweep.parameters import SWITCHING_FIELDS, Value

METRICS: tuple[str, ...] = tuple(RunMetrics.__dataclass_fields__)
CASE_ERRORS = (ValueError, ArithmeticError, np.linalg.LinAlgError)
"""What a case's own data can make the compiled kernel raise (bad input, numerical trouble)."""
Row = dict[str, object]


@lru_cache(maxsize=32)
def identified_link(
    ident: IdentifiedLink, length_m: float, tip_participation: tuple[float, ...] | None = None
) -> tuple[ModalLink, float]:
    """The modal link of ``ident`` at ``length_m`` and its implied tip-mass ratio."""
    motor = MotorParameters(drive_gain_rad_s2_per_V=ident.motor_gain, viscous_per_s=ident.motor_pole)
    tip = None if tip_participation is None else np.asarray(tip_participation, dtype=float)
    plant = plant_from_identified(ident, motor, length_m=length_m, tip_participation=tip)
    return plant.link, plant.notes["tip_mass_ratio"]


@lru_cache(maxsize=256)
def _unit_beam(tip_mass_ratio: float, n_modes: int) -> BeamModes:
    return beam_modes(BeamParameters(1.0, 1.0, 1.0, tip_mass_ratio), n_modes)


def payload_scaled(link: ModalLink, tip_mass_ratio: float, scale: float) -> ModalLink:
    """``link`` with the tip payload multiplied by ``scale`` (module docstring)."""
    if not (math.isfinite(scale) and scale >= 0.0):
        raise ValueError(f"plant.payload_scale must be a finite number >= 0, got {scale!r}")
    if scale == 1.0:
        return link
    if tip_mass_ratio <= 0.0:
        raise ValueError("plant.payload_scale needs a rig with a tip payload (its implied tip-mass ratio is 0)")
    ref = _unit_beam(tip_mass_ratio, link.n_modes)
    new = _unit_beam(tip_mass_ratio * scale, link.n_modes)
    ratios = {
        "omega_rad_s": new.omega_rad_s / ref.omega_rad_s,
        "gamma": new.gamma / ref.gamma,
        "coupling_N_m": new.coupling_gain / ref.coupling_gain,
        "phi_tip_m": new.phi_tip / ref.phi_tip,
        "pea_gain_per_V": new.curvature_root / ref.curvature_root,
    }
    for name, ratio in ratios.items():
        if not np.all(ratio > 0.0):
            raise ValueError(f"plant.payload_scale = {scale} flips the sign of a mode's {name}; use a smaller change")
    return replace(link, **{name: getattr(link, name) * ratio for name, ratio in ratios.items()})


def mode_scales(params: Mapping[str, Value], kind: str, n_modes: int) -> np.ndarray:
    """Per-mode factors ``kind`` * ``kind_i`` (``kind`` is frequency_scale or damping_scale)."""
    each = [float(params.get(f"{kind}_{i}", 1.0)) for i in range(1, n_modes + 1)]  # modes > MAX_MODES: 1
    scales = float(params[kind]) * np.array(each)
    positive = kind == "plant.frequency_scale"
    bad = ~np.isfinite(scales) | (scales <= 0.0 if positive else scales < 0.0)
    if np.any(bad):
        i = int(np.flatnonzero(bad)[0]) + 1
        need = "positive" if positive else ">= 0"
        raise ValueError(f"{kind} * {kind}_{i} must be {need}, got {scales[i - 1]!r}")
    return scales


def case_plant(params: Mapping[str, Value], base: SweepBase, name: str = "case") -> FlexibleLinkPlant:
    """The rig of one case (module docstring)."""
    ident = base.ident
    motor = MotorParameters(
        drive_gain_rad_s2_per_V=ident.motor_gain,
        viscous_per_s=ident.motor_pole,
        J0_kg_m2=params["plant.J0_kg_m2"],
        coulomb_friction_N_m=params["plant.coulomb_friction_N_m"],
        static_friction_N_m=params.get("plant.static_friction_N_m"),
        V_m_max=params["plant.V_m_max"],
    )
    length_m = float(params["plant.length_m"])
    if not (math.isfinite(length_m) and length_m > 0.0):
        raise ValueError(f"plant.length_m must be a positive number of metres, got {length_m!r}")
    link, mu = identified_link(ident, length_m, base.extras.physical.tip_participation)
    payload = float(params["plant.payload_scale"])
    link = payload_scaled(link, mu, payload)
    freq = mode_scales(params, "plant.frequency_scale", link.n_modes)
    damp = mode_scales(params, "plant.damping_scale", link.n_modes)
    link = replace(
        link,
        omega_rad_s=link.omega_rad_s * freq,
        coupling_N_m=link.coupling_N_m * freq**2,
        zeta=link.zeta * damp,
        strain_pea_N_m_per_V=float(params["plant.strain_pea_N_m_per_V"]),
    )
    return FlexibleLinkPlant(
        motor=motor,
        link=link,
        V_p_max=params["plant.V_p_max"],
        vibrometer_window_rad=params["plant.vibrometer_window_rad"],
        name=name,
        notes={"tip_mass_ratio": mu * payload},
    )


def case_controller(params: Mapping[str, Value], base: SweepBase) -> TwoStageController:
    """The sweep's controller with the case's gains, switching parameters, decoupling and sample time."""
    nominal = base.controller
    switching = replace(
        nominal.switching, **{name: params[f"controller.switching.{name}"] for name in SWITCHING_FIELDS}
    )
    design = replace(
        nominal,
        outer=OuterLoopParameters(Kc=params["controller.Kc"], lam=params["controller.lambda"]),
        piezo=replace(nominal.piezo, kp=params["controller.kp"]),
        switching=switching,
        decoupling_V_per_N_m=params["controller.decoupling_V_per_N_m"],
        sample_time_s=params["scenario.sample_time_s"],
    )
    controller = copy.copy(_controller_template(design, bool(params["controller.stage2_enabled"])))
    controller.reset()  # own state; the discrete blocks are frozen and shared
    return controller


@lru_cache(maxsize=256)
def _controller_template(params: ControllerParameters, stage2_enabled: bool) -> TwoStageController:
    """Discretising the blocks costs more than a compiled run: done once per distinct design."""
    return TwoStageController(params, stage2_enabled=stage2_enabled)


def case_reference(params: Mapping[str, Value]) -> tuple[float | list[tuple[float, float]], float]:
    """The set-point(s) for ``simulate`` and the start time of the last move [s]."""
    ref = params["scenario.reference_rad"]
    if isinstance(ref, tuple):
        return list(ref), ref[-1][0]
    return float(ref), 0.0


def evaluate_case(case: Case) -> dict[str, float]:
    """Metrics of one case with the reference simulator (``flexlink.sim.simulator``)."""
    plant = case_plant(case.params, case.base, case.case_id)
    controller = case_controller(case.params, case.base)
    reference, move_start_s = case_reference(case.params)
    result = simulate(plant, controller, reference, float(case.params["scenario.duration_s"]), engine="reference")
    return run_metrics(result, move_start_s=move_start_s).as_dict()


def failed_row(case: Case, error: BaseException | str) -> Row:
    message = error if isinstance(error, str) else f"{type(error).__name__}: {error}"
    return {"case_index": case.index, **dict.fromkeys(METRICS, math.nan), "error": message}


def evaluate_chunk_python(cases: Sequence[Case]) -> list[Row]:
    """Rows ``{case_index, <metrics>, error}``; a case that raises gets its error and NaN metrics."""
    rows: list[Row] = []
    for case in cases:
        try:
            rows.append({"case_index": case.index, **evaluate_case(case), "error": None})
        except Exception as exc:  # a bad case must not lose the chunk
            rows.append(failed_row(case, exc))
    return rows


def _batch_rows(
    items: list[tuple[Case, FlexibleLinkPlant, TwoStageController, object]], duration_s: float, move_start_s: float
) -> list[Row]:
    from flexlink.sim.batch import simulate_batch

    plants, controllers, references = ([item[k] for item in items] for k in (1, 2, 3))
    result = simulate_batch(plants, controllers, references, duration_s, n_workers=1, move_start_s=move_start_s)
    columns = result.as_columns()
    return [
        {"case_index": case.index, **{name: float(columns[name][i]) for name in METRICS}, "error": None}
        for i, (case, *_) in enumerate(items)
    ]


def evaluate_chunk_batch(cases: Sequence[Case]) -> list[Row]:
    """Same rows as ``evaluate_chunk_python`` (to rounding) from the compiled kernel (``flexlink.sim.batch``).

    Cases are built one by one (a bad parameter fails its case only), then run in one
    ``simulate_batch`` call per (duration, move start); if that call raises a
    ``CASE_ERRORS`` error, its cases are run alone so that only the offending case
    fails. Any other error (the kernel itself broken, say) fails the chunk: the
    executor reports it and the sweep can be resumed once it is fixed.
    """
    rows: dict[int, Row] = {}
    groups: dict[tuple[float, float], list] = {}
    for case in cases:
        try:
            plant = case_plant(case.params, case.base, case.case_id)
            controller = case_controller(case.params, case.base)
            reference, move_start_s = case_reference(case.params)
        except Exception as exc:  # a bad case must not lose the chunk
            rows[case.index] = failed_row(case, exc)
            continue
        key = (float(case.params["scenario.duration_s"]), move_start_s)
        groups.setdefault(key, []).append((case, plant, controller, reference))
    for (duration_s, move_start_s), items in groups.items():
        try:
            batch = _batch_rows(items, duration_s, move_start_s)
        except CASE_ERRORS:
            batch = []
            for item in items:
                try:
                    batch += _batch_rows([item], duration_s, move_start_s)
                except CASE_ERRORS as exc:
                    batch.append(failed_row(item[0], exc))
        rows.update((row["case_index"], row) for row in batch)
    return [rows[case.index] for case in cases]


def evaluate_chunk(cases: Sequence[Case]) -> list[Row]:
    """What every executor runs on a chunk of cases (``evaluate_chunk_python`` is the reference)."""
    return evaluate_chunk_batch(cases)


EVALUATORS = {"compiled": evaluate_chunk, "reference": evaluate_chunk_python}
"""``[sweep] simulator`` -> chunk function."""
