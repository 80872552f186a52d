"""``controller.toml``: every coefficient of the two-stage controller, loadable exactly.

The continuous coefficients (servo eq. 15, outer loop eq. 17, filters and gain eq. 27,
decoupling eq. 12), the switching parameters (eq. 20 and the guard), the sample time,
the discretisation method and the drive limits rebuild ``ControllerParameters``
bit-exactly (floats are written with ``repr``). The ``[discrete]`` section lists, for
reference (a real-time target or code export can read it directly), the second-order
sections the controller runs; on loading they are checked against the ones rebuilt from
the continuous coefficients, so a hand edit of one without the other is caught.

Layout::

    format = "flexlink-controller"
    version = 1
    sample_time_s = 0.001
    method = "tustin"
    decoupling_V_per_N_m = 0.2547
    V_m_max = 10.0
    V_p_max = 100.0
    [servo]            a2, a1, a0, g, b1, b0
    [outer]            Kc, lambda
    [piezo]            kp
    [[piezo.filter]]   num, den          (one per mode, descending powers of s)
    [switching]        N, mu, rule, position_tol_rad, hold_s, brake_s, done_v_tip_m_s,
                       done_hold_s, stage2_timeout_s
    [reference]        move_time_s (optional, default 0: the set-point is a step;
                       ``flexlink.control.reference``)
    [discrete.outer], [discrete.c1], [discrete.c2], [[discrete.filter]]:  b0, b1, b2, a1, a2
    [model]            name, fingerprint (optional: the model it was designed for,
                       ``flexlink.config.fingerprint``)

A model file (``[motor]`` and ``[[mode]]`` tables) passed where a controller file is
expected is recognised and named as such.
"""

from __future__ import annotations

import math
from dataclasses import fields
from pathlib import Path

from flexlink.config.fingerprint import ModelTag
from flexlink.config.toml_io import TableReader, TomlWriter, read_toml
from flexlink.control.blocks import SecondOrderSection
from flexlink.control.parameters import (
    ControllerParameters,
    OuterLoopParameters,
    PiezoParameters,
    ReferenceProfile,
    ServoParameters,
    SwitchingParameters,
)
from flexlink.control.stages import Stage1, Stage2

FORMAT = "flexlink-controller"
VERSION = 1
_SERVO_KEYS = ("a2", "a1", "a0", "g", "b1", "b0")
_SOS_KEYS = ("b0", "b1", "b2", "a1", "a2")
_TOP_KEYS = (
    "format",
    "version",
    "sample_time_s",
    "method",
    "decoupling_V_per_N_m",
    "V_m_max",
    "V_p_max",
    "servo",
    "outer",
    "piezo",
    "switching",
    "reference",
    "discrete",
    "model",
    "safety",
)
_DISCRETE_TOL = 1e-9


def discrete_blocks(params: ControllerParameters) -> dict[str, SecondOrderSection | tuple[SecondOrderSection, ...]]:
    """The second-order sections the controller runs (``outer``, ``c1``, ``c2``, ``filters``)."""
    s1 = Stage1.from_continuous(
        params.servo, params.outer, params.decoupling_V_per_N_m, params.sample_time_s, params.method
    )
    s2 = Stage2.from_continuous(params.piezo, params.sample_time_s, params.method)
    return {"outer": s1.outer, "c1": s1.c1, "c2": s1.c2, "filters": s2.filters}


