"""The rig model from physical parameters: Euler-Bernoulli link (eqs. 3-9) on a DC motor (eq. 1).

``physical_platform(params)`` builds the same ``FlexibleLinkPlant`` as ``paper_platform()``
but from what a user can measure or look up: beam ``rho``, ``EI``, ``L``, tip payload,
hub inertia ``J0``, viscous coefficient ``nu``, torque constant ``n K_m``, friction, the
PEA patch ``[x1, x2]`` with its moment constant ``k_p`` (``M_p = k_p V_p``), modal
damping and the number of modes. Per mode (``flexlink.model.beam``)::

    q_i'' + 2 z_i w_i q_i' + w_i^2 q_i = -gamma_i theta_m'' + b_i V_p,
    b_i = f^n_i k_p (phi_i'(x2) - phi_i'(x1)),     c_i = -f^k_i EI phi_i''(0)     (eq. 2)

so that ``k_i = -c_i gamma_i = f^k_i w_i^2 gamma_i^2`` (eq. 24) and
``n_i = phi_i(L) b_i`` (eq. 26). ``f^k_i``, ``f^n_i`` are per-mode correction factors
(1 for pure beam physics; ``flexlink.model.calibrate`` sets them where the identified
residues differ from the beam's, e.g. the paper's ``k_1``).

PEA distortion of the strain reading. The gauge at the root reads the curvature,
``Gamma_meas = -EI w''(0)``, but under the patch the curvature carries the piezo
moment: the torque on the hub is ``Gamma_hub = -EI w''(0) + M_p(0)``. In statics
(``V_p`` constant, hub held) the hub torque is 0 while the gauge reads ``-k_p V_p``.
With ``n`` modes, ``Gamma_hub = sum c_i q_i + h V_p`` with ``h = sum_i gamma_i b_i``
(angular momentum balance of the truncated model), and the reading is
``Gamma_meas = Gamma_hub + D V_p`` with the distortion ``D = -k_p`` when the patch
covers the gauge (``x1 = 0``) and ``D = 0`` otherwise (``strain_pea_N_m_per_V``
overrides it; 0 switches it off). The plant carries ``h`` as
``ModalLink.hub_pea_N_m_per_V`` (it drives the free motor when both actuators run at
once) and ``D`` as ``ModalLink.strain_pea_N_m_per_V``.

Residual inertia (static correction). Truncated to ``n`` modes, the link adds
``sum gamma_i^2`` to the hub's inertia instead of the link's ``I_beam = rho L^3 / 3 + m L^2
+ J_tip``: the modes beyond ``n`` follow the hub quasi-statically, and their reaction torque
``J_r theta_m''`` with ``J_r = I_beam - sum gamma_i^2`` goes missing. ``physical_platform``
adds ``J_r`` to the motor's inertia (``plant.motor.J0_kg_m2 = J0 + J_r``, drive gain
``n K_m / (J0 + J_r)``, ``plant.notes["residual_inertia_kg_m2"]``), so the total is ``J0 +
I_beam`` for any number of modes and the free-hub frequencies converge
(``flexlink.model.open_loop.free_hub_frequencies``). ``J_r`` comes from the beam without the
per-mode correction factors. The strain reading stays the truncated modal sum (it agrees
with the hub torque whenever the motor is stuck or braked, ``theta_m'' = 0``).

Beam-only use. The motor (``nu_N_m_s_per_rad``, ``nKm_N_m_per_V``) and the PEA
(``pea_x2_m``, ``pea_moment_N_m_per_V``) may be left out for a pure beam check
(``physical_modes``, free-hub frequencies): no patch means ``b_i = 0`` and no distortion;
``physical_platform`` needs ``n K_m`` and says so when it is missing.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np

from flexlink.model.beam import BeamModes, BeamParameters, beam_modes
from flexlink.model.plant import FlexibleLinkPlant, ModalLink, MotorParameters

DAMPING_RULES = ("hold", "rayleigh")


def _number(name: str, value: object, *, minimum: float | None = 0.0, strict: bool = True, unit: str = "") -> float:
    """A finite float; ``minimum`` with ``strict`` means ``> minimum``, else ``>= minimum``."""
    try:
        x = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        x = math.nan
    bad = not math.isfinite(x) or isinstance(value, bool)
    if minimum is not None and not bad:
        bad = x <= minimum if strict else x < minimum
    if bad:
        if minimum is None:
            kind = "a finite number"
        elif minimum == 0.0:
            kind = "a positive finite number" if strict else "a non-negative finite number"
        else:
            kind = f"a finite number {'>' if strict else '>='} {minimum}"
        raise ValueError(f"PhysicalParameters.{name} must be {kind}{unit}, got {value!r}")
    return x


def _factors(name: str, values: object) -> tuple[float, ...]:
    try:
        arr = np.array(values, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        arr = np.array([math.nan])
    if not np.all(np.isfinite(arr)) or np.any(arr <= 0.0):
        raise ValueError(f"PhysicalParameters.{name} must be a list of positive finite factors, got {values!r}")
    return tuple(float(v) for v in arr)


@dataclass(frozen=True, kw_only=True)
class PhysicalParameters:
    """Physical data of a single-link flexible manipulator (Section II, Fig. 1).

    Beam: ``rho_kg_per_m``, ``EI_N_m2``, ``length_m``, ``tip_mass_kg``,
    ``tip_inertia_kg_m2``. Motor (eq. 1): ``J0_kg_m2``, ``nu_N_m_s_per_rad``,
    ``nKm_N_m_per_V``, ``coulomb_friction_N_m``, ``static_friction_N_m`` (None: equal to
    Coulomb), ``V_m_max`` [V]. PEA: patch ``[pea_x1_m, pea_x2_m]`` and moment constant
    ``pea_moment_N_m_per_V`` (``M_p = k_p V_p``; its sign is the wiring polarity),
    ``V_p_max`` [V]. Modes: ``n_modes``; ``zeta`` per mode (modes beyond the list follow
    ``damping_rule``: ``"hold"`` repeats the last value, ``"rayleigh"`` extrapolates the
    least-squares ``z = a/(2w) + b w/2`` fit); ``coupling_correction`` and
    ``pea_correction`` per-mode factors on ``k_i`` and ``n_i`` (modes beyond the lists: 1).
    ``strain_pea_N_m_per_V``: PEA distortion ``D`` of the strain reading (None: physics,
    see the module docstring; 0: off). ``vibrometer_window_rad``: the laser's field of view.
    """

    rho_kg_per_m: float
    EI_N_m2: float
    length_m: float
    tip_mass_kg: float = 0.0
    tip_inertia_kg_m2: float = 0.0
    J0_kg_m2: float = 0.1
    nu_N_m_s_per_rad: float = 0.0
    nKm_N_m_per_V: float | None = None
    coulomb_friction_N_m: float = 0.0
    static_friction_N_m: float | None = None
    V_m_max: float = 10.0
    pea_x1_m: float = 0.0
    pea_x2_m: float | None = None
    pea_moment_N_m_per_V: float = 0.0
    V_p_max: float = 100.0
    n_modes: int = 4
    zeta: tuple[float, ...] = (0.002,)
    damping_rule: str = "hold"
    coupling_correction: tuple[float, ...] = ()
    pea_correction: tuple[float, ...] = ()
    strain_pea_N_m_per_V: float | None = None
    vibrometer_window_rad: float = 0.01

    def __post_init__(self) -> None:
        positive = {
            "rho_kg_per_m": " (kg/m)",
            "EI_N_m2": " (N m^2)",
            "length_m": " (m)",
            "J0_kg_m2": " (kg m^2)",
            "V_m_max": " (V)",
            "V_p_max": " (V)",
            "vibrometer_window_rad": " (rad)",
        }
        non_negative = {
            "tip_mass_kg": " (kg)",
            "tip_inertia_kg_m2": " (kg m^2)",
            "nu_N_m_s_per_rad": " (N m s/rad)",
            "coulomb_friction_N_m": " (N m)",
            "pea_x1_m": " (m)",
        }
        for name, unit in positive.items():
            object.__setattr__(self, name, _number(name, getattr(self, name), unit=unit))
        for name, unit in non_negative.items():
            object.__setattr__(self, name, _number(name, getattr(self, name), strict=False, unit=unit))
        for name, unit in (("nKm_N_m_per_V", " (N m/V)"), ("pea_x2_m", " (m)")):
            if getattr(self, name) is not None:
                object.__setattr__(self, name, _number(name, getattr(self, name), unit=unit))
        kp = _number("pea_moment_N_m_per_V", self.pea_moment_N_m_per_V, minimum=None, unit=" (N m/V)")
        object.__setattr__(self, "pea_moment_N_m_per_V", kp)
        if self.static_friction_N_m is not None:
            fs = _number("static_friction_N_m", self.static_friction_N_m, strict=False, unit=" (N m)")
            if fs < self.coulomb_friction_N_m:
                raise ValueError(
                    f"PhysicalParameters.static_friction_N_m must be >= coulomb_friction_N_m "
                    f"({self.coulomb_friction_N_m} N m), got {fs}"
                )
            object.__setattr__(self, "static_friction_N_m", fs)
        if self.strain_pea_N_m_per_V is not None:
            d = _number("strain_pea_N_m_per_V", self.strain_pea_N_m_per_V, minimum=None, unit=" (N m/V)")
            object.__setattr__(self, "strain_pea_N_m_per_V", d)
        L = self.length_m
        if self.pea_x2_m is not None and self.pea_x2_m > L:
            raise ValueError(
                f"PhysicalParameters.pea_x2_m = {self.pea_x2_m} m puts the PEA patch outside the link "
                f"(length_m = {L} m): use 0 <= pea_x1_m < pea_x2_m <= length_m"
            )
        if self.pea_x2_m is not None and self.pea_x1_m >= self.pea_x2_m:
            raise ValueError(
                f"PhysicalParameters.pea_x1_m = {self.pea_x1_m} m must be smaller than pea_x2_m = {self.pea_x2_m} m"
            )
        n = self.n_modes
        if isinstance(n, bool) or not isinstance(n, int | np.integer) or n < 1:
            raise ValueError(f"PhysicalParameters.n_modes must be an integer >= 1, got {n!r}")
        object.__setattr__(self, "n_modes", int(n))
        try:
            zeta = np.array(self.zeta, dtype=float).reshape(-1)
        except (TypeError, ValueError):
            zeta = np.array([math.nan])
        if zeta.size < 1 or not np.all(np.isfinite(zeta)) or np.any(zeta < 0.0) or np.any(zeta >= 1.0):
            raise ValueError(
                f"PhysicalParameters.zeta must be a non-empty list of damping ratios in [0, 1), got {self.zeta!r}"
            )
        object.__setattr__(self, "zeta", tuple(float(z) for z in zeta))
        if self.damping_rule not in DAMPING_RULES:
            raise ValueError(
                f"PhysicalParameters.damping_rule must be one of {DAMPING_RULES}, got {self.damping_rule!r}"
            )
        for name in ("coupling_correction", "pea_correction"):
            object.__setattr__(self, name, _factors(name, getattr(self, name)))

    @property
    def tip_mass_ratio(self) -> float:
        """``mu = m / (rho L)``."""
        return self.tip_mass_kg / (self.rho_kg_per_m * self.length_m)

    @property
    def beam_inertia_kg_m2(self) -> float:
        """``I_beam = rho L^3 / 3 + m L^2 + J_tip``: the link's inertia about the hub axis."""
        L = self.length_m
        return self.rho_kg_per_m * L**3 / 3.0 + self.tip_mass_kg * L**2 + self.tip_inertia_kg_m2

    @property
    def has_pea(self) -> bool:
        """Whether a PEA patch is given (``pea_x2_m``)."""
        return self.pea_x2_m is not None

    @property
    def beam(self) -> BeamParameters:
        return BeamParameters(self.rho_kg_per_m, self.EI_N_m2, self.length_m, self.tip_mass_kg, self.tip_inertia_kg_m2)

    def motor(self, residual_inertia_kg_m2: float = 0.0) -> MotorParameters:
        """Motor and drive of eq. (1) in the plant's form (``n K_m / J``, ``nu / J``, ``J = J0 + J_r``).

        ``residual_inertia_kg_m2``: ``J_r`` of the modes left out (module docstring).
        """
        if self.nKm_N_m_per_V is None:
            raise ValueError(
                "PhysicalParameters.nKm_N_m_per_V is needed for the motor (a beam-only parameter set has none): "
                "give the torque constant times gear ratio in N m/V"
            )
        J = self.J0_kg_m2 + _number("residual_inertia_kg_m2", residual_inertia_kg_m2, strict=False)
        return MotorParameters(
            drive_gain_rad_s2_per_V=self.nKm_N_m_per_V / J,
            viscous_per_s=self.nu_N_m_s_per_rad / J,
            J0_kg_m2=J,
            coulomb_friction_N_m=self.coulomb_friction_N_m,
            static_friction_N_m=self.static_friction_N_m,
            V_m_max=self.V_m_max,
        )

    def with_tip_mass_ratio(self, tip_mass_ratio: float) -> PhysicalParameters:
        """The same link carrying the payload ``m = mu rho L``."""
        mu = _number("tip_mass_ratio", tip_mass_ratio, strict=False)
        return self.replace(tip_mass_kg=mu * self.rho_kg_per_m * self.length_m)

    def replace(self, **changes: object) -> PhysicalParameters:
        """A copy with ``changes`` (validated again)."""
        values = {f.name: getattr(self, f.name) for f in fields(self)}
        unknown = set(changes) - set(values)
        if unknown:
            raise ValueError(f"PhysicalParameters has no field(s) {sorted(unknown)}")
        values.update(changes)
        return PhysicalParameters(**values)


