"""Expansion of a sweep spec into a deterministic list of cases.

Case ``index = grid_index * draws + draw_index``: grid points in the order of the
cartesian product of the ``[grid]`` lists (first list slowest), ``draws`` random cases
per grid point. Case ids are the zero-padded index (``c000042``), so sorting by id
sorts by index.

Random draws do not depend on how cases are chunked or where they run: the value of
parameter ``name`` in case ``index`` comes from its own stream
``SeedSequence(seed, spawn_key=(index, crc32(name)))`` (NumPy's spawn keys: the same
stream as ``SeedSequence(seed).spawn(...)`` children). With ``[random] common = true``
the key is the draw index instead, so every grid point sees the same draws (common
random numbers: grid points are compared on the same sampled plants). Adding or
removing a distribution leaves the other parameters' draws unchanged.
"""

from __future__ import annotations

import itertools
import zlib
from collections import ChainMap
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from flexlink.sweep.base import SweepBase
from flexlink.sweep.spec import SweepSpec, Value


@dataclass(frozen=True)
class Case:
    """One simulation of a sweep: ``base`` rig and controller changed by ``params``.

    ``params`` holds every parameter, resolved (defaults filled in).
    """

    index: int
    case_id: str
    grid_index: int
    draw_index: int
    params: Mapping[str, Value]
    base: SweepBase = field(repr=False)

    def columns(self, names: tuple[str, ...]) -> dict[str, object]:
        """The case's identity and the parameter columns ``names`` of the results table."""
        row: dict[str, object] = {
            "case_index": self.index,
            "case_id": self.case_id,
            "grid_index": self.grid_index,
            "draw_index": self.draw_index,
        }
        row.update({name: self.params[name] for name in names})
        return row


def case_id(index: int, n_cases: int) -> str:
    """``c`` + the index, zero-padded to the width of the largest index (at least 6 digits)."""
    width = max(6, len(str(max(n_cases - 1, 0))))
    return f"c{index:0{width}d}"


def parameter_stream(seed: int, key: int, name: str) -> np.random.Generator:
    """The random stream of parameter ``name`` for case (or draw) ``key``."""
    return np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(key, zlib.crc32(name.encode()))))


def expand_cases(spec: SweepSpec) -> list[Case]:
    """All cases of ``spec`` in index order (deterministic: same spec, same list)."""
    base = spec.resolved_fixed()
    names = [name for name, _ in spec.grid]
    points = itertools.product(*(values for _, values in spec.grid))
    cases = []
    n = spec.n_cases
    for grid_index, point in enumerate(points):
        for draw_index in range(spec.draws):
            index = grid_index * spec.draws + draw_index
            varied = dict(zip(names, point, strict=True))
            key = draw_index if spec.common_draws else index
            for name, dist in spec.random:
                varied[name] = dist.draw(parameter_stream(spec.seed, key, name))
            params = ChainMap(varied, base)  # the fixed values are shared by all cases
            cases.append(Case(index, case_id(index, n), grid_index, draw_index, params, spec.base))
    return cases
