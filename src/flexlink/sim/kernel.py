"""The sampled-data loop of ``simulate`` compiled with numba, metrics included.

One call of ``run_case`` is one run of ``flexlink.sim.simulator.simulate_reference``
with ideal sensors or the truth rig's (``TruthSensors``: encoder quantisation, strain
noise and offset, vibrometer noise, range and field of view): per sample the set-point
schedule, the outputs ``C x + D V_p`` (eqs. 8, 9), the readings, ``TwoStageController.step`` (stage 1 eqs. 12,
22-25, stage 2 eq. 27, the supervisor of Fig. 6 / eq. 20 with both rules), the command
delay line and ``HybridStepper.advance`` (exact ZOH per regime, stick-slip located on
the dyadic grid, brake). Every operation mirrors the reference in kind and order (same
propagators, every product summed row by row from left to right as
``flexlink.sim.propagators.row_sums`` does, same comparisons), so the series are
bit-identical to the reference's.

The data come as flat arrays (``flexlink.sim.flatten`` packs them; the index constants
below name their entries). Propagators are stored transposed (``phis_t[r, k] =
Phi_k^T``): the product ``Phi x`` then runs over contiguous columns, all rows at once
(a loop the compiler can vectorise), each row still summed in the order ``j = 0..n-1``. ``run_cases`` runs a
range of cases of a padded batch (threads run disjoint ranges at once), computing each
plant's propagators in the kernel (``dyadic_propagators``).

All functions are ``cache=True`` (a second process loads the machine code from the
cache, see docs/performance.md) and ``nogil=True`` (threads run cases in parallel); the
per-sample ones also ``_nrt=False`` (see ``HOT``). Keep every jitted function in this
module: numba's cache does not see changes in other modules. Only ``run_case`` and
``run_cases`` are called from Python, each with one signature, so a process compiles
(or loads) at most these two.
"""

from __future__ import annotations

import numpy as np
from numba import njit

HOT = {"cache": True, "nogil": True, "_nrt": False}
"""Options of the per-sample functions: without numba's reference counting (NRT), which
would otherwise count every array passed to a helper (two atomic operations each, several
times the cost of the arithmetic). They allocate nothing; callers pass work buffers."""
INLINE = {**HOT, "inline": "always"}
"""Helpers are inlined into their caller by numba itself: compiled once, inside the entry
point, instead of once on their own and again in every caller (a cold compile takes
about half the time)."""

# supervisor stages (flexlink.control.supervisor.Stage)
IDLE, STAGE1, BRAKE, STAGE2, DONE = 0, 1, 2, 3, 4
# motor regime (HybridStepper): 0 stuck, +/-1 slipping; propagator sets
STUCK = 0
SLIP, LOCKED = 0, 1

# plant_f: plant scalars
P_NKM, P_FC, P_FS, P_VM_MAX, P_VP_MAX, P_WINDOW, P_HUB_PEA = 0, 1, 2, 3, 4, 5, 6
P_SIZE = 7
# model: what plant_matrices needs besides plant_f (FlexibleLinkPlant.matrices / output_matrices)
MP_DRIVE_GAIN, MP_VISCOUS, MP_J0, MP_STRAIN_PEA, MP_LENGTH = 0, 1, 2, 3, 4
MODEL_SIZE = 5
# modal: per-mode rows (flatten.MODAL_FIELDS)
L_OMEGA, L_ZETA, L_GAMMA, L_COUPLING, L_PEA, L_PHI_TIP = 0, 1, 2, 3, 4, 5
# ctrl_f: controller scalars (C_MU_N is mu * N as the supervisor computes it)
C_DECOUPLING, C_KP, C_VM_MAX, C_VP_MAX, C_MU_N, C_POS_TOL, C_DONE_V, C_TS, C_PROFILE_N = 0, 1, 2, 3, 4, 5, 6, 7, 8
C_SIZE = 9
# ctrl_i: controller integers
K_N, K_GUARDED, K_HOLD, K_BRAKE, K_DONE_HOLD, K_TIMEOUT, K_STAGE2, K_COMPENSATED, K_NF = 0, 1, 2, 3, 4, 5, 6, 7, 8
K_SIZE = 9
# sos rows: outer loop C, servo C1, C2, then the stage-2 filters F_i; columns b0 b1 b2 a1 a2
SOS_OUTER, SOS_C1, SOS_C2, SOS_FILTERS = 0, 1, 2, 3
# state_i / state_f: controller state besides the block states and the |V_m| window
S_STAGE, S_SAMPLES, S_WLEN, S_WHEAD, S_HOLD, S_QUIET, S_NEWREF, S_PROFILE = 0, 1, 2, 3, 4, 5, 6, 7
S_SIZE = 8
F_REF, F_START = 0, 1
F_SIZE = 2
# metric_q: metric settings; metrics: run_metrics fields
Q_MOVE_START, Q_TOL, Q_WINDOW = 0, 1, 2
M_SWITCH, M_SETTLING, M_RESIDUAL, M_FINAL_ERROR, M_PEAK_VM, M_PEAK_VP = 0, 1, 2, 3, 4, 5
M_SIZE = 6
# series rows: float signals, then int8 signals
R_THETA_M, R_THETA_T, R_GAMMA, R_V_TIP, R_V_M, R_V_P, R_REF = 0, 1, 2, 3, 4, 5, 6
R_FLOAT_SIZE = 7
R_VALID, R_BRAKE, R_STAGE = 0, 1, 2
R_INT_SIZE = 3

