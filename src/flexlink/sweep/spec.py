"""The sweep specification: a TOML file of fixed values, grids and random draws.

Layout (``docs/sweeps.md`` has the full reference)::

    [sweep]                      name, seed, model, controller, simulator, chunk_size, description
    [plant] / [controller] / [scenario]     fixed values (override the defaults)
    [grid.plant] ...             lists of values: the cartesian product of all lists
    [random]                     draws = cases per grid point, common = same draws at every point
    [random.plant] ...           distributions, e.g. { dist = "uniform", low = 0.0, high = 0.05 }

Every parameter has a full name ``group.name`` (``plant.J0_kg_m2``,
``controller.switching.mu``); sub-tables such as ``[controller.switching]`` or
``[grid.controller.switching]`` are the same as dotted keys. A parameter is fixed,
gridded or drawn, never two of these.

Values are type-checked here; whether they make a valid plant or controller is decided
per case by the constructors (``ValueError`` naming the field), so one bad draw fails
one case, not the sweep.
"""

from __future__ import annotations

import difflib
import hashlib
import json
import math
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

from flexlink.config.toml_io import not_text_message
from flexlink.sweep.base import SweepBase, load_base
from flexlink.sweep.parameters import (
    ALWAYS_COLUMNS,
    DIST_ARGS,
    GROUPS,
    MAX_MODES,
    PARAMETERS,
    Distribution,
    Parameter,
    Value,
)

__all__ = [
    "PARAMETERS",
    "Distribution",
    "Parameter",
    "SpecError",
    "SweepSpec",
    "Value",
    "load_spec",
    "parse_spec",
]

FORMAT = "flexlink-sweep/1"
MAX_CASES = 1_000_000
SIMULATORS = ("compiled", "reference")


class SpecError(ValueError):
    """A bad sweep specification; the message names the file and the key."""


@dataclass(frozen=True)
class SweepSpec:
    """A validated sweep. ``grid`` and ``random`` keep the file's order (first axis slowest)."""

    name: str
    seed: int
    fixed: Mapping[str, Value]
    grid: tuple[tuple[str, tuple[Value, ...]], ...] = ()
    random: tuple[tuple[str, Distribution], ...] = ()
    draws: int = 1
    common_draws: bool = False
    simulator: str = "compiled"
    chunk_size: int | None = None
    description: str = ""
    source: str = "<string>"
    base: SweepBase = field(default_factory=load_base, repr=False)

    @property
    def n_grid_points(self) -> int:
        return math.prod(len(values) for _, values in self.grid)

    @property
    def n_cases(self) -> int:
        return self.n_grid_points * self.draws

    @property
    def columns(self) -> tuple[str, ...]:
        """Parameter columns of the results table: everything the spec mentions, plus the scenario."""
        named = set(self.fixed) | {k for k, _ in self.grid} | {k for k, _ in self.random}
        if isinstance(self.fixed.get("scenario.reference_rad"), tuple):
            named.discard("scenario.reference_rad")  # a list of set-points is not a scalar column
            always = [c for c in ALWAYS_COLUMNS if c != "scenario.reference_rad"]
        else:
            always = list(ALWAYS_COLUMNS)
        return tuple(sorted(named | set(always), key=_column_order))

    def resolved_fixed(self) -> dict[str, Value]:
        """Every parameter's value unless gridded or drawn: the spec's, else the model's and controller's."""
        values: dict[str, Value] = {name: p.default for name, p in PARAMETERS.items() if p.default is not None}
        values.update(self.base.defaults())
        values.update(self.fixed)
        return values

    def canonical(self) -> dict[str, object]:
        """What determines the results (not name, description or chunk size), JSON-ready.

        The model and controller enter by the hash of their content. The simulator is
        included: the compiled kernel agrees with the reference to rounding, not bit for
        bit, and one table must not mix the two.
        """
        return {
            "format": FORMAT,
            "seed": self.seed,
            "simulator": self.simulator,
            "base": self.base.digest,
            "fixed": {k: _jsonable(v) for k, v in sorted(self.fixed.items())},
            "grid": [[k, [_jsonable(v) for v in values]] for k, values in self.grid],
            "random": [[k, d.as_json()] for k, d in self.random],
            "draws": self.draws,
            "common_draws": self.common_draws,
        }

    @property
    def spec_hash(self) -> str:
        text = json.dumps(self.canonical(), sort_keys=True, separators=(",", ":"))
        return hashlib.sha256(text.encode()).hexdigest()[:16]


