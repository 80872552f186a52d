"""Pack a plant, a controller and a set-point schedule into the flat arrays of ``kernel``.

Index constants (``kernel.P_*``, ``C_*``, ``K_*``, ``S_*``) name the entries. A batch
(``FlatBatch``) stacks the distinct plants, controllers and schedules, padded to the
largest number of modes, filters, window length and set-points, and maps each case to
one of each by index, so a controller or schedule shared by 10,000 cases is stored once.

``kernel_plant`` packs what one compiled run needs of a plant (propagators included)
and keeps the last ``propagators.CACHE_SIZE`` of them, keyed by a digest of every array
and number packed, so a plant built again with the same parameters costs one lookup.
"""

from __future__ import annotations

import sys
import threading
from collections import OrderedDict
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from flexlink.control.blocks import SecondOrderSection
from flexlink.control.controller import ControllerState, TwoStageController
from flexlink.control.supervisor import Stage, SupervisorState
from flexlink.model.plant import FlexibleLinkPlant
from flexlink.model.sensors import SensorParameters, noise_sequence
from flexlink.sim import kernel as K
from flexlink.sim import propagators

COMPENSATED_SUM = sys.version_info >= (3, 12)
"""Python's ``sum`` of floats is Neumaier-compensated from 3.12 on; the kernel follows it."""


@dataclass(frozen=True)
class FlatController:
    """Discrete blocks, supervisor settings and the current state of one controller."""

    sos: np.ndarray  # (3 + n_filters, 5): b0 b1 b2 a1 a2
    ctrl_f: np.ndarray  # (C_SIZE,)
    ctrl_i: np.ndarray  # (K_SIZE,)
    sos_state: np.ndarray  # (3 + n_filters, 2)
    window: np.ndarray  # (N,)
    state_f: np.ndarray  # (F_SIZE,)
    state_i: np.ndarray  # (S_SIZE,)


def _plant_scalars(plant: FlexibleLinkPlant, window_rad: float | None) -> np.ndarray:
    mot = plant.motor
    plant_f = np.zeros(K.P_SIZE)
    plant_f[K.P_NKM] = mot.nKm_N_m_per_V
    plant_f[K.P_FC] = mot.coulomb_friction_N_m
    plant_f[K.P_FS] = mot.breakaway_N_m
    plant_f[K.P_VM_MAX] = mot.V_m_max
    plant_f[K.P_VP_MAX] = plant.V_p_max
    plant_f[K.P_WINDOW] = plant.vibrometer_window_rad if window_rad is None else window_rad
    plant_f[K.P_HUB_PEA] = plant.link.hub_pea_N_m_per_V
    return plant_f


KernelPlant = tuple[np.ndarray, ...]
"""``(phis_t, gams, c_out, d_vp, coupling, plant_f)``: the ``plant`` argument of ``kernel.run_case``."""

_KERNEL_PLANTS: OrderedDict[bytes, KernelPlant] = OrderedDict()
_KERNEL_LOCK = threading.Lock()


def kernel_plant(plant: FlexibleLinkPlant, sample_time_s: float, levels: int, window_rad: float | None) -> KernelPlant:
    """``plant`` packed for ``kernel.run_case`` with its dyadic propagators (cached: do not modify them).

    The arrays stay writeable: numba types read-only arrays apart, which would compile
    ``run_case`` a second time.
    """
    slip = plant.matrices(locked=False)
    locked = plant.matrices(locked=True)
    c_out, d_out = plant.output_matrices()
    plant_f = _plant_scalars(plant, window_rad)
    coupling = np.array(plant.link.coupling_N_m, dtype=float)
    key = propagators.matrices_digest(*slip, *locked, c_out, d_out, coupling, plant_f, float(sample_time_s), levels)
    with _KERNEL_LOCK:
        hit = _KERNEL_PLANTS.get(key)
        if hit is not None:
            _KERNEL_PLANTS.move_to_end(key)
            return hit
    (phi_s, gam_s), (phi_l, gam_l) = propagators.plant_propagators(slip, locked, sample_time_s, levels)
    packed = (
        np.ascontiguousarray(np.stack([phi_s, phi_l]).transpose(0, 1, 3, 2)),
        np.ascontiguousarray(np.stack([gam_s, gam_l])),
        np.ascontiguousarray(c_out),
        np.ascontiguousarray(d_out[:, 1]),
        coupling,
        plant_f,
    )
    with _KERNEL_LOCK:
        _KERNEL_PLANTS[key] = packed
        while len(_KERNEL_PLANTS) > propagators.CACHE_SIZE:
            _KERNEL_PLANTS.popitem(last=False)
    return packed