def modal_damping(zeta: tuple[float, ...], rule: str, omega_rad_s: np.ndarray) -> np.ndarray:
    """Damping ratio of every mode: the given values, then ``rule`` (see ``PhysicalParameters``)."""
    n = omega_rad_s.size
    given = np.asarray(zeta[:n], dtype=float)
    if given.size == n:
        return given
    if rule == "rayleigh" and given.size >= 2:
        w = omega_rad_s[: given.size]
        (a, b), *_ = np.linalg.lstsq(np.column_stack((0.5 / w, 0.5 * w)), given, rcond=None)
        rest = np.clip(a / (2 * omega_rad_s[given.size :]) + b * omega_rad_s[given.size :] / 2, 0.0, 0.99)
    else:
        rest = np.full(n - given.size, given[-1])
    return np.concatenate((given, rest))


def _per_mode(factors: tuple[float, ...], n: int) -> np.ndarray:
    f = np.ones(n)
    m = min(n, len(factors))
    f[:m] = factors[:m]
    return f


@dataclass(frozen=True)
class PhysicalModes:
    """What ``physical_platform`` derives from the physics, per mode (``k``, ``n`` as in eqs. 24, 26)."""

    modes: BeamModes
    zeta: np.ndarray
    coupling_N_m: np.ndarray
    pea_gain_per_V: np.ndarray
    coupling_residue: np.ndarray
    piezo_residue: np.ndarray
    hub_pea_N_m_per_V: float
    strain_distortion_N_m_per_V: float
    residual_inertia_kg_m2: float


