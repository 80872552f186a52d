"""Sweep spec validation (flexlink.sweep.spec): every error names the file and the key."""

from __future__ import annotations

import pytest

from flexlink.sweep.spec import PARAMETERS, SpecError, load_spec, parse_spec

GOOD = """
[sweep]
name = "demo"
seed = 3
chunk_size = 2

[plant]
J0_kg_m2 = 0.12

[controller.switching]
rule = "paper"

[scenario]
reference_rad = [[0.0, 0.3], [2.0, 0.5]]
duration_s = 3
sample_time_s = 1e-3

[grid.plant]
coulomb_friction_N_m = [0.0, 0.02, 0.04]

[grid.controller]
kp = [0, 153.0]
"switching.N" = [5, 10]

[random]
draws = 3

[random.plant]
payload_scale = { dist = "uniform", low = 0.5, high = 2.0 }

[random.controller.switching]
mu = { dist = "loguniform", low = 0.005, high = 0.02 }
"""


def test_good_spec_is_read_with_nested_and_dotted_keys():
    spec = parse_spec(GOOD, source="good.toml")
    assert spec.name == "demo" and spec.seed == 3 and spec.chunk_size == 2
    assert spec.fixed["plant.J0_kg_m2"] == 0.12
    assert spec.fixed["controller.switching.rule"] == "paper"
    assert spec.fixed["scenario.duration_s"] == 3.0 and isinstance(spec.fixed["scenario.duration_s"], float)
    assert spec.fixed["scenario.reference_rad"] == ((0.0, 0.3), (2.0, 0.5))
    assert [k for k, _ in spec.grid] == ["plant.coulomb_friction_N_m", "controller.kp", "controller.switching.N"]
    assert dict(spec.grid)["controller.kp"] == (0.0, 153.0)
    assert dict(spec.grid)["controller.switching.N"] == (5, 10)
    assert [k for k, _ in spec.random] == ["plant.payload_scale", "controller.switching.mu"]
    assert spec.draws == 3
    assert spec.n_cases == 3 * 2 * 2 * 3
    # a list of set-points is not a scalar column; the other scenario values are
    assert "scenario.reference_rad" not in spec.columns
    assert {"scenario.duration_s", "scenario.sample_time_s", "plant.J0_kg_m2"} <= set(spec.columns)


def test_hash_ignores_name_and_chunking_but_not_values():
    base = parse_spec(GOOD)
    renamed = parse_spec(GOOD.replace('name = "demo"', 'name = "other"').replace("chunk_size = 2", "chunk_size = 5"))
    assert renamed.spec_hash == base.spec_hash
    assert parse_spec(GOOD.replace("seed = 3", "seed = 4")).spec_hash != base.spec_hash
    assert parse_spec(GOOD.replace("seed = 3", "seed = 3\nsimulator = 'reference'")).spec_hash != base.spec_hash
    assert base.simulator == "compiled"
    assert parse_spec(GOOD.replace("0.0, 0.02, 0.04", "0.0, 0.02, 0.05")).spec_hash != base.spec_hash


