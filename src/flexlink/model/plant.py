"""The continuous-time rig: DC motor with stick-slip friction and brake, plus a modal link.

State ``x = [theta_m, omega_m, q_1, q_1', ..., q_n, q_n']`` (rad, rad/s, modal
coordinates). Inputs ``V_m`` (motor drive voltage) and ``V_p`` (PEA voltage).

Motor, eq. (1)::

    J0 theta_m'' = n K_m V_m - nu theta_m' - Gamma_f - Gamma_coup

Link, eq. (3) projected on the modes of the pseudo-clamped beam (docs/paper-notes.md)::

    q_i'' + 2 z_i w_i q_i' + w_i^2 q_i = -gamma_i theta_m'' + beta_i V_p

Outputs::

    Gamma_hub  = sum c_i q_i + h V_p      (h: the PEA moment's torque on the hub)
    Gamma_coup = Gamma_hub + d V_p        (strain-gauge reading; d: PEA distortion of it)
    theta_t    = theta_m + sum phi_i(L) q_i / L      eq. (8)
    v_tip      = sum phi_i(L) q_i'                    eq. (9)

With ``theta_m`` as input the coupling torque is ``sum -c_i gamma_i s^2/den_i theta_m``
(eq. 24, ``k_i = -c_i gamma_i``); with the motor braked the tip speed is
``sum phi_i(L) beta_i s/den_i V_p`` (eq. 26, ``n_i = phi_i(L) beta_i``).

Coulomb friction is true stick-slip: while ``omega_m = 0`` the motor stays stuck as
long as the drive torque ``n K_m V_m - Gamma_coup`` is within the static level.
While braked, ``theta_m' = 0`` whatever the torque.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import control as ct
import numpy as np

from flexlink.validation import finite, non_negative, positive

OUTPUT_NAMES = ("theta_m", "gamma_coup", "theta_t", "v_tip")
INPUT_NAMES = ("V_m", "V_p")


def _positive(name: str, value: float, unit: str) -> float:
    return positive(f"plant.{name}", value, unit)


def _non_negative(name: str, value: float, unit: str) -> float:
    return non_negative(f"plant.{name}", value, unit)


def _vector(name: str, values: object, n: int) -> np.ndarray:
    arr = np.array(values, dtype=float).reshape(-1)
    if arr.shape != (n,):
        raise ValueError(f"plant.{name} must have one entry per mode ({n}), got {arr.shape[0]}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"plant.{name} must be finite, got {arr.tolist()}")
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True)
class MotorParameters:
    """Motor and drive, eq. (1). ``drive_gain = n K_m / J0``, ``viscous = nu / J0``."""

    drive_gain_rad_s2_per_V: float = 39.26
    viscous_per_s: float = 4.24
    J0_kg_m2: float = 0.1
    coulomb_friction_N_m: float = 0.02
    static_friction_N_m: float | None = None
    V_m_max: float = 10.0

    def __post_init__(self) -> None:
        _positive("motor.drive_gain_rad_s2_per_V", self.drive_gain_rad_s2_per_V, "rad/s^2 per V")
        _non_negative("motor.viscous_per_s", self.viscous_per_s, "1/s")
        _positive("motor.J0_kg_m2", self.J0_kg_m2, "kg m^2")
        _non_negative("motor.coulomb_friction_N_m", self.coulomb_friction_N_m, "N m")
        _positive("motor.V_m_max", self.V_m_max, "V")
        if self.static_friction_N_m is not None:
            static = _non_negative("motor.static_friction_N_m", self.static_friction_N_m, "N m")
            if static < self.coulomb_friction_N_m:
                raise ValueError(
                    "plant.motor.static_friction_N_m must be >= coulomb_friction_N_m "
                    f"({self.coulomb_friction_N_m}), got {static}"
                )

    @property
    def nKm_N_m_per_V(self) -> float:
        """Torque constant times gear ratio, ``n K_m`` [N m / V]."""
        return self.drive_gain_rad_s2_per_V * self.J0_kg_m2

    @property
    def breakaway_N_m(self) -> float:
        """Static friction level that a stuck motor must exceed to move [N m]."""
        if self.static_friction_N_m is None:
            return self.coulomb_friction_N_m
        return self.static_friction_N_m


@dataclass(frozen=True)
class ModalLink:
    """Modal model of the link, one state pair per mode (see the module docstring)."""

    omega_rad_s: np.ndarray
    zeta: np.ndarray
    gamma: np.ndarray
    coupling_N_m: np.ndarray
    pea_gain_per_V: np.ndarray
    phi_tip_m: np.ndarray
    length_m: float
    strain_pea_N_m_per_V: float = 0.0
    hub_pea_N_m_per_V: float = 0.0

    def __post_init__(self) -> None:
        n = np.asarray(self.omega_rad_s).reshape(-1).shape[0]
        if n < 1:
            raise ValueError("plant.link needs at least one mode")
        for name in ("omega_rad_s", "zeta", "gamma", "coupling_N_m", "pea_gain_per_V", "phi_tip_m"):
            object.__setattr__(self, name, _vector(f"link.{name}", getattr(self, name), n))
        if np.any(self.omega_rad_s <= 0):
            raise ValueError(f"plant.link.omega_rad_s must be positive, got {self.omega_rad_s.tolist()}")
        if np.any(self.zeta < 0):
            raise ValueError(f"plant.link.zeta must be non-negative, got {self.zeta.tolist()}")
        _positive("link.length_m", self.length_m, "m")
        for name in ("strain_pea_N_m_per_V", "hub_pea_N_m_per_V"):
            finite(f"plant.link.{name}", getattr(self, name), "N m/V")

    @property
    def n_modes(self) -> int:
        return int(self.omega_rad_s.shape[0])


@dataclass(frozen=True)
class FlexibleLinkPlant:
    """The rig: motor, link, brake, voltage limits and vibrometer window."""

    motor: MotorParameters
    link: ModalLink
    V_p_max: float = 100.0
    vibrometer_window_rad: float = 0.01
    name: str = "plant"
    notes: dict[str, float] = field(default_factory=dict, compare=False)

    def __post_init__(self) -> None:
        _positive("V_p_max", self.V_p_max, "V")
        _positive("vibrometer_window_rad", self.vibrometer_window_rad, "rad")

    @property
    def n_states(self) -> int:
        return 2 + 2 * self.link.n_modes

    def matrices(self, locked: bool) -> tuple[np.ndarray, np.ndarray]:
        """Continuous ``(A, B)`` with inputs ``[V_m, V_p, Gamma_f]``.

        ``locked=True`` is the stuck or braked motor (``theta_m'' = 0``); ``Gamma_f`` is
        the signed friction torque applied while slipping.
        """
        mot, lnk = self.motor, self.link
        n = lnk.n_modes
        a = np.zeros((self.n_states, self.n_states))
        b = np.zeros((self.n_states, 3))
        # motor acceleration alpha = r . x + s . u
        r = np.zeros(self.n_states)
        s = np.zeros(3)
        if not locked:
            r[1] = -mot.viscous_per_s
            r[2::2] = -lnk.coupling_N_m / mot.J0_kg_m2
            s[0] = mot.drive_gain_rad_s2_per_V
            s[1] = -lnk.hub_pea_N_m_per_V / mot.J0_kg_m2
            s[2] = -1.0 / mot.J0_kg_m2
            a[0, 1] = 1.0
            a[1, :] = r
            b[1, :] = s
        for i in range(n):
            q, dq = 2 + 2 * i, 3 + 2 * i
            a[q, dq] = 1.0
            a[dq, q] -= lnk.omega_rad_s[i] ** 2
            a[dq, dq] -= 2.0 * lnk.zeta[i] * lnk.omega_rad_s[i]
            a[dq, :] -= lnk.gamma[i] * r
            b[dq, :] -= lnk.gamma[i] * s
            b[dq, 1] += lnk.pea_gain_per_V[i]
        return a, b

    def output_matrices(self) -> tuple[np.ndarray, np.ndarray]:
        """``(C, D)`` for outputs ``[theta_m, Gamma_coup, theta_t, v_tip]``, inputs ``[V_m, V_p]``."""
        lnk = self.link
        c = np.zeros((4, self.n_states))
        d = np.zeros((4, 2))
        c[0, 0] = 1.0
        c[1, 2::2] = lnk.coupling_N_m
        d[1, 1] = float(lnk.hub_pea_N_m_per_V + lnk.strain_pea_N_m_per_V)
        c[2, 0] = 1.0
        c[2, 2::2] = lnk.phi_tip_m / lnk.length_m
        c[3, 3::2] = lnk.phi_tip_m
        return c, d

    def linear_ss(self, locked: bool = False) -> ct.StateSpace:
        """Linear plant without friction as a python-control system (inputs V_m, V_p)."""
        a, b = self.matrices(locked)
        c, d = self.output_matrices()
        states = ["theta_m", "omega_m"] + [f"{v}{i + 1}" for i in range(self.link.n_modes) for v in ("q", "dq")]
        return ct.ss(a, b[:, :2], c, d, inputs=list(INPUT_NAMES), outputs=list(OUTPUT_NAMES), states=states)
