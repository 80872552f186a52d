"""The paper's controller, eqs. (22)-(27), N = 10 and mu = 0.01."""

from __future__ import annotations

from dataclasses import replace

from flexlink.control.controller import TwoStageController
from flexlink.control.parameters import (
    ControllerParameters,
    OuterLoopParameters,
    PiezoParameters,
    ServoParameters,
    SwitchingParameters,
)
from flexlink.model.plant import MotorParameters

PAPER_SERVO = ServoParameters(a2=2.06, a1=2801.7, a0=950000.0, g=1371.8, b1=12218.0, b0=210000.0)
PAPER_OUTER = OuterLoopParameters(Kc=0.84, lam=4.76)
PAPER_PIEZO = PiezoParameters(
    filters=(
        ((-4.659, 0.0), (1.0, 4.659, 37.99)),
        ((29.37, 0.0), (1.0, 29.37, 1510.0)),
        ((-82.28, 0.0), (1.0, 82.28, 11850.0)),
        ((161.9, 0.0), (1.0, 161.9, 45840.0)),
    ),
    kp=153.0,
)


def paper_controller_parameters(
    motor: MotorParameters | None = None, sample_time_s: float = 1e-3, switching: SwitchingParameters | None = None
) -> ControllerParameters:
    """Eqs. (22)-(27) with the decoupling gain ``1/(n K_m)`` of ``motor`` (eq. 12)."""
    motor = motor or MotorParameters()
    params = ControllerParameters(
        servo=PAPER_SERVO,
        outer=PAPER_OUTER,
        piezo=PAPER_PIEZO,
        decoupling_V_per_N_m=1.0 / motor.nKm_N_m_per_V,
        sample_time_s=sample_time_s,
        V_m_max=motor.V_m_max,
    )
    return replace(params, switching=switching) if switching is not None else params


def paper_controller(
    motor: MotorParameters | None = None, sample_time_s: float = 1e-3, switching: SwitchingParameters | None = None
) -> TwoStageController:
    """The controller of eqs. (22)-(27) at ``sample_time_s`` (default 1 ms)."""
    return TwoStageController(paper_controller_parameters(motor, sample_time_s, switching))