# sensor_f: sensor model scalars (SN_ON 0: IdealSensors, 1: flexlink.model.sensors.TruthSensors)
SN_ON, SN_ENC_STEP, SN_OFFSET, SN_STRAIN_NOISE, SN_VIB_NOISE, SN_VIB_RANGE, SN_WINDOW = 0, 1, 2, 3, 4, 5, 6
SN_SIZE = 7

SETPOINT_SLACK_S = 1e-12  # simulate() applies a set-point when t_sp <= t_k + 1e-12


# ----------------------------------------------------------------------------- controller


@njit(**INLINE)
def _sos_step(sos, state, row, u):
    """``SecondOrderSection.step``: transposed direct form II, state updated in place."""
    y = sos[row, 0] * u + state[row, 0]
    s1 = sos[row, 1] * u - sos[row, 3] * y + state[row, 1]
    s2 = sos[row, 2] * u - sos[row, 4] * y
    state[row, 0] = s1
    state[row, 1] = s2
    return y


@njit(**INLINE)
def _clip(value, limit):
    """``controller._clip``."""
    if value > limit:
        return limit
    if value < -limit:
        return -limit
    return value


@njit(**INLINE)
def _enter(state_i, stage):
    """``SupervisorState.enter``."""
    state_i[S_STAGE] = stage
    state_i[S_SAMPLES] = 0
    state_i[S_WLEN] = 0
    state_i[S_WHEAD] = 0
    state_i[S_HOLD] = 0
    state_i[S_QUIET] = 0


@njit(**INLINE)
def window_sum(window, head, length, capacity, compensated):
    """Python's ``sum(list)`` of the ring buffer, oldest first (Neumaier-compensated on Python >= 3.12)."""
    total = 0.0
    comp = 0.0
    i = head
    for _ in range(length):
        v = window[i]
        i += 1
        if i == capacity:
            i = 0
        if compensated:
            t = total + v
            if abs(total) >= abs(v):
                comp += (total - t) + v
            else:
                comp += (v - t) + total
            total = t
        else:
            total += v
    if compensated and comp != 0.0 and np.isfinite(comp):
        total += comp
    return total


@njit(**INLINE)
def _motor_settled(ctrl_f, ctrl_i, state_i, window, V_m):
    """``Supervisor.motor_settled``, eq. (20): mean of the last N ``|V_m|`` <= mu."""
    n = ctrl_i[K_N]
    length = state_i[S_WLEN]
    head = state_i[S_WHEAD]
    if length < n:
        slot = head + length
        window[slot - n if slot >= n else slot] = abs(V_m)
        length += 1
        state_i[S_WLEN] = length
    else:
        window[head] = abs(V_m)
        head = head + 1 if head + 1 < n else 0
        state_i[S_WHEAD] = head
    if length != n:
        return False
    return window_sum(window, head, length, n, ctrl_i[K_COMPENSATED]) <= ctrl_f[C_MU_N]