def _column_order(name: str) -> tuple[int, str]:
    return GROUPS.index(name.split(".", 1)[0]), name


def _jsonable(value: Value) -> object:
    if isinstance(value, tuple):
        return [list(pair) for pair in value]
    return value


# ---------------------------------------------------------------------------- parsing


def load_spec(path: str | Path) -> SweepSpec:
    """Read and validate a sweep TOML file (errors name the file and the key)."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise SpecError(f"{path}: cannot read the sweep spec ({exc.strerror})") from exc
    except UnicodeDecodeError as exc:
        raise SpecError(not_text_message(path, exc)) from None
    return parse_spec(text, source=str(path), default_name=path.stem, base_dir=path.parent)


def parse_spec(
    text: str, source: str = "<string>", default_name: str = "sweep", base_dir: str | Path = "."
) -> SweepSpec:
    """Validate spec ``text``; ``base_dir`` resolves relative model and controller paths."""
    try:
        raw = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise SpecError(f"{source}: not valid TOML ({exc})") from exc
    return _Parser(source, Path(base_dir)).spec(raw, default_name)


class _Parser:
    def __init__(self, source: str, base_dir: Path) -> None:
        self.source = source
        self.base_dir = base_dir
        self.n_modes = MAX_MODES

    def fail(self, key: str, problem: str) -> SpecError:
        return SpecError(f"{self.source}: {key}: {problem}")

    def spec(self, raw: dict[str, object], default_name: str) -> SweepSpec:
        known = ("sweep", *GROUPS, "grid", "random")
        for key, value in raw.items():
            if key not in known:
                raise self.fail(key, f"unknown table{_suggest(key, known)} (tables: {', '.join(known)})")
            if not isinstance(value, dict):
                raise self.fail(key, f"must be a table [{key}], got {type(value).__name__}")
        head = dict(raw.get("sweep", {}))
        name = self.string(head.pop("name", default_name), "sweep.name")
        description = self.string(head.pop("description", ""), "sweep.description")
        seed = self.integer(head.pop("seed", 0), "sweep.seed", minimum=0)
        simulator = self.string(head.pop("simulator", "compiled"), "sweep.simulator")
        if simulator not in SIMULATORS:
            raise self.fail("sweep.simulator", f"must be one of {', '.join(map(repr, SIMULATORS))}, got {simulator!r}")
        chunk = head.pop("chunk_size", None)
        chunk_size = None if chunk is None else self.integer(chunk, "sweep.chunk_size", minimum=1)
        sources = {key: self.string(head.pop(key, "paper"), f"sweep.{key}") for key in ("model", "controller")}
        if head:
            key = next(iter(head))
            keys = "name, description, seed, model, controller, simulator, chunk_size"
            raise self.fail(f"sweep.{key}", f"unknown key{_suggest(key, keys.split(', '))} (keys: {keys})")
        base = self.base(sources["model"], sources["controller"])
        self.n_modes = base.n_modes

        fixed = {}
        for group in GROUPS:
            for name_, value in self.flatten(raw.get(group, {}), group, stop=None):
                fixed[name_] = self.value(name_, value, name_, allow_setpoints=True)
        grid = []
        for name_, values in self.flatten(raw.get("grid", {}), "grid", stop=None, strip=True):
            where = f"grid.{name_}"
            if not isinstance(values, list) or not values:
                raise self.fail(where, "a grid entry must be a non-empty list of values")
            grid.append((name_, tuple(self.value(name_, v, f"{where}[{i}]") for i, v in enumerate(values))))
        random_table = dict(raw.get("random", {}))
        draws_raw = random_table.pop("draws", None)
        common = random_table.pop("common", False)
        if not isinstance(common, bool):
            raise self.fail("random.common", f"must be true or false, got {common!r}")
        rand = []
        for name_, dist in self.flatten(random_table, "random", stop="dist", strip=True):
            rand.append((name_, self.distribution(name_, dist, f"random.{name_}")))
        if rand and draws_raw is None:
            raise self.fail("random.draws", "missing: set the number of random draws per grid point")
        if draws_raw is not None and not rand:
            raise self.fail("random.draws", "given but [random.<group>] holds no distribution to draw")
        draws = 1 if draws_raw is None else self.integer(draws_raw, "random.draws", minimum=1)

        if not (fixed or grid or rand):
            raise self.fail(
                "grid",
                "the spec sets no parameter, so there is nothing to sweep; add a [grid] table of value lists "
                "or a [random] table of distributions (docs/sweeps.md)",
            )
        seen: dict[str, str] = {k: f"[{k.split('.', 1)[0]}]" for k in fixed}
        for kind, names in (("grid", [k for k, _ in grid]), ("random", [k for k, _ in rand])):
            for k in names:
                if k in seen:
                    raise self.fail(f"{kind}.{k}", f"already set in {seen[k]}: a parameter is fixed, gridded or drawn")
                seen[k] = f"[{kind}]"
        spec = SweepSpec(
            name=name,
            seed=seed,
            simulator=simulator,
            fixed=fixed,
            grid=tuple(grid),
            random=tuple(rand),
            draws=draws,
            common_draws=common,
            chunk_size=chunk_size,
            description=description,
            source=self.source,
            base=base,
        )
        if spec.n_cases > MAX_CASES:
            raise self.fail("grid", f"{spec.n_cases} cases exceed the limit of {MAX_CASES}; split the sweep")
        return spec

    def base(self, model: str, controller: str) -> SweepBase:
        try:
            return load_base(model, controller, self.base_dir)
        except ValueError as exc:
            raise SpecError(f"{self.source}: {exc}") from exc

    def flatten(self, table: object, prefix: str, stop: str | None, strip: bool = False) -> list[tuple[str, object]]:
        """``{"switching": {"mu": 1}}`` -> ``[("controller.switching.mu", 1)]``; tables holding ``stop`` are leaves."""
        out: list[tuple[str, object]] = []
        for key, value in table.items():  # type: ignore[union-attr]
            path = f"{prefix}.{key}"
            name = path.split(".", 1)[1] if strip else path
            if isinstance(value, dict) and name not in PARAMETERS and not (stop and stop in value):
                out.extend(self.flatten(value, path, stop, strip))
                continue
            mode = _mode_number(name)
            if mode is not None and mode > self.n_modes:
                raise self.fail(path, f"the model has {self.n_modes} modes, there is no mode {mode}")
            if name not in PARAMETERS:
                group = name.split(".", 1)[0]
                if group not in GROUPS:
                    raise self.fail(path, f"unknown group '{group}' (groups: {', '.join(GROUPS)})")
                names = [p for p in PARAMETERS if p.startswith(group + ".")]
                raise self.fail(path, f"unknown parameter{_suggest(name, names)} (see docs/sweeps.md)")
            out.append((name, value))
        return out

    def value(self, name: str, value: object, where: str, allow_setpoints: bool = False) -> Value:
        p = PARAMETERS[name]
        if name == "scenario.reference_rad" and allow_setpoints and isinstance(value, list):
            return self.setpoints(value, where)
        if p.kind is float:
            if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
                raise self.fail(where, f"must be a finite number, got {value!r}")
            value = float(value)
            if name in ("scenario.duration_s", "scenario.sample_time_s") and value <= 0:
                raise self.fail(where, f"must be a positive number of seconds, got {value!r}")
            return value
        if p.kind is int:
            return self.integer(value, where)
        if p.kind is bool:
            if not isinstance(value, bool):
                raise self.fail(where, f"must be true or false, got {value!r}")
            return value
        value = self.string(value, where)
        if p.choices and value not in p.choices:
            raise self.fail(where, f"must be one of {', '.join(map(repr, p.choices))}, got {value!r}")
        return value

    def setpoints(self, value: list[object], where: str) -> tuple[tuple[float, float], ...]:
        pairs = []
        for i, pair in enumerate(value):
            ok = isinstance(pair, list) and len(pair) == 2
            ok = ok and all(isinstance(v, int | float) and not isinstance(v, bool) for v in pair)  # type: ignore[union-attr]
            if not ok or not all(math.isfinite(v) for v in pair) or pair[0] < 0:  # type: ignore[index, union-attr]
                raise self.fail(f"{where}[{i}]", f"must be [time_s >= 0, angle_rad], got {pair!r}")
            pairs.append((float(pair[0]), float(pair[1])))  # type: ignore[index]
        if not pairs:
            raise self.fail(where, "needs at least one [time_s, angle_rad] set-point")
        return tuple(sorted(pairs))

    def distribution(self, name: str, table: object, where: str) -> Distribution:
        if not isinstance(table, dict):
            raise self.fail(
                where, f'must be a distribution table like {{ dist = "uniform", low = 0, high = 1 }}, got {table!r}'
            )
        table = dict(table)
        dist = table.pop("dist", None)
        if dist is None:
            raise self.fail(where, f"missing dist (one of {', '.join(DIST_ARGS)})")
        if dist not in DIST_ARGS:
            raise self.fail(f"{where}.dist", f"unknown distribution {dist!r}{_suggest(str(dist), DIST_ARGS)}")
        needed = DIST_ARGS[dist]
        missing = [a for a in needed if a not in table]
        extra = [a for a in table if a not in needed]
        if missing or extra:
            what = f"missing {', '.join(missing)}" if missing else f"unknown key {extra[0]!r}"
            raise self.fail(where, f"{what}: {dist} takes {', '.join(needed)}")
        kind = PARAMETERS[name].kind
        if dist == "choice":
            values = table["values"]
            if not isinstance(values, list) or not values:
                raise self.fail(f"{where}.values", "must be a non-empty list")
            return Distribution(dist, tuple(self.value(name, v, f"{where}.values[{i}]") for i, v in enumerate(values)))
        if dist == "integers":
            if kind is not int:
                raise self.fail(f"{where}.dist", f"'integers' draws whole numbers; {name} is a {kind.__name__}")
            low, high = (self.integer(table[a], f"{where}.{a}") for a in needed)
        else:
            if kind is not float:
                raise self.fail(f"{where}.dist", f"{name} is a {kind.__name__}: use 'choice' (or 'integers')")
            low, high = (self.number(table[a], f"{where}.{a}") for a in needed)
            if dist in ("normal", "lognormal") and high < 0:
                raise self.fail(f"{where}.{needed[1]}", f"must be >= 0, got {high}")
            if dist in ("loguniform", "lognormal") and low <= 0:
                raise self.fail(f"{where}.{needed[0]}", f"must be positive for a {dist} draw, got {low}")
        if dist in ("uniform", "loguniform", "integers") and high < low:
            raise self.fail(f"{where}.high", f"must be >= low ({low}), got {high}")
        return Distribution(dist, (low, high))

    def number(self, value: object, where: str) -> float:
        if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
            raise self.fail(where, f"must be a finite number, got {value!r}")
        return float(value)

    def integer(self, value: object, where: str, minimum: int | None = None) -> int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.fail(where, f"must be a whole number, got {value!r}")
        if minimum is not None and value < minimum:
            raise self.fail(where, f"must be >= {minimum}, got {value}")
        return value

    def string(self, value: object, where: str) -> str:
        if not isinstance(value, str):
            raise self.fail(where, f"must be a string, got {value!r}")
        return value


def _mode_number(name: str) -> int | None:
    """``plant.frequency_scale_3`` -> 3; ``None`` for other parameters."""
    head, _, tail = name.rpartition("_")
    if head in ("plant.frequency_scale", "plant.damping_scale") and tail.isdigit():
        return int(tail)
    return None


def _suggest(word: str, options: object) -> str:
    close = difflib.get_close_matches(word, list(options), n=1)  # type: ignore[call-overload]
    return f" (did you mean '{close[0]}'?)" if close else ""