def physical_modes(params: PhysicalParameters) -> PhysicalModes:
    """Modal data of ``params`` (module docstring), corrections applied."""
    modes = beam_modes(params.beam, params.n_modes)
    n = params.n_modes
    c = modes.coupling_gain * _per_mode(params.coupling_correction, n)
    if params.pea_x2_m is None:
        b = np.zeros(n)
    else:
        b = modes.pea_gains(params.pea_x1_m, params.pea_x2_m, params.pea_moment_N_m_per_V)
        b = b * _per_mode(params.pea_correction, n)
    zeta = modal_damping(params.zeta, params.damping_rule, modes.omega_rad_s)
    h = float(np.sum(modes.gamma * b))
    if params.pea_x2_m is None:
        d = 0.0
    elif params.strain_pea_N_m_per_V is None:
        # the patch covers the gauge at the root: it reads the piezo moment (module docstring)
        d = -params.pea_moment_N_m_per_V if params.pea_x1_m == 0.0 else 0.0
    else:
        d = params.strain_pea_N_m_per_V
    # the modes beyond n follow the hub statically: their inertia (module docstring), >= 0 up to rounding
    residual = max(params.beam_inertia_kg_m2 - float(np.sum(modes.gamma**2)), 0.0)
    return PhysicalModes(modes, zeta, c, b, -c * modes.gamma, modes.phi_tip * b, h, d, residual)