def clear_setup_cache() -> None:
    """Forget every cached per-plant set-up (packed plants and propagators)."""
    with _KERNEL_LOCK:
        _KERNEL_PLANTS.clear()
    propagators.clear_cache()


def _sos_rows(sections: Sequence[SecondOrderSection]) -> np.ndarray:
    return np.array([[s.b0, s.b1, s.b2, s.a1, s.a2] for s in sections], dtype=float)


def flat_controller(controller: TwoStageController) -> FlatController:
    """Blocks, settings and the current ``controller.state``."""
    s1, s2, sup = controller.stage1, controller.stage2, controller.supervisor
    params = controller.params
    ctrl_f = np.zeros(K.C_SIZE)
    ctrl_f[K.C_DECOUPLING] = s1.decoupling_V_per_N_m
    ctrl_f[K.C_KP] = s2.kp
    ctrl_f[K.C_VM_MAX] = params.V_m_max
    ctrl_f[K.C_VP_MAX] = params.V_p_max
    ctrl_f[K.C_MU_N] = sup.mu * sup.N
    ctrl_f[K.C_POS_TOL] = sup.position_tol_rad
    ctrl_f[K.C_DONE_V] = sup.done_v_tip_m_s
    ctrl_f[K.C_TS] = controller.sample_time_s
    ctrl_f[K.C_PROFILE_N] = controller.profile_length_samples
    ctrl_i = np.zeros(K.K_SIZE, dtype=np.int64)
    ctrl_i[K.K_N] = sup.N
    ctrl_i[K.K_GUARDED] = int(sup.guarded)
    ctrl_i[K.K_HOLD] = sup.hold_samples
    ctrl_i[K.K_BRAKE] = sup.brake_samples
    ctrl_i[K.K_DONE_HOLD] = sup.done_hold_samples
    ctrl_i[K.K_TIMEOUT] = sup.stage2_timeout_samples
    ctrl_i[K.K_STAGE2] = int(controller.stage2_enabled)
    ctrl_i[K.K_COMPENSATED] = int(COMPENSATED_SUM)
    ctrl_i[K.K_NF] = len(s2.filters)
    sos = _sos_rows([s1.outer, s1.c1, s1.c2, *s2.filters])
    sos_state, window, state_f, state_i = pack_state(controller.state, len(s2.filters), sup.N)
    return FlatController(sos, ctrl_f, ctrl_i, sos_state, window, state_f, state_i)