def controller_text(params: ControllerParameters, header: str = "", model: ModelTag | None = None) -> str:
    """The ``controller.toml`` text of ``params`` (module docstring); ``model``: what it was designed for."""
    w = TomlWriter()
    w.comment("flexlink controller file: two-stage control of a single-link flexible manipulator")
    if header:
        w.comment(header)
    w.value("format", FORMAT)
    w.value("version", VERSION)
    w.value("sample_time_s", params.sample_time_s)
    w.value("method", params.method, "discretisation of every block")
    w.value("decoupling_V_per_N_m", params.decoupling_V_per_N_m, "1/(n K_m), eq. (12)")
    w.value("V_m_max", params.V_m_max)
    w.value("V_p_max", params.V_p_max)
    if model is not None:
        w.table("model", "the model this controller was designed for")
        w.value("name", model.name)
        w.value("fingerprint", model.fingerprint, "of the model's parameters (flexlink.config.fingerprint)")
    w.table("servo", "eq. (15): C1 = (a2 s^2 + a1 s + a0)/(s^2 + g s), C2 = (b1 s + b0)/(s + g)")
    for key in _SERVO_KEYS:
        w.value(key, getattr(params.servo, key))
    w.table("outer", "eq. (17): C = Kc (s + lambda)/s")
    w.value("Kc", params.outer.Kc)
    w.value("lambda", params.outer.lam)
    w.table("piezo", "eq. (27): V_p = -kp sum_i F_i(s) v_tip")
    w.value("kp", params.piezo.kp)
    for i, (num, den) in enumerate(params.piezo.filters):
        w.array_table("piezo.filter", f"F_{i + 1} = num/den, descending powers of s")
        w.value("num", [float(c) for c in num])
        w.value("den", [float(c) for c in den])
    w.table("switching", "Fig. 6, eq. (20) and the guard")
    for f in fields(SwitchingParameters):
        value = getattr(params.switching, f.name)
        w.value(f.name, int(value) if f.name == "N" else value)
    w.table("reference", "how a new set-point reaches stage 1: 0 s is a step, T > 0 a minimum-jerk move of T s")
    w.value("move_time_s", params.reference.move_time_s)
    blocks = discrete_blocks(params)
    w.blank()
    w.comment(
        "For reference: the sections run every sample, y/u = (b0 + b1 z^-1 + b2 z^-2)/(1 + a1 z^-1 + a2 z^-2),\n"
        "transposed direct form II. Rebuilt from the coefficients above and checked on loading."
    )
    for name in ("outer", "c1", "c2"):
        w.table(f"discrete.{name}")
        for key in _SOS_KEYS:
            w.value(key, getattr(blocks[name], key))
    for sos in blocks["filters"]:
        w.array_table("discrete.filter")
        for key in _SOS_KEYS:
            w.value(key, getattr(sos, key))
    return w.text()


def save_controller_parameters(
    params: ControllerParameters, path: str | Path, header: str = "", model: ModelTag | None = None
) -> None:
    """Write ``controller.toml``; ``load_controller_parameters`` gives ``params`` back exactly."""
    Path(path).write_text(controller_text(params, header, model))


def _checked(reader: TableReader, build, what: str):
    try:
        return build()
    except ValueError as exc:
        raise reader.error("", f"{what}: {exc}") from None


def _switching(reader: TableReader | None) -> SwitchingParameters:
    if reader is None:
        return SwitchingParameters()
    names = [f.name for f in fields(SwitchingParameters)]
    reader.check_keys(names)
    values: dict[str, object] = {}
    for name in names:
        if not reader.has(name):
            continue
        if name == "N":
            values[name] = reader.integer(name)
        elif name == "rule":
            values[name] = reader.string(name)
        else:
            values[name] = reader.number(name)
    return _checked(reader, lambda: SwitchingParameters(**values), "invalid switching parameters")


def _reference(reader: TableReader | None) -> ReferenceProfile:
    if reader is None:
        return ReferenceProfile()
    reader.check_keys(("move_time_s",))
    move_time_s = reader.number("move_time_s", required=False, default=0.0)
    return _checked(reader, lambda: ReferenceProfile(move_time_s), "invalid reference profile")


def _check_discrete(reader: TableReader | None, params: ControllerParameters) -> None:
    if reader is None:
        return
    reader.check_keys(("outer", "c1", "c2", "filter"))
    blocks = discrete_blocks(params)
    pairs: list[tuple[TableReader, SecondOrderSection]] = []
    for name in ("outer", "c1", "c2"):
        sub = reader.sub_table(name, required=False)
        if sub is not None:
            pairs.append((sub, blocks[name]))
    filters = reader.table_array("filter", required=False)
    if filters and len(filters) != len(blocks["filters"]):
        raise reader.error("filter", f"expected {len(blocks['filters'])} tables (one per filter), got {len(filters)}")
    pairs += list(zip(filters, blocks["filters"], strict=False))
    for sub, sos in pairs:
        sub.check_keys(_SOS_KEYS)
        for key in _SOS_KEYS:
            stored = sub.number(key)
            rebuilt = getattr(sos, key)
            if not math.isclose(stored, rebuilt, rel_tol=_DISCRETE_TOL, abs_tol=_DISCRETE_TOL):
                raise sub.error(
                    key,
                    f"{stored!r} does not match {rebuilt!r} rebuilt from the continuous coefficients "
                    "(edit both, or delete the [discrete] tables)",
                )