@njit(**INLINE)
def _should_switch(ctrl_f, ctrl_i, state_i, window, V_m, position_error_rad, v_tip_valid):
    """``Supervisor.should_switch``: eq. (20) alone (paper) or held near the target (guarded)."""
    settled = _motor_settled(ctrl_f, ctrl_i, state_i, window, V_m)
    if not ctrl_i[K_GUARDED]:
        return settled
    if settled and abs(position_error_rad) <= ctrl_f[C_POS_TOL] and v_tip_valid:
        state_i[S_HOLD] += 1
    else:
        state_i[S_HOLD] = 0
    return state_i[S_HOLD] >= ctrl_i[K_HOLD]


@njit(**INLINE)
def _vibration_gone(ctrl_f, ctrl_i, state_i, v_tip, valid):
    """``Supervisor.vibration_gone``."""
    if valid and abs(v_tip) <= ctrl_f[C_DONE_V]:
        state_i[S_QUIET] += 1
    else:
        state_i[S_QUIET] = 0
    return state_i[S_QUIET] >= ctrl_i[K_DONE_HOLD] or state_i[S_SAMPLES] >= ctrl_i[K_TIMEOUT]


@njit(**INLINE)
def profiled_reference(ctrl_f, state_f, state_i):
    """``TwoStageController.profiled_reference_rad`` (``flexlink.control.reference``)."""
    k = state_i[S_PROFILE]
    n = ctrl_f[C_PROFILE_N]
    if k >= n:
        return state_f[F_REF]
    tau = k / n
    share = tau * tau * tau * (10.0 + tau * (-15.0 + 6.0 * tau))
    return state_f[F_START] + (state_f[F_REF] - state_f[F_START]) * share


@njit(**INLINE)
def set_reference(ctrl_f, state_f, state_i, theta_t_ref_rad):
    """``TwoStageController.set_reference``."""
    if state_i[S_STAGE] == STAGE1 and not state_i[S_NEWREF]:
        if theta_t_ref_rad != state_f[F_REF]:
            state_f[F_START] = profiled_reference(ctrl_f, state_f, state_i)
            state_i[S_PROFILE] = 0
            state_f[F_REF] = theta_t_ref_rad
        return
    if theta_t_ref_rad != state_f[F_REF] or state_i[S_STAGE] == IDLE:
        state_f[F_START] = profiled_reference(ctrl_f, state_f, state_i)
        state_i[S_PROFILE] = 0
        state_f[F_REF] = theta_t_ref_rad
        state_i[S_NEWREF] = 1


@njit(**INLINE)
def controller_step(sos, ctrl_f, ctrl_i, sos_state, window, state_f, state_i, theta_m, gamma_coup, v_tip, valid):
    """``TwoStageController.step`` -> ``(V_m, V_p, brake, stage)``."""
    if state_i[S_NEWREF]:
        state_i[S_NEWREF] = 0
        if state_i[S_STAGE] != STAGE1:  # a new move restarts the outer loop's integrator C(s)
            sos_state[SOS_OUTER, 0] = 0.0
            sos_state[SOS_OUTER, 1] = 0.0
        _enter(state_i, STAGE1)
    elif state_i[S_STAGE] == BRAKE and state_i[S_SAMPLES] >= ctrl_i[K_BRAKE]:
        _enter(state_i, STAGE2 if ctrl_i[K_STAGE2] else DONE)
        for i in range(ctrl_i[K_NF]):
            sos_state[SOS_FILTERS + i, 0] = 0.0
            sos_state[SOS_FILTERS + i, 1] = 0.0
    V_m = 0.0
    V_p = 0.0
    brake = True
    stage = state_i[S_STAGE]
    if stage == STAGE1:
        brake = False
        reference_rad = profiled_reference(ctrl_f, state_f, state_i)
        if state_i[S_PROFILE] < ctrl_f[C_PROFILE_N]:
            state_i[S_PROFILE] += 1
        correction = _sos_step(sos, sos_state, SOS_OUTER, gamma_coup)  # eq. (25)
        theta_m_ref = reference_rad - correction
        u1 = _sos_step(sos, sos_state, SOS_C1, theta_m_ref - theta_m)  # eqs. (22)-(23)
        u2 = _sos_step(sos, sos_state, SOS_C2, theta_m)
        V_m = u1 - u2 + gamma_coup * ctrl_f[C_DECOUPLING]  # eq. (12)
        V_m = _clip(V_m, ctrl_f[C_VM_MAX])
        if _should_switch(ctrl_f, ctrl_i, state_i, window, V_m, state_f[F_REF] - theta_m, valid):
            _enter(state_i, BRAKE)
            V_m = 0.0
            brake = True
    elif stage == STAGE2:
        if valid:
            total = 0.0
            for i in range(ctrl_i[K_NF]):
                total += _sos_step(sos, sos_state, SOS_FILTERS + i, v_tip)
            V_p = -ctrl_f[C_KP] * total  # eq. (27)
        if _vibration_gone(ctrl_f, ctrl_i, state_i, v_tip, valid):
            _enter(state_i, DONE)
            V_p = 0.0
    state_i[S_SAMPLES] += 1
    return V_m, _clip(V_p, ctrl_f[C_VP_MAX]), brake, state_i[S_STAGE]