def pack_state(
    state: ControllerState, n_filters: int, window_length: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``ControllerState`` -> ``(sos_state, window, state_f, state_i)``."""
    sos_state = np.zeros((K.SOS_FILTERS + n_filters, 2))
    sos_state[: K.SOS_FILTERS] = np.array(state.stage1, dtype=float)
    if state.stage2:
        sos_state[K.SOS_FILTERS :] = np.array(state.stage2, dtype=float)
    sup = state.supervisor
    window = np.zeros(window_length)
    window[: len(sup.abs_V_m)] = sup.abs_V_m
    state_f = np.zeros(K.F_SIZE)
    state_f[K.F_REF] = state.reference_rad
    state_f[K.F_START] = state.reference_start_rad
    state_i = np.zeros(K.S_SIZE, dtype=np.int64)
    state_i[K.S_STAGE] = int(sup.stage)
    state_i[K.S_SAMPLES] = sup.samples_in_stage
    state_i[K.S_WLEN] = len(sup.abs_V_m)
    state_i[K.S_HOLD] = sup.hold_count
    state_i[K.S_QUIET] = sup.quiet_count
    state_i[K.S_NEWREF] = int(state.new_reference)
    state_i[K.S_PROFILE] = state.profile_samples
    return sos_state, window, state_f, state_i


def unpack_state(
    sos_state: np.ndarray, window: np.ndarray, state_f: np.ndarray, state_i: np.ndarray
) -> ControllerState:
    """Inverse of ``pack_state``: the kernel's final state as a ``ControllerState``."""

    def pair(row: int) -> tuple[float, float]:
        return (float(sos_state[row, 0]), float(sos_state[row, 1]))

    n = window.shape[0]
    head, length = int(state_i[K.S_WHEAD]), int(state_i[K.S_WLEN])
    abs_V_m = [float(window[(head + i) % n]) for i in range(length)]
    supervisor = SupervisorState(
        stage=Stage(int(state_i[K.S_STAGE])),
        samples_in_stage=int(state_i[K.S_SAMPLES]),
        abs_V_m=abs_V_m,
        hold_count=int(state_i[K.S_HOLD]),
        quiet_count=int(state_i[K.S_QUIET]),
    )
    return ControllerState(
        stage1=(pair(K.SOS_OUTER), pair(K.SOS_C1), pair(K.SOS_C2)),
        stage2=tuple(pair(row) for row in range(K.SOS_FILTERS, sos_state.shape[0])),
        supervisor=supervisor,
        reference_rad=float(state_f[K.F_REF]),
        new_reference=bool(state_i[K.S_NEWREF]),
        reference_start_rad=float(state_f[K.F_START]),
        profile_samples=int(state_i[K.S_PROFILE]),
    )


def setpoint_arrays(setpoints: Sequence[tuple[float, float]]) -> tuple[np.ndarray, np.ndarray]:
    """Sorted ``[(time_s, theta_t_rad)]`` -> ``(times, angles)``."""
    return (np.array([t for t, _ in setpoints], dtype=float), np.array([r for _, r in setpoints], dtype=float))


def metric_settings(move_start_s: float, tol_rad: float, residual_window_s: float) -> np.ndarray:
    q = np.zeros(3)
    q[K.Q_MOVE_START], q[K.Q_TOL], q[K.Q_WINDOW] = move_start_s, tol_rad, residual_window_s
    return q


def _stack(arrays: Sequence[np.ndarray], shape: tuple[int, ...], dtype: type = float) -> np.ndarray:
    """Zero-padded stack of ``arrays`` into ``(len(arrays), *shape)``."""
    out = np.zeros((len(arrays), *shape), dtype=dtype)
    for i, arr in enumerate(arrays):
        out[(i, *tuple(slice(0, s) for s in arr.shape))] = arr
    return out


MODAL_FIELDS = ("omega_rad_s", "zeta", "gamma", "coupling_N_m", "pea_gain_per_V", "phi_tip_m")
"""Per-mode parameters of ``ModalLink`` in the order of ``kernel.L_*``."""


def plant_parameters(plants: Sequence[FlexibleLinkPlant]) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The parameters that ``kernel.plant_matrices`` builds each plant's matrices from, stacked.

    ``(n_modes (P,), model (P, MODEL_SIZE), modal (P, 6, m_max) zero-padded, plant_f (P, P_SIZE))``:
    gathering numbers is all a batch does per plant in Python.
    """
    n_modes = np.array([p.link.n_modes for p in plants], dtype=np.int64)
    m_max = int(n_modes.max())
    model = np.array(
        [
            (
                p.motor.drive_gain_rad_s2_per_V,
                p.motor.viscous_per_s,
                p.motor.J0_kg_m2,
                p.link.strain_pea_N_m_per_V,
                p.link.length_m,
            )
            for p in plants
        ],
        dtype=float,
    ).reshape(len(plants), K.MODEL_SIZE)
    if np.all(n_modes == m_max):
        modal = np.stack([np.array([getattr(p.link, f) for p in plants], dtype=float) for f in MODAL_FIELDS], axis=1)
    else:
        modal = np.zeros((len(plants), len(MODAL_FIELDS), m_max))
        for i, p in enumerate(plants):
            for j, f in enumerate(MODAL_FIELDS):
                modal[i, j, : n_modes[i]] = getattr(p.link, f)
    plant_f = np.array(
        [
            (
                p.motor.nKm_N_m_per_V,
                p.motor.coulomb_friction_N_m,
                p.motor.breakaway_N_m,
                p.motor.V_m_max,
                p.V_p_max,
                p.vibrometer_window_rad,
                p.link.hub_pea_N_m_per_V,
            )
            for p in plants
        ],
        dtype=float,
    ).reshape(len(plants), K.P_SIZE)
    return n_modes, model, np.ascontiguousarray(modal), plant_f


def flat_sensors(p: SensorParameters | None, n_samples: int) -> tuple[np.ndarray, np.ndarray]:
    """``(sensor_f, noise)`` of ``kernel.run_case``: ``TruthSensors(p)``, or ideal sensors for ``None``.

    Ideal sensors give ``SN_ON = 0`` and a 1-sample placeholder for the noise.
    """
    sensor_f = np.zeros(K.SN_SIZE)
    if p is None:
        return sensor_f, np.zeros((1, 2))
    sensor_f[K.SN_ON] = 1.0
    sensor_f[K.SN_ENC_STEP] = p.encoder_step_rad
    sensor_f[K.SN_OFFSET] = p.strain_offset_N_m
    sensor_f[K.SN_STRAIN_NOISE] = p.strain_noise_N_m
    sensor_f[K.SN_VIB_NOISE] = p.vibrometer_noise_m_s
    sensor_f[K.SN_VIB_RANGE] = p.vibrometer_range_m_s
    sensor_f[K.SN_WINDOW] = p.vibrometer_window_rad
    return sensor_f, noise_sequence(p, n_samples)


@dataclass(frozen=True)
class FlatBatch:
    """The tuples that ``kernel.run_cases`` takes; one row per distinct plant/controller/schedule/sensors."""

    plants: tuple[np.ndarray, ...]  # n_modes, model, modal, plant_f (plant_parameters)
    controllers: tuple[np.ndarray, ...]  # sos, ctrl_f, ctrl_i, sos_state, window, state_f, state_i
    references: tuple[np.ndarray, ...]  # sp_t, sp_v, n_sp
    sensors: tuple[np.ndarray, ...]  # sensor_f (S, SN_SIZE), noise (S, n, 2) (flat_sensors, padded)
    cases: tuple[np.ndarray, ...]  # plant_idx, ctrl_idx, ref_idx, sensor_idx, delay, n_samples

    @property
    def n_cases(self) -> int:
        return int(self.cases[0].shape[0])

    @property
    def max_samples(self) -> int:
        return int(self.cases[5].max())


def flat_batch(
    plants: Sequence[FlexibleLinkPlant],
    controllers: Sequence[FlatController],
    references: Sequence[tuple[np.ndarray, np.ndarray]],
    sensors: Sequence[tuple[np.ndarray, np.ndarray]],
    plant_idx: np.ndarray,
    ctrl_idx: np.ndarray,
    ref_idx: np.ndarray,
    sensor_idx: np.ndarray,
    delays: np.ndarray,
    n_samples: np.ndarray,
) -> FlatBatch:
    """Stack distinct items (padded) and the per-case indices into a ``FlatBatch``."""
    plant_t = plant_parameters(plants)
    rows = max(c.sos.shape[0] for c in controllers)
    w_max = max(c.window.shape[0] for c in controllers)
    ctrl_t = (
        _stack([c.sos for c in controllers], (rows, 5)),
        np.stack([c.ctrl_f for c in controllers]),
        np.stack([c.ctrl_i for c in controllers]),
        _stack([c.sos_state for c in controllers], (rows, 2)),
        _stack([c.window for c in controllers], (w_max,)),
        np.stack([c.state_f for c in controllers]),
        np.stack([c.state_i for c in controllers]),
    )
    s_max = max(t.shape[0] for t, _ in references)
    ref_t = (
        _stack([t for t, _ in references], (s_max,)),
        _stack([v for _, v in references], (s_max,)),
        np.array([t.shape[0] for t, _ in references], dtype=np.int64),
    )
    n_noise = max(noise.shape[0] for _, noise in sensors)
    sensor_t = (np.stack([f for f, _ in sensors]), _stack([noise for _, noise in sensors], (n_noise, 2)))
    case_t = tuple(
        np.ascontiguousarray(a, dtype=np.int64) for a in (plant_idx, ctrl_idx, ref_idx, sensor_idx, delays, n_samples)
    )
    return FlatBatch(plant_t, ctrl_t, ref_t, sensor_t, case_t)