def _controller_root(path: str | Path) -> TableReader:
    label, root = read_toml(path)
    if root.has("motor") or root.has("mode") or root.has("link"):
        raise ValueError(
            f"{label}: this is a model file (it has [motor]/[[mode]] or [link] tables), not a controller file; "
            f"pass it as --model, or design a controller with `flexlink design --model {path}`"
        )
    return root


def load_controller_model(path: str | Path) -> ModelTag | None:
    """The ``[model]`` table of ``controller.toml`` (``None`` for files that predate it)."""
    table = _controller_root(path).sub_table("model", required=False)
    if table is None:
        return None
    table.check_keys(("name", "fingerprint"))
    return ModelTag(table.string("name"), table.string("fingerprint"))


def load_controller_parameters(path: str | Path) -> ControllerParameters:
    """Read ``controller.toml``; errors name the file, the key and what is wrong."""
    root = _controller_root(path)
    root.check_keys(_TOP_KEYS)
    fmt = root.string("format", required=False, default=FORMAT)
    if fmt != FORMAT:
        raise root.error("format", f"expected {FORMAT!r}, got {fmt!r}")
    version = root.integer("version", required=False, default=VERSION)
    if version != VERSION:
        raise root.error("version", f"this flexlink reads version {VERSION}, got {version}")
    servo_r = root.sub_table("servo")
    servo_r.check_keys(_SERVO_KEYS)
    servo_values = {k: servo_r.number(k) for k in _SERVO_KEYS}
    servo = _checked(servo_r, lambda: ServoParameters(**servo_values), "invalid servo")
    outer_r = root.sub_table("outer")
    outer_r.check_keys(("Kc", "lambda"))
    kc, lam = outer_r.number("Kc"), outer_r.number("lambda")
    outer = _checked(outer_r, lambda: OuterLoopParameters(kc, lam), "invalid outer loop")
    piezo_r = root.sub_table("piezo")
    piezo_r.check_keys(("kp", "filter"))
    filters = []
    for f in piezo_r.table_array("filter"):
        f.check_keys(("num", "den"))
        num = f.numbers("num", what="(numerator, descending powers of s)")
        if not 1 <= len(num) <= 3:
            raise f.error("num", f"expected 1 to 3 numbers, got {len(num)}")
        filters.append((tuple(num), tuple(f.numbers("den", 3, "[1, B, w0^2]"))))
    if not filters:
        raise piezo_r.error("filter", "at least one [[piezo.filter]] table is needed")
    kp = piezo_r.number("kp")
    piezo = _checked(piezo_r, lambda: PiezoParameters(filters=tuple(filters), kp=kp), "invalid filter bank")
    values = {
        "servo": servo,
        "outer": outer,
        "piezo": piezo,
        "decoupling_V_per_N_m": root.number("decoupling_V_per_N_m"),
        "switching": _switching(root.sub_table("switching", required=False)),
        "reference": _reference(root.sub_table("reference", required=False)),
        "sample_time_s": root.positive("sample_time_s"),
        "method": root.string("method", required=False, default="tustin"),
    }
    for key in ("V_m_max", "V_p_max"):
        if root.has(key):
            values[key] = root.positive(key)
    params = _checked(root, lambda: ControllerParameters(**values), "invalid controller")
    _check_discrete(root.sub_table("discrete", required=False), params)
    if root.has("safety"):  # checked here so that a bad [safety] table fails at load time
        from flexlink.config.safety_file import safety_from_table

        safety_from_table(root.sub_table("safety"))
    return params


def warn_if_other_model(path: str | Path, model: str | Path, strict: bool = False) -> ControllerParameters:
    """Load ``path``; warn (``FlexlinkWarning``) or, if ``strict``, refuse when it was designed for another model.

    ``model`` is a built-in model name or a model file (``resolve_model``). The one
    check shared by ``simulate``, ``run`` and ``export-c``.
    """
    import warnings

    from flexlink.config.fingerprint import check_controller_model
    from flexlink.config.model_file import resolve_model
    from flexlink.validation import FlexlinkWarning

    params = load_controller_parameters(path)
    ident, extras = resolve_model(model)
    message = check_controller_model(
        f"--controller {path}", load_controller_model(path), ident, extras, strict, str(model)
    )
    if message:
        warnings.warn(message, FlexlinkWarning, stacklevel=2)
    return params
