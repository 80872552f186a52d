"""What the studio writes: the page's controller as ``controller.toml``."""

from __future__ import annotations

from pathlib import Path

from flexlink.studio.live import Knobs, LiveDesigner


def save_controller(designer: LiveDesigner, knobs: Knobs, path: str | Path) -> Path:
    """Write the controller of ``knobs`` to ``path`` (``flexlink simulate --controller`` loads it)."""
    from flexlink.config.controller_file import save_controller_parameters

    out = Path(path).expanduser()
    if out.is_dir():
        out = out / "controller.toml"
    if out.parent.exists() and not out.parent.is_dir():
        raise ValueError(f"cannot save to {out}: {out.parent} is a file, not a directory")
    out.parent.mkdir(parents=True, exist_ok=True)
    params = designer.parameters(knobs)
    header = (
        f"saved by flexlink studio for model {designer.name!r}; scenario set-points {knobs.setpoints!r}, "
        f"duration {knobs.duration_s:g} s, payload scale {knobs.payload_scale:g}"
    )
    model = None
    if designer.extras is not None:
        from flexlink.config.fingerprint import model_tag

        model = model_tag(designer.ident, designer.extras)
    save_controller_parameters(params, out, header, model=model)
    return out
