"""What `flexlink design` leaves in its output directory: no stale figures, honest report text."""

from __future__ import annotations

import argparse

from test_design_cases import beam_link

from flexlink.config.model_file import ModelExtras, save_model
from flexlink.design.commands import add_design_arguments, run_design
from flexlink.design.figures import FIGURES
from flexlink.design.spec import DesignSpec


def test_no_figures_rerun_removes_old_figures_and_report_says_kp_was_fixed(tmp_path):
    model = tmp_path / "two_modes.toml"
    save_model(model, beam_link(n_modes=2), ModelExtras(name="two_modes", design=DesignSpec(servo_settling_time_s=0.6)))
    out = tmp_path / "design"
    out.mkdir()
    for name in FIGURES:  # figures of an earlier run
        (out / name).write_bytes(b"old")
    (out / "mine.png").write_bytes(b"not a design figure")
    p = argparse.ArgumentParser()
    add_design_arguments(p)
    args = p.parse_args(["--model", str(model), "--out", str(out), "--no-figures", "--kp", "40"])
    assert run_design(args) == 0
    assert sorted(x.name for x in out.glob("*.png")) == ["mine.png"]
    md = (out / "design.md").read_text()
    assert "K_p was fixed by the user" in md and "K_p maximises" not in md
    assert "## Figures" not in md