# ----------------------------------------------------------------------------- plant


@njit(**INLINE)
def _propagate(phis_t, gams, regime_set, level, x, V_m, V_p, gamma_f, out):
    """``out = Phi_level @ x + Gamma_level @ [V_m, V_p, gamma_f]``, rows summed left to right.

    ``phis_t[regime_set, level]`` is ``Phi^T``: column ``j`` of ``Phi`` is contiguous,
    so ``out += Phi[:, j] x_j`` for ``j = 0..n-1`` runs over all rows at once.
    """
    n = x.shape[0]
    x0 = x[0]
    for i in range(n):
        out[i] = phis_t[regime_set, level, 0, i] * x0
    for j in range(1, n):
        xj = x[j]
        for i in range(n):
            out[i] += phis_t[regime_set, level, j, i] * xj
    for i in range(n):
        g = gams[regime_set, level, i, 0] * V_m + gams[regime_set, level, i, 1] * V_p
        out[i] = out[i] + (g + gams[regime_set, level, i, 2] * gamma_f)


@njit(**INLINE)
def _copy(src, dst):
    for i in range(src.shape[0]):
        dst[i] = src[i]


@njit(**INLINE)
def _drive_torque(plant_f, coupling, x, V_m, V_p):
    """``HybridStepper.drive_torque``: ``n K_m V_m - Gamma_hub`` [N m]."""
    acc = coupling[0] * x[2]
    for i in range(1, coupling.shape[0]):
        acc += coupling[i] * x[2 + 2 * i]
    return plant_f[P_NKM] * V_m - (acc + plant_f[P_HUB_PEA] * V_p)


@njit(**INLINE)
def _leave_rest(plant_f, coupling, x, V_m, V_p):
    torque = _drive_torque(plant_f, coupling, x, V_m, V_p)
    if abs(torque) > plant_f[P_FS]:
        return 1 if torque > 0 else -1
    return STUCK


@njit(**INLINE)
def _advance_with_events(phis_t, gams, plant_f, coupling, x, x_try, regime, V_m, V_p):
    """``HybridStepper._advance_with_events``: regime changes bracketed on the dyadic grid."""
    levels = phis_t.shape[1] - 1
    full = 1 << levels
    fc = plant_f[P_FC]
    fs = plant_f[P_FS]
    j = 0
    cap = full
    while j < full:
        low = j & -j
        size = min(cap, low if low != 0 else full)
        level = levels
        s = size
        while s > 1:
            s >>= 1
            level -= 1
        _propagate(phis_t, gams, LOCKED if regime == STUCK else SLIP, level, x, V_m, V_p, regime * fc, x_try)
        if regime == STUCK:
            event = abs(_drive_torque(plant_f, coupling, x_try, V_m, V_p)) > fs
        else:
            event = x_try[1] * regime <= 0.0
        if not event:
            _copy(x_try, x)
            j += size
            continue
        if size > 1:
            cap = size // 2
            continue
        _copy(x_try, x)
        j += 1
        cap = full
        if regime == STUCK:
            regime = 1 if _drive_torque(plant_f, coupling, x, V_m, V_p) > 0 else -1
        else:
            x[1] = 0.0
            regime = _leave_rest(plant_f, coupling, x, V_m, V_p)
    return regime


