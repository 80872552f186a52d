"""The two-stage controller with its safety supervisor as an FMI 2.0 co-simulation FMU.

``export_controller_fmu(params, out_dir)`` writes ``FlexlinkController.fmu``: the C of
``export_c`` (the same ``render``: ``flexlink_controller.c/.h`` and the generated
``flexlink_parameters.h``), the generic FMI wrapper and ``fmu_controller.c`` as sources,
and a binary for this platform. The communication step is the controller's sample time;
at each communication point the outputs are ``flexlink_step``'s command for the inputs
set at that point (eqs. 12, 20, 22-27 and the safety layer), so a master that reads the
command before it steps the plant reproduces ``flexlink.simulate``'s loop.
"""

from __future__ import annotations

from pathlib import Path

from flexlink.control.parameters import ControllerParameters
from flexlink.control.safety_policy import SafetyConfig
from flexlink.export.c_export import render, version
from flexlink.export.fmu_build import CONFIG_NAME, config_header, fmi_files, guid_of, write_fmu
from flexlink.export.model_description import Variable, render_model_description

MODEL_IDENTIFIER = "FlexlinkController"
C_FILES = ("flexlink_controller.c", "fmu_wrapper.c", "fmu_controller.c")
INPUT_NAMES = (
    "theta_m",
    "gamma_coup",
    "v_tip",
    "theta_t_ref",
    "v_tip_valid",
    "theta_m_valid",
    "gamma_coup_valid",
    "estop",
    "drive_tripped",
    "reset",
)


def controller_variables(params: ControllerParameters, stage2_enabled: bool = True) -> list[Variable]:
    """The FMU's variables; value references as in ``fmi/fmu_controller.c``."""
    from flexlink.control.controller import TwoStageController

    ctrl = TwoStageController(params, stage2_enabled=stage2_enabled)
    sup = ctrl.supervisor
    deps = INPUT_NAMES
    R, B, integer = "Real", "Boolean", "Integer"

    def tunable(name: str, vr: int, start: float, unit: str | None, what: str) -> Variable:
        return Variable(name, vr, R, "parameter", what, "tunable", start, unit, "exact")

    return [
        Variable("theta_m", 0, R, "input", "motor angle (encoder)", start=0.0, unit="rad"),
        Variable("gamma_coup", 1, R, "input", "coupling torque at the hub (strain gauges)", start=0.0, unit="N.m"),
        Variable("v_tip", 2, R, "input", "tip speed (vibrometer); used only while v_tip_valid", start=0.0, unit="m/s"),
        Variable(
            "theta_t_ref",
            3,
            R,
            "input",
            "set-point of the tip angle; a new value starts a move (or retargets one in stage 1)",
            start=0.0,
            unit="rad",
        ),
        Variable("v_tip_valid", 100, B, "input", "the vibrometer sees the tip", start=True),
        Variable("theta_m_valid", 101, B, "input", "the encoder reading is valid", start=True),
        Variable("gamma_coup_valid", 102, B, "input", "the strain reading is valid", start=True),
        Variable("estop", 103, B, "input", "emergency stop pressed (latches a fault)", start=False),
        Variable("drive_tripped", 104, B, "input", "the motor drive reports a trip", start=False),
        Variable("reset", 105, B, "input", "fault reset; a rising edge re-arms a latched fault", start=False),
        Variable("V_m", 10, R, "output", "motor drive voltage command", "discrete", unit="V", depends_on=deps),
        Variable("V_p", 11, R, "output", "PEA voltage command", "discrete", unit="V", depends_on=deps),
        Variable("brake", 110, B, "output", "motor brake engaged", "discrete", depends_on=deps),
        Variable(
            "stage",
            200,
            integer,
            "output",
            "0 idle, 1 stage 1, 2 brake, 3 stage 2, 4 done, 5 fault",
            "discrete",
            depends_on=deps,
        ),
        Variable(
            "fault_code",
            201,
            integer,
            "output",
            "fault code of the safety supervisor (0 none; flexlink docs/faults.md)",
            "discrete",
            depends_on=deps,
        ),
        Variable(
            "reaction",
            202,
            integer,
            "output",
            "0 none, 1 tolerate, 2 hold, 3 safe stop, 4 latched",
            "discrete",
            depends_on=deps,
        ),
        tunable("kp", 20, ctrl.stage2.kp, None, "stage-2 gain K_p, eq. (27) [V per m/s of filtered tip speed]"),
        tunable("mu_V", 21, sup.mu, "V", "switch threshold on the mean |V_m| over N samples, eq. (20)"),
        tunable("position_tol_rad", 22, sup.position_tol_rad, "rad", "guarded rule: position error at the switch"),
        tunable("done_v_tip_m_s", 23, sup.done_v_tip_m_s, "m/s", "stage 2 ends below this tip speed"),
        tunable("V_m_max", 24, params.V_m_max, "V", "motor command limit"),
        tunable("V_p_max", 25, params.V_p_max, "V", "PEA command limit"),
        Variable(
            "sample_time_s",
            30,
            R,
            "local",
            "sample time of the exported design (the communication step)",
            "constant",
            params.sample_time_s,
            "s",
        ),
    ]


def controller_fmu_files(
    params: ControllerParameters, safety_config: SafetyConfig | None = None, stage2_enabled: bool = True
) -> tuple[str, dict[str, str]]:
    """``(modelDescription.xml, sources by name)`` of the controller FMU."""
    texts = render(params, safety_config, stage2_enabled)
    sources = {name: text for name, text in texts.items() if name.endswith((".c", ".h"))}
    sources |= fmi_files("fmu_controller.c")

    def description(guid: str) -> str:
        return render_model_description(
            model_name="flexlink two-stage controller",
            model_identifier=MODEL_IDENTIFIER,
            guid=guid,
            description=(
                "Two-stage (DC motor + PEA) controller of a single-link flexible manipulator with its safety "
                f"supervisor, exported by flexlink. Ts = {params.sample_time_s!r} s, switching rule "
                f"{params.switching.rule!r}, stage 2 {'on' if stage2_enabled else 'off'}."
            ),
            version=version(),
            variables=controller_variables(params, stage2_enabled),
            source_files=C_FILES,
            step_size_s=params.sample_time_s,
            stop_time_s=6.0,
        )

    guid = guid_of(sources | {"modelDescription.xml": description("")})
    sources[CONFIG_NAME] = config_header(guid)
    return description(guid), sources


def export_controller_fmu(
    params: ControllerParameters,
    out_dir: str | Path,
    safety_config: SafetyConfig | None = None,
    stage2_enabled: bool = True,
    build_binary: bool = True,
) -> Path:
    """Write ``out_dir/FlexlinkController.fmu``; returns its path."""
    from flexlink.export.fmu_docs import controller_documentation

    md, sources = controller_fmu_files(params, safety_config, stage2_enabled)
    return write_fmu(
        Path(out_dir) / f"{MODEL_IDENTIFIER}.fmu",
        md,
        sources,
        C_FILES,
        MODEL_IDENTIFIER,
        controller_documentation(params),
        build_binary,
    )
