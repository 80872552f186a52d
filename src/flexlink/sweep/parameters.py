"""The sweepable parameters (names with units, types, defaults) and random distributions.

A parameter's full name is ``group.name`` with group ``plant``, ``controller`` or
``scenario``; ``docs/sweeps.md`` lists them all. Defaults are the paper's platform
and controller (``flexlink.model.platform.paper_platform``, eqs. 22-27).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from flexlink.control.parameters import SwitchingParameters

Value = float | int | bool | str | tuple[tuple[float, float], ...]

GROUPS = ("plant", "controller", "scenario")
MAX_MODES = 8  # per-mode parameters exist for modes 1..MAX_MODES (a model may have fewer)
SWITCHING_FIELDS = ("rule", "N", "mu", "position_tol_rad", "hold_s", "done_v_tip_m_s", "stage2_timeout_s")


@dataclass(frozen=True)
class Parameter:
    """One sweepable parameter: type, default and meaning."""

    full_name: str
    kind: type
    default: Value | None
    doc: str
    choices: tuple[str, ...] = ()


def _registry() -> dict[str, Parameter]:
    plant = [
        ("coulomb_friction_N_m", float, 0.02, "Coulomb friction of the motor [N m]", ()),
        ("static_friction_N_m", float, None, "breakaway friction [N m] (default: the Coulomb level)", ()),
        ("J0_kg_m2", float, 0.1, "hub inertia [kg m^2] (n K_m / J0 stays the identified 39.26)", ()),
        ("length_m", float, 1.0, "link length [m] (converts w(L) to the tip angle, eq. 8)", ()),
        ("payload_scale", float, 1.0, "tip payload mass / identified payload (Euler-Bernoulli scaling)", ()),
        ("frequency_scale", float, 1.0, "stiffness scaling of every mode: w_i -> s w_i", ()),
        ("damping_scale", float, 1.0, "scaling of every modal damping ratio", ()),
        ("V_m_max", float, 10.0, "motor drive limit [V]", ()),
        ("V_p_max", float, 100.0, "PEA amplifier limit [V]", ()),
        ("vibrometer_window_rad", float, 0.01, "vibrometer sees the tip within this angle [rad]", ()),
        ("strain_pea_N_m_per_V", float, 0.0, "PEA distortion of the strain reading [N m / V]", ()),
    ]
    for i in range(1, MAX_MODES + 1):
        plant.append((f"frequency_scale_{i}", float, 1.0, f"stiffness scaling of mode {i} (times frequency_scale)", ()))
        plant.append((f"damping_scale_{i}", float, 1.0, f"damping scaling of mode {i} (times damping_scale)", ()))
    sw = SwitchingParameters()  # one source for the defaults of the supervisor
    controller = [
        ("kp", float, 153.0, "stage-2 gain K_p, eq. (27)", ()),
        ("Kc", float, 0.84, "outer-loop gain Kc, eq. (25)", ()),
        ("lambda", float, 4.76, "outer-loop zero lambda [1/s], eq. (25)", ()),
        ("decoupling_V_per_N_m", float, 1 / (39.26 * 0.1), "decoupling gain 1/(n K_m) of eq. (12) [V / N m]", ()),
        ("stage2_enabled", bool, True, "run stage 2 after the brake (false: motor stage only)", ()),
        ("switching.rule", str, sw.rule, "switching rule, eq. (20) alone or guarded", ("paper", "guarded")),
        ("switching.N", int, sw.N, "samples averaged by eq. (20)", ()),
        ("switching.mu", float, sw.mu, "threshold on the mean |V_m| of eq. (20) [V]", ()),
        ("switching.position_tol_rad", float, sw.position_tol_rad, "guarded rule: motor position tolerance [rad]", ()),
        ("switching.hold_s", float, sw.hold_s, "guarded rule: time the condition must hold [s]", ()),
        ("switching.done_v_tip_m_s", float, sw.done_v_tip_m_s, "stage 2 ends below this tip speed [m/s]", ()),
        ("switching.stage2_timeout_s", float, sw.stage2_timeout_s, "stage 2 ends after this time [s]", ()),
    ]
    scenario = [
        ("reference_rad", float, 0.5, "tip set-point [rad], or fixed [[time_s, angle_rad], ...]", ()),
        ("duration_s", float, 4.0, "simulated time [s]", ()),
        ("sample_time_s", float, 1e-3, "controller sample time [s]", ()),
    ]
    out = {}
    for group, rows in (("plant", plant), ("controller", controller), ("scenario", scenario)):
        for name, kind, default, doc, choices in rows:
            out[f"{group}.{name}"] = Parameter(f"{group}.{name}", kind, default, doc, choices)
    return out


PARAMETERS: dict[str, Parameter] = _registry()
ALWAYS_COLUMNS = ("scenario.reference_rad", "scenario.duration_s", "scenario.sample_time_s")


@dataclass(frozen=True)
class Distribution:
    """A random draw: ``uniform(low, high)``, ``loguniform(low, high)``, ``normal(mean, std)``,
    ``lognormal(median, sigma)``, ``integers(low, high)`` (inclusive) or ``choice(values)``."""

    dist: str
    args: tuple[Value, ...]

    def draw(self, rng: np.random.Generator) -> Value:
        a = self.args
        if self.dist == "uniform":
            return float(rng.uniform(a[0], a[1]))
        if self.dist == "loguniform":
            return float(math.exp(rng.uniform(math.log(a[0]), math.log(a[1]))))
        if self.dist == "normal":
            return float(rng.normal(a[0], a[1]))
        if self.dist == "lognormal":
            return float(a[0] * math.exp(rng.normal(0.0, a[1])))
        if self.dist == "integers":
            return int(rng.integers(a[0], a[1], endpoint=True))
        return a[int(rng.integers(len(a)))]  # choice

    def as_json(self) -> dict[str, object]:
        return {"dist": self.dist, "args": list(self.args)}


DIST_ARGS = {
    "uniform": ("low", "high"),
    "loguniform": ("low", "high"),
    "normal": ("mean", "std"),
    "lognormal": ("median", "sigma"),
    "integers": ("low", "high"),
    "choice": ("values",),
}