@njit(**INLINE)
def advance(phis_t, gams, plant_f, coupling, frictionless, x, x_try, regime, V_m, V_p, braked):
    """``HybridStepper.advance`` in place on ``x``; returns the new regime."""
    vm_max = plant_f[P_VM_MAX]
    vp_max = plant_f[P_VP_MAX]
    if -vm_max > V_m:  # min(max(V, -limit), limit) as Python evaluates it
        V_m = -vm_max
    if vm_max < V_m:
        V_m = vm_max
    if -vp_max > V_p:
        V_p = -vp_max
    if vp_max < V_p:
        V_p = vp_max
    if braked:
        x[1] = 0.0
        _propagate(phis_t, gams, LOCKED, 0, x, V_m, V_p, 0.0, x_try)
        _copy(x_try, x)
        return STUCK
    if frictionless:
        new_regime = 1 if x[1] >= 0 else -1
        _propagate(phis_t, gams, SLIP, 0, x, V_m, V_p, 0.0, x_try)
        _copy(x_try, x)
        return new_regime
    if regime == STUCK or x[1] == 0.0:
        regime = _leave_rest(plant_f, coupling, x, V_m, V_p)
        if regime == STUCK and x[1] != 0.0:
            x[1] = 0.0
    return _advance_with_events(phis_t, gams, plant_f, coupling, x, x_try, regime, V_m, V_p)


@njit(cache=True, nogil=True, inline="always")
def dyadic_propagators(a, b, dt, phis_t, gams):
    """ZOH propagators over ``dt / 2^k`` into ``phis_t[k]`` (``Phi_k^T``) and ``gams[k]`` (n, m), k = 0..levels.

    ``flexlink.sim.propagators.dyadic_propagators`` in loops: ``E(h) = exp(M h) - I`` of
    the augmented ``M = [[A, B], [0, 0]]`` (only its top n rows are non-zero), a Taylor
    series where ``|M h|_1 <= 1/2``, then ``E(2h) = 2 E(h) + E(h)^2`` level by level, so
    ``Phi = I + E[:, :n]``, ``Gamma = E[:, n:]`` (the same to rounding, not bit for bit).
    """
    levels = phis_t.shape[0] - 1
    n = a.shape[0]
    width = n + b.shape[1]
    h = dt / 2.0**levels
    m_top = np.zeros((n, width))
    m_top[:, :n] = a
    m_top[:, n:] = b
    norm = 0.0
    for j in range(width):
        col = 0.0
        for i in range(n):
            col += abs(m_top[i, j])
        norm = max(norm, col)
    extra = 0
    while norm * h > 0.5:
        h *= 0.5
        extra += 1
    m_top *= h
    e = m_top.copy()
    term = m_top.copy()
    nxt = np.empty((n, width))
    for order in range(2, 40):
        biggest_term = 0.0
        biggest_e = 0.0
        for i in range(n):
            for j in range(width):
                acc = 0.0
                for p in range(n):
                    acc += term[i, p] * m_top[p, j]
                nxt[i, j] = acc / order
        term[:, :] = nxt
        for i in range(n):
            for j in range(width):
                e[i, j] += term[i, j]
                biggest_term = max(biggest_term, abs(term[i, j]))
                biggest_e = max(biggest_e, abs(e[i, j]))
        if biggest_term <= 1e-18 * biggest_e:
            break
    for step in range(extra + levels + 1):
        if step >= extra:
            k = levels - (step - extra)
            for i in range(n):
                for j in range(n):
                    phis_t[k, j, i] = e[i, j] + (1.0 if i == j else 0.0)
                for j in range(n, width):
                    gams[k, i, j - n] = e[i, j]
            if k == 0:
                break
        for i in range(n):
            for j in range(width):
                acc = 0.0
                for p in range(n):
                    acc += e[i, p] * e[p, j]
                nxt[i, j] = 2.0 * e[i, j] + acc
        e[:, :] = nxt


# ----------------------------------------------------------------------------- loop


@njit(**INLINE)
def _nan_max(current, value):
    """Running ``np.max``: NaN wins."""
    if current != current:
        return current
    if value != value or value > current:
        return value
    return current


def work_buffers(n_states: int, delay: int) -> tuple[np.ndarray, ...]:
    """Scratch arrays of ``run_case``: ``(x_try, outputs, pending V_m, V_p, brake)`` (in Python)."""
    queue = max(delay, 1)
    return (np.zeros(n_states), np.zeros(4), np.zeros(queue), np.zeros(queue), np.ones(queue, dtype=np.bool_))


@njit(cache=True, nogil=True, inline="always")
def _work_buffers(n_states, delay):
    """``work_buffers`` inside the batch kernel (same types)."""
    queue = max(delay, 1)
    return (np.zeros(n_states), np.zeros(4), np.zeros(queue), np.zeros(queue), np.ones(queue, dtype=np.bool_))


