"""Per-plant set-up of the simulator: dyadic ZOH propagators and ordered products, cached.

``HybridStepper`` advances the rig with the exact ZOH propagators of each motor regime
over ``Ts / 2^k``, ``k = 0..levels`` (the grid of the stick-slip event search). They
are computed here once per plant and sample time:

- Taylor series of ``E(h) = exp(M h) - I`` at the finest level ``h = Ts / 2^levels``
  (``M = [[A, B], [0, 0]]``, the augmented matrix of the ZOH with inputs held), then
  the squarings ``E(2h) = 2 E(h) + E(h)^2`` level by level up to ``Ts``. Working with
  ``E`` rather than ``exp(M h)`` keeps the full relative accuracy of the small steps
  (within a few 1e-15 of scipy's ``expm`` at every level), and the 21 levels cost one
  series and 20 matrix products instead of 21 exponentials.
- ``plant_propagators`` keeps the last ``CACHE_SIZE`` results in an LRU keyed by a
  digest of the plant's continuous matrices, the sample time and the number of
  levels, so building the same plant again (or a plant differing only in friction,
  limits or outputs, which do not enter ``A`` and ``B``) does not recompute them.

``row_sums`` is the matrix-vector product both simulator paths use: each row summed
left to right, the order the compiled kernel repeats, so that the two paths agree to
the last bit (numpy's ``@`` leaves the order to BLAS).
"""

from __future__ import annotations

import hashlib
import threading
from collections import OrderedDict

import numpy as np

CACHE_SIZE = 64
"""Plants whose propagators are kept (about 45 kB each with 4 modes, 1.4 MB with 30)."""

Propagators = tuple[np.ndarray, np.ndarray]  # (Phi_k, Gamma_k), k = 0..levels

_CACHE: OrderedDict[bytes, tuple[Propagators, Propagators]] = OrderedDict()
_LOCK = threading.Lock()


def row_sums(matrix: np.ndarray, vector: np.ndarray) -> np.ndarray:
    """``matrix @ vector`` with each row's products summed left to right."""
    return np.cumsum(matrix * vector, axis=-1)[..., -1]


def dyadic_propagators(a: np.ndarray, b: np.ndarray, dt: float, levels: int) -> Propagators:
    """ZOH propagators ``(Phi_k, Gamma_k)`` of ``x' = A x + B u`` over ``dt / 2^k`` for ``k = 0..levels``."""
    n, m = b.shape
    top = np.hstack([a, b])  # the non-zero rows of M
    h = dt / 2.0**levels
    norm = float(np.abs(top).sum(axis=0).max())  # 1-norm of M
    extra = 0  # further halvings until |M h| <= 1/2, so the series converges fast
    while norm * h > 0.5:
        h *= 0.5
        extra += 1
    mh = top * h
    e = mh.copy()
    term = mh
    for order in range(2, 40):
        term = (term[:, :n] @ mh) / order  # top rows of (M h)^order / order!
        e += term
        if np.abs(term).max() <= 1e-18 * np.abs(e).max():
            break
    for _ in range(extra):
        e = 2.0 * e + e[:, :n] @ e
    phis = np.empty((levels + 1, n, n))
    gams = np.empty((levels + 1, n, m))
    eye = np.eye(n)
    for k in range(levels, -1, -1):
        phis[k] = e[:, :n] + eye
        gams[k] = e[:, n:]
        if k:
            e = 2.0 * e + e[:, :n] @ e
    phis.setflags(write=False)
    gams.setflags(write=False)
    return phis, gams


def matrices_digest(*arrays: np.ndarray | float | int) -> bytes:
    """A digest of the values (shape, dtype and bytes of arrays; ``repr`` of numbers)."""
    h = hashlib.blake2b(digest_size=20)
    for item in arrays:
        if isinstance(item, np.ndarray):
            arr = np.ascontiguousarray(item)
            h.update(f"{arr.dtype.str}{arr.shape}".encode())
            h.update(arr.tobytes())
        else:
            h.update(repr(item).encode())
        h.update(b"|")
    return h.digest()


def plant_propagators(
    slip: tuple[np.ndarray, np.ndarray], locked: tuple[np.ndarray, np.ndarray], dt: float, levels: int
) -> tuple[Propagators, Propagators]:
    """``(slipping, locked)`` dyadic propagators of the continuous ``(A, B)`` pairs, from the cache if there."""
    key = matrices_digest(*slip, *locked, float(dt), int(levels))
    with _LOCK:
        hit = _CACHE.get(key)
        if hit is not None:
            _CACHE.move_to_end(key)
            return hit
    value = (dyadic_propagators(*slip, dt, levels), dyadic_propagators(*locked, dt, levels))
    with _LOCK:
        _CACHE[key] = value
        while len(_CACHE) > CACHE_SIZE:
            _CACHE.popitem(last=False)
    return value


def clear_cache() -> None:
    """Forget the cached propagators (``flatten.clear_setup_cache`` also forgets the packed plants)."""
    with _LOCK:
        _CACHE.clear()