def physical_platform(params: PhysicalParameters, name: str = "physical") -> FlexibleLinkPlant:
    """The rig model of ``params`` (same type as ``paper_platform()``)."""
    pm = physical_modes(params)
    link = ModalLink(
        omega_rad_s=pm.modes.omega_rad_s,
        zeta=pm.zeta,
        gamma=pm.modes.gamma,
        coupling_N_m=pm.coupling_N_m,
        pea_gain_per_V=pm.pea_gain_per_V,
        phi_tip_m=pm.modes.phi_tip,
        length_m=params.length_m,
        strain_pea_N_m_per_V=pm.strain_distortion_N_m_per_V,
        hub_pea_N_m_per_V=pm.hub_pea_N_m_per_V,
    )
    return FlexibleLinkPlant(
        motor=params.motor(pm.residual_inertia_kg_m2),
        link=link,
        V_p_max=params.V_p_max,
        vibrometer_window_rad=params.vibrometer_window_rad,
        name=name,
        notes={
            "tip_mass_ratio": params.tip_mass_ratio,
            "hub_pea_N_m_per_V": pm.hub_pea_N_m_per_V,
            "strain_distortion_N_m_per_V": pm.strain_distortion_N_m_per_V,
            "residual_inertia_kg_m2": pm.residual_inertia_kg_m2,
        },
    )