@njit(**HOT)
def run_case(plant, ctrl, state, schedule, sensor, x, n_samples, delay, metric_q, record, out, buffers):
    """One run of ``simulate``; ``x`` and the ``state`` arrays are updated in place.

    ``plant = (phis_t, gams, c_out, d_vp, coupling, plant_f)`` (propagators ``[SLIP, LOCKED]``
    by dyadic level, ``Phi`` transposed), ``ctrl = (sos, ctrl_f, ctrl_i)``, ``state = (sos_state, window,
    state_f, state_i)``, ``schedule = (sp_t, sp_v)`` sorted set-points, ``out =
    (series_f, series_i, metrics)``: with ``record`` the signals go to ``series_f[R_*, k]``
    and ``series_i[R_*, k]``; the ``run_metrics`` fields always go to ``metrics[M_*]``.
    ``buffers`` from ``work_buffers(n, delay)``. ``sensor = (sensor_f, noise)``: with
    ``sensor_f[SN_ON] == 0`` the ideal sensors (``IdealSensors``, field of view
    ``plant_f[P_WINDOW]``), else ``TruthSensors.measure`` with its draws ``noise[k]``
    (``flexlink.model.sensors.noise_sequence``).
    """
    phis_t, gams, c_out, d_vp, coupling, plant_f = plant
    sensor_f, noise = sensor
    truth_sensors = sensor_f[SN_ON] != 0.0
    sos, ctrl_f, ctrl_i = ctrl
    sos_state, window, state_f, state_i = state
    sp_t, sp_v = schedule
    series_f, series_i, metrics = out
    n = x.shape[0]
    ts = ctrl_f[C_TS]
    window_rad = plant_f[P_WINDOW]
    frictionless = plant_f[P_FC] == 0.0 and plant_f[P_FS] == 0.0
    x_try, outputs, pending_vm, pending_vp, pending_brake = buffers
    for i in range(pending_vm.shape[0]):  # the rig sees zero voltages and the brake until the first command
        pending_vm[i] = 0.0
        pending_vp[i] = 0.0
        pending_brake[i] = True
    n_sp = sp_t.shape[0]

    # metrics of the last move: its target is the set-point in force at the last sample
    t_last = (n_samples - 1) * ts
    target = sp_v[0]
    for i in range(n_sp):
        if sp_t[i] <= t_last + SETPOINT_SLACK_S:
            target = sp_v[i]
    move_start = metric_q[Q_MOVE_START]
    tol = metric_q[Q_TOL]
    tail_start = t_last - metric_q[Q_WINDOW]
    first_brake = -1
    last_outside = -1
    residual = -1.0
    peak_vm = -1.0
    peak_vp = -1.0
    theta_t = 0.0

    regime = STUCK
    next_sp = 0
    aim = sp_v[0]
    vp_applied = 0.0
    for k in range(n_samples):
        t = k * ts
        while next_sp < n_sp and sp_t[next_sp] <= t + SETPOINT_SLACK_S:
            aim = sp_v[next_sp]
            set_reference(ctrl_f, state_f, state_i, aim)
            next_sp += 1
        # outputs C x + D[:, 1] V_p (theta_m, Gamma_coup, theta_t, v_tip)
        x0 = x[0]
        acc0 = c_out[0, 0] * x0
        acc1 = c_out[1, 0] * x0
        acc2 = c_out[2, 0] * x0
        acc3 = c_out[3, 0] * x0
        for j in range(1, n):
            xj = x[j]
            acc0 += c_out[0, j] * xj
            acc1 += c_out[1, j] * xj
            acc2 += c_out[2, j] * xj
            acc3 += c_out[3, j] * xj
        outputs[0], outputs[1], outputs[2], outputs[3] = acc0, acc1, acc2, acc3
        theta_m = outputs[0] + d_vp[0] * vp_applied
        gamma_coup = outputs[1] + d_vp[1] * vp_applied
        theta_t = outputs[2] + d_vp[2] * vp_applied
        v_tip = outputs[3] + d_vp[3] * vp_applied
        if truth_sensors:  # TruthSensors.measure
            theta_m_read = theta_m
            if sensor_f[SN_ENC_STEP] > 0.0:
                theta_m_read = np.rint(theta_m / sensor_f[SN_ENC_STEP]) * sensor_f[SN_ENC_STEP]
            gamma_read = gamma_coup + sensor_f[SN_OFFSET] + sensor_f[SN_STRAIN_NOISE] * noise[k, 0]
            valid = sensor_f[SN_WINDOW] == 0.0 or abs(theta_t - aim) <= sensor_f[SN_WINDOW]
            v_tip_read = 0.0
            if valid:
                v_tip_read = v_tip + sensor_f[SN_VIB_NOISE] * noise[k, 1]
                if sensor_f[SN_VIB_RANGE] > 0.0:
                    v_tip_read = min(max(v_tip_read, -sensor_f[SN_VIB_RANGE]), sensor_f[SN_VIB_RANGE])
        else:  # IdealSensors
            theta_m_read = theta_m
            gamma_read = gamma_coup
            valid = abs(theta_t - aim) <= window_rad
            v_tip_read = v_tip if valid else 0.0
        V_m, V_p, brake, stage = controller_step(
            sos,
            ctrl_f,
            ctrl_i,
            sos_state,
            window,
            state_f,
            state_i,
            theta_m_read,
            gamma_read,
            v_tip_read,
            valid,
        )
        if record:
            series_f[R_THETA_M, k] = theta_m
            series_f[R_THETA_T, k] = theta_t
            series_f[R_GAMMA, k] = gamma_coup
            series_f[R_V_TIP, k] = v_tip
            series_f[R_V_M, k] = V_m
            series_f[R_V_P, k] = V_p
            series_f[R_REF, k] = aim
            series_i[R_VALID, k] = 1 if valid else 0
            series_i[R_BRAKE, k] = 1 if brake else 0
            series_i[R_STAGE, k] = stage
        if stage == BRAKE and first_brake < 0:
            first_brake = k
        if t >= move_start and abs(theta_t - target) > tol:
            last_outside = k
        if t >= tail_start:
            residual = _nan_max(residual, abs(v_tip))
        peak_vm = _nan_max(peak_vm, abs(V_m))
        peak_vp = _nan_max(peak_vp, abs(V_p))
        # command delay line, then the rig over [t_k, t_k+1)
        if delay == 0:
            vm_applied, vp_applied, brake_applied = V_m, V_p, brake
        else:
            slot = k % delay
            vm_applied, vp_applied, brake_applied = pending_vm[slot], pending_vp[slot], pending_brake[slot]
            pending_vm[slot], pending_vp[slot], pending_brake[slot] = V_m, V_p, brake
        regime = advance(
            phis_t,
            gams,
            plant_f,
            coupling,
            frictionless,
            x,
            x_try,
            regime,
            vm_applied,
            vp_applied,
            brake_applied,
        )
        # what the amplifier delivers (simulate: the strain reading sees the clipped V_p)
        if -plant_f[P_VP_MAX] > vp_applied:
            vp_applied = -plant_f[P_VP_MAX]
        if plant_f[P_VP_MAX] < vp_applied:
            vp_applied = plant_f[P_VP_MAX]

    metrics[M_SWITCH] = first_brake * ts if first_brake >= 0 else np.nan
    if last_outside < 0:
        metrics[M_SETTLING] = 0.0
    elif last_outside == n_samples - 1:
        metrics[M_SETTLING] = np.nan
    else:
        metrics[M_SETTLING] = (last_outside + 1) * ts - move_start
    metrics[M_RESIDUAL] = residual
    metrics[M_FINAL_ERROR] = theta_t - target
    metrics[M_PEAK_VM] = peak_vm
    metrics[M_PEAK_VP] = peak_vp


