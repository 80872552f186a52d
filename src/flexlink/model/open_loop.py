"""Open-loop use of the plant: driven by a voltage or torque, by a prescribed hub motion, and tap tests.

Three views of the same ``FlexibleLinkPlant`` (``flexlink.model.plant``), without friction:

* ``open_loop_ss(plant)``: inputs ``V_m`` [V], ``V_p`` [V] and an external hub torque
  ``tau_N_m`` [N m] (a torque step is ``tau_N_m``, or ``V_m = tau / (n K_m)``); outputs
  ``theta_m`` [rad], ``omega_m`` [rad/s], ``gamma_coup`` [N m], ``theta_t`` [rad], ``v_tip``
  [m/s] and the tip deflection ``w_tip_m`` [m] (``sum phi_i(L) q_i``, eq. 8 times ``L``).
  ``locked=True`` is the braked hub.
* ``hub_motion_ss(plant)``: the link alone with the hub's angular acceleration
  ``alpha_m`` [rad/s^2] prescribed (``q_i'' + 2 z_i w_i q_i' + w_i^2 q_i = -gamma_i alpha_m +
  b_i V_p``); a prescribed hub angle ``theta_m(t)`` enters as its second derivative, or in
  the frequency domain as ``G(s) s^2``. Outputs ``gamma_coup``, ``w_tip_m``, ``v_tip``.
* ``free_hub_frequencies``: the undamped natural frequencies with the hub free to turn
  (coupled modes, eq. 1 with the link of eq. 3). A tap test on a link whose motor turns
  freely (unpowered, negligible friction) rings at these, not at the hub-locked
  ``plant.link.omega_rad_s``; a tap with the hub braked or clamped rings at the latter.

With ``n`` modes the motor equation is ``J theta_m'' + sum c_i q_i = tau`` with
``J = plant.motor.J0_kg_m2`` (for a physical plant ``J0 + J_r``, the residual-inertia
correction of ``flexlink.model.physical``) and
``q'' = -W^2 q - gamma theta_m''``, so the free-hub frequencies are the square roots of the
eigenvalues of ``W^2 - gamma c^T / J``.
"""

from __future__ import annotations

import control as ct
import numpy as np

from flexlink.model.physical import PhysicalParameters, physical_modes
from flexlink.model.plant import FlexibleLinkPlant

OPEN_LOOP_INPUTS = ("V_m", "V_p", "tau_N_m")
OPEN_LOOP_OUTPUTS = ("theta_m", "omega_m", "gamma_coup", "theta_t", "v_tip", "w_tip_m")
HUB_MOTION_OUTPUTS = ("gamma_coup", "w_tip_m", "v_tip")


def _state_names(n_modes: int) -> list[str]:
    return [f"{v}{i + 1}" for i in range(n_modes) for v in ("q", "dq")]


def open_loop_ss(plant: FlexibleLinkPlant, locked: bool = False) -> ct.StateSpace:
    """The frictionless plant with inputs ``V_m, V_p, tau_N_m`` and six outputs (module docstring)."""
    a, b = plant.matrices(locked)
    c4, d4 = plant.output_matrices()
    lnk = plant.link
    n = plant.n_states
    c = np.zeros((6, n))
    d = np.zeros((6, 3))
    c[0] = c4[0]
    c[1, 1] = 1.0
    c[2:5] = c4[1:4]
    d[2:5, :2] = d4[1:4]
    c[5, 2::2] = lnk.phi_tip_m
    # the third column of ``matrices`` is the friction torque, which opposes the motion
    b_ol = np.column_stack((b[:, 0], b[:, 1], -b[:, 2]))
    states = ["theta_m", "omega_m", *_state_names(lnk.n_modes)]
    return ct.ss(a, b_ol, c, d, inputs=list(OPEN_LOOP_INPUTS), outputs=list(OPEN_LOOP_OUTPUTS), states=states)


def hub_motion_ss(plant: FlexibleLinkPlant) -> ct.StateSpace:
    """The link driven by a prescribed hub acceleration ``alpha_m`` [rad/s^2] and ``V_p`` (module docstring)."""
    lnk = plant.link
    m = lnk.n_modes
    a = np.zeros((2 * m, 2 * m))
    b = np.zeros((2 * m, 2))
    c = np.zeros((3, 2 * m))
    d = np.zeros((3, 2))
    for i in range(m):
        a[2 * i, 2 * i + 1] = 1.0
        a[2 * i + 1, 2 * i] = -(lnk.omega_rad_s[i] ** 2)
        a[2 * i + 1, 2 * i + 1] = -2.0 * lnk.zeta[i] * lnk.omega_rad_s[i]
        b[2 * i + 1] = (-lnk.gamma[i], lnk.pea_gain_per_V[i])
    c[0, 0::2] = lnk.coupling_N_m
    d[0, 1] = lnk.hub_pea_N_m_per_V + lnk.strain_pea_N_m_per_V
    c[1, 0::2] = lnk.phi_tip_m
    c[2, 1::2] = lnk.phi_tip_m
    return ct.ss(a, b, c, d, inputs=["alpha_m", "V_p"], outputs=list(HUB_MOTION_OUTPUTS), states=_state_names(m))


def coupled_frequencies(
    omega_rad_s: np.ndarray, gamma: np.ndarray, coupling_N_m: np.ndarray, hub_inertia_kg_m2: float
) -> np.ndarray:
    """Free-hub natural frequencies [rad/s], ascending, of the modal link on a hub of inertia ``J``."""
    w = np.asarray(omega_rad_s, dtype=float)
    g = np.asarray(gamma, dtype=float)
    c = np.asarray(coupling_N_m, dtype=float)
    if not hub_inertia_kg_m2 > 0:
        raise ValueError(f"the hub inertia must be positive, got {hub_inertia_kg_m2!r} kg m^2")
    k = np.diag(w**2) - np.outer(g, c) / hub_inertia_kg_m2
    lam = np.linalg.eigvals(k)
    if np.any(np.abs(lam.imag) > 1e-9 * np.max(np.abs(lam))) or np.any(lam.real <= 0):
        raise ValueError(f"the coupled link has no real free-hub frequencies (eigenvalues {lam.tolist()})")
    return np.sort(np.sqrt(lam.real))


def free_hub_frequencies(model: FlexibleLinkPlant | PhysicalParameters) -> np.ndarray:
    """Undamped free-hub frequencies [rad/s] of a plant, or of a (possibly beam-only) parameter set."""
    if isinstance(model, PhysicalParameters):
        pm = physical_modes(model)
        return coupled_frequencies(
            pm.modes.omega_rad_s, pm.modes.gamma, pm.coupling_N_m, model.J0_kg_m2 + pm.residual_inertia_kg_m2
        )
    lnk = model.link
    return coupled_frequencies(lnk.omega_rad_s, lnk.gamma, lnk.coupling_N_m, model.motor.J0_kg_m2)


def hub_locked_frequencies(model: FlexibleLinkPlant | PhysicalParameters) -> np.ndarray:
    """Natural frequencies [rad/s] with the hub braked or clamped (the modes of eqs. 3-7)."""
    if isinstance(model, PhysicalParameters):
        return np.array(physical_modes(model).modes.omega_rad_s)
    return np.array(model.link.omega_rad_s)