def test_load_spec_names_the_file(tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text("[grid.plant]\ncoulomb_friction = [0.0]\n")
    with pytest.raises(SpecError) as err:
        load_spec(path)
    msg = str(err.value)
    assert str(path) in msg
    assert "grid.plant.coulomb_friction" in msg
    assert "did you mean 'plant.coulomb_friction_N_m'" in msg
    with pytest.raises(SpecError, match="cannot read"):
        load_spec(tmp_path / "missing.toml")


@pytest.mark.parametrize(
    ("text", "key", "problem"),
    [
        ("[sweep\n", "", "not valid TOML"),
        ("[plants]\nJ0_kg_m2 = 1.0\n", "plants", "unknown table"),
        ("[sweep]\nseeed = 1\n", "sweep.seeed", "unknown key"),
        ("[sweep]\nseed = -1\n", "sweep.seed", ">= 0"),
        ("[sweep]\nseed = 1.5\n", "sweep.seed", "whole number"),
        ("[sweep]\nchunk_size = 0\n", "sweep.chunk_size", ">= 1"),
        ("[sweep]\nsimulator = 'numba'\n", "sweep.simulator", "'compiled', 'reference'"),
        ("[plant]\nJ0_kg_m2 = 'heavy'\n", "plant.J0_kg_m2", "finite number"),
        ("[plant]\nJ0_kg_m2 = true\n", "plant.J0_kg_m2", "finite number"),
        ("[plant]\nJ0_kg_m2 = nan\n", "plant.J0_kg_m2", "finite number"),
        ("[controller]\nstage2_enabled = 1\n", "controller.stage2_enabled", "true or false"),
        ("[controller.switching]\nrule = 'fast'\n", "controller.switching.rule", "'paper', 'guarded'"),
        ("[controller.switching]\nN = 2.5\n", "controller.switching.N", "whole number"),
        ("[scenario]\nduration_s = 0\n", "scenario.duration_s", "positive"),
        ("[scenario]\nreference_rad = [[0.0]]\n", "scenario.reference_rad[0]", "time_s >= 0"),
        ("[scenario]\nreference_rad = []\n", "scenario.reference_rad", "at least one"),
        ("[grid.plant]\nJ0_kg_m2 = 0.1\n", "grid.plant.J0_kg_m2", "non-empty list"),
        ("[grid.plant]\nJ0_kg_m2 = []\n", "grid.plant.J0_kg_m2", "non-empty list"),
        ("[grid.plant]\nJ0_kg_m2 = [0.1, 'x']\n", "grid.plant.J0_kg_m2[1]", "finite number"),
        ("[grid.rig]\nJ0_kg_m2 = [0.1]\n", "grid.rig.J0_kg_m2", "unknown group"),
        ("[grid.scenario]\nsample_time_s = [1e-3, -1e-3]\n", "grid.scenario.sample_time_s[1]", "positive"),
        ("[plant]\nJ0_kg_m2 = 0.1\n[grid.plant]\nJ0_kg_m2 = [0.1]\n", "grid.plant.J0_kg_m2", "already set in [plant]"),
        (
            "[grid.plant]\nJ0_kg_m2 = [0.1]\n[random]\ndraws = 2\n"
            "[random.plant]\nJ0_kg_m2 = {dist='normal', mean=0.1, std=0.01}\n",
            "random.plant.J0_kg_m2",
            "already set in [grid]",
        ),
        ("[random.plant]\nJ0_kg_m2 = {dist='normal', mean=0.1, std=0.01}\n", "random.draws", "missing"),
        ("[random]\ndraws = 3\n", "random.draws", "no distribution"),
        ("[random]\ndraws = 2\ncommon = 1\n", "random.common", "true or false"),
        ("[random]\ndraws = 2\n[random.plant]\nJ0_kg_m2 = 0.1\n", "random.plant.J0_kg_m2", "distribution table"),
        ("[random]\ndraws = 2\n[random.plant]\nJ0_kg_m2 = {low=1, high=2}\n", "random.plant.J0_kg_m2", "missing dist"),
        (
            "[random]\ndraws = 2\n[random.plant]\nJ0_kg_m2 = {dist='unifrom', low=1, high=2}\n",
            "random.plant.J0_kg_m2.dist",
            "did you mean 'uniform'",
        ),
        (
            "[random]\ndraws = 2\n[random.plant]\nJ0_kg_m2 = {dist='uniform', low=1}\n",
            "random.plant.J0_kg_m2",
            "missing high",
        ),
        (
            "[random]\ndraws = 2\n[random.plant]\nJ0_kg_m2 = {dist='uniform', low=1, high=2, mode=1}\n",
            "random.plant.J0_kg_m2",
            "unknown key 'mode'",
        ),
        (
            "[random]\ndraws = 2\n[random.plant]\nJ0_kg_m2 = {dist='uniform', low=2, high=1}\n",
            "random.plant.J0_kg_m2.high",
            ">= low",
        ),
        (
            "[random]\ndraws = 2\n[random.plant]\nJ0_kg_m2 = {dist='normal', mean=0.1, std=-1}\n",
            "random.plant.J0_kg_m2.std",
            ">= 0",
        ),
        (
            "[random]\ndraws = 2\n[random.plant]\nJ0_kg_m2 = {dist='loguniform', low=0, high=1}\n",
            "random.plant.J0_kg_m2.low",
            "positive",
        ),
        (
            "[random]\ndraws = 2\n[random.plant]\nJ0_kg_m2 = {dist='integers', low=1, high=3}\n",
            "random.plant.J0_kg_m2.dist",
            "whole numbers",
        ),
        (
            "[random]\ndraws = 2\n[random.controller.switching]\nrule = {dist='uniform', low=0, high=1}\n",
            "random.controller.switching.rule.dist",
            "use 'choice'",
        ),
        (
            "[random]\ndraws = 2\n[random.controller.switching]\nrule = {dist='choice', values=['paper', 'x']}\n",
            "random.controller.switching.rule.values[1]",
            "must be one of",
        ),
    ],
)
def test_errors_name_file_key_and_problem(text, key, problem):
    with pytest.raises(SpecError) as err:
        parse_spec(text, source="spec.toml")
    msg = str(err.value)
    assert msg.startswith("spec.toml: ")
    assert f": {key}: " in msg or (key == "" and "spec.toml" in msg)
    assert problem in msg
    assert isinstance(err.value, ValueError)  # the CLI prints ValueErrors as one line


def test_registry_has_required_parameters_with_units():
    required = [
        "plant.coulomb_friction_N_m",
        "plant.J0_kg_m2",
        "plant.length_m",
        "plant.payload_scale",
        "plant.frequency_scale_1",
        "plant.damping_scale_4",
        "controller.kp",
        "controller.Kc",
        "controller.lambda",
        "controller.switching.mu",
        "controller.switching.N",
        "controller.switching.rule",
        "scenario.reference_rad",
        "scenario.duration_s",
        "scenario.sample_time_s",
    ]
    for name in required:
        assert name in PARAMETERS, name
        assert PARAMETERS[name].doc


def test_docs_list_every_parameter_and_the_example_is_valid():
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    docs = (root / "docs" / "sweeps.md").read_text()
    for name in PARAMETERS:
        if name.rsplit("_", 1)[-1].isdigit():
            continue  # per-mode names are listed as frequency_scale_1 ... _8
        assert f"`{name}`" in docs, name
    example = load_spec(root / "examples" / "sweep.toml")
    assert example.n_cases == 36 and example.simulator == "compiled"