# ----------------------------------------------------------------------------- batches


@njit(cache=True, nogil=True, inline="always")
def plant_matrices(model, modal, plant_f, m, locked, a, b):
    """``FlexibleLinkPlant.matrices(locked)`` into zeroed ``a`` (n, n) and ``b`` (n, 3), operation for operation."""
    n = 2 + 2 * m
    j0 = model[MP_J0]
    r = np.zeros(n)
    s = np.zeros(3)
    if not locked:
        r[1] = -model[MP_VISCOUS]
        for i in range(m):
            r[2 + 2 * i] = -modal[L_COUPLING, i] / j0
        s[0] = model[MP_DRIVE_GAIN]
        s[1] = -plant_f[P_HUB_PEA] / j0
        s[2] = -1.0 / j0
        a[0, 1] = 1.0
        for j in range(n):
            a[1, j] = r[j]
        for j in range(3):
            b[1, j] = s[j]
    for i in range(m):
        q = 2 + 2 * i
        dq = q + 1
        w = modal[L_OMEGA, i]
        g = modal[L_GAMMA, i]
        a[q, dq] = 1.0
        a[dq, q] -= w * w
        a[dq, dq] -= 2.0 * modal[L_ZETA, i] * w
        for j in range(n):
            a[dq, j] -= g * r[j]
        for j in range(3):
            b[dq, j] -= g * s[j]
        b[dq, 1] += modal[L_PEA, i]


@njit(cache=True, nogil=True, inline="always")
def output_matrices(model, modal, plant_f, m, c_out, d_vp):
    """``FlexibleLinkPlant.output_matrices``: ``c_out`` (4, n) zeroed, ``d_vp`` the V_p column of D."""
    c_out[0, 0] = 1.0
    c_out[2, 0] = 1.0
    for i in range(m):
        c_out[1, 2 + 2 * i] = modal[L_COUPLING, i]
        c_out[2, 2 + 2 * i] = modal[L_PHI_TIP, i] / model[MP_LENGTH]
        c_out[3, 3 + 2 * i] = modal[L_PHI_TIP, i]
    d_vp[0] = 0.0
    d_vp[1] = plant_f[P_HUB_PEA] + model[MP_STRAIN_PEA]
    d_vp[2] = 0.0
    d_vp[3] = 0.0


@njit(cache=True, nogil=True, inline="always")
def _batch_case(case, row, batch, levels, metric_q, record, out):
    """Case ``case`` of a padded batch (``flexlink.sim.flatten.FlatBatch``) into row ``row`` of ``out``."""
    plants, controllers, references, sensors, cases = batch
    n_modes, models, modals, plant_fs = plants
    sos_all, ctrl_fs, ctrl_is, sos_states, windows, state_fs, state_is = controllers
    sp_ts, sp_vs, n_sps = references
    sensor_fs, noises = sensors
    plant_idx, ctrl_idx, ref_idx, sensor_idx, delays, n_samples = cases
    series_f, series_i, metrics = out
    p = plant_idx[case]
    c = ctrl_idx[case]
    r = ref_idx[case]
    m = n_modes[p]
    n = 2 + 2 * m
    phis_t = np.empty((2, levels + 1, n, n))
    gams = np.empty((2, levels + 1, n, 3))
    modal = modals[p, :, :m].copy()
    for regime_set in (SLIP, LOCKED):
        a = np.zeros((n, n))
        b = np.zeros((n, 3))
        plant_matrices(models[p], modal, plant_fs[p], m, regime_set == LOCKED, a, b)
        dyadic_propagators(a, b, ctrl_fs[c, C_TS], phis_t[regime_set], gams[regime_set])
    c_out = np.zeros((4, n))
    d_vp = np.zeros(4)
    output_matrices(models[p], modal, plant_fs[p], m, c_out, d_vp)
    plant = (phis_t, gams, c_out, d_vp, modal[L_COUPLING].copy(), plant_fs[p].copy())
    ctrl = (sos_all[c].copy(), ctrl_fs[c].copy(), ctrl_is[c].copy())
    state = (sos_states[c].copy(), windows[c].copy(), state_fs[c].copy(), state_is[c].copy())
    schedule = (sp_ts[r, : n_sps[r]].copy(), sp_vs[r, : n_sps[r]].copy())
    row_out = (series_f[row] if record else series_f[0], series_i[row] if record else series_i[0], metrics[row])
    buffers = _work_buffers(n, delays[case])
    q = sensor_idx[case]
    sensor = (sensor_fs[q], noises[q])
    x = np.zeros(n)
    run_case(plant, ctrl, state, schedule, sensor, x, n_samples[case], delays[case], metric_q, record, row_out, buffers)


@njit(cache=True, nogil=True)
def run_cases(lo, hi, offset, batch, levels, metric_q, record, out):
    """Cases ``lo..hi-1`` one after the other into rows ``case - offset`` (threads run disjoint ranges)."""
    for case in range(lo, hi):
        _batch_case(case, case - offset, batch, levels, metric_q, record, out)
