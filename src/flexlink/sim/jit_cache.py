"""Is the compiled kernel in numba's cache? A notice before the first, slow compile.

numba keeps the machine code of every ``cache=True`` function in an index file
(``<module>.<function>-<line>.py<version>.nbi``) plus data files, in the first writable
of: ``$NUMBA_CACHE_DIR``, the ``__pycache__`` directory next to ``kernel.py``, or a
user-wide cache directory (docs/performance.md). An entry is used when the numba
version, the source file's modification time and size, the argument types and the CPU
(model and features) all match; otherwise the function is compiled again.

The numerical core prints nothing: a program that wants a line while the kernel
compiles (the CLI does) registers a callback with ``set_compile_notice``; it is called
at most once per entry point and process, and only when the cache has no machine code
for this CPU. numba is imported only when a kernel is about to run.
"""

from __future__ import annotations

import threading
from collections.abc import Callable

COMPILE_SECONDS = {"run_case": 10, "run_cases": 15}
"""About how long a cold compile takes [s] (6.6-11 s and 16-28 s of CPU measured by ``bench/run.py``; the batch
kernel includes the single-run one)."""

WHAT = {"run_case": "the simulation kernel", "run_cases": "the batch kernel"}

_notice: Callable[[str], object] | None = None
_checked: set[str] = set()
_lock = threading.Lock()


def set_compile_notice(callback: Callable[[str], object] | None) -> None:
    """Call ``callback(message)`` before a cold compile of a kernel entry point (``None``: never)."""
    global _notice
    _notice = callback


def compile_message(entry: str) -> str:
    """The one-line notice for entry point ``entry`` (``"run_case"`` or ``"run_cases"``)."""
    return f"compiling {WHAT[entry]}, once per install, about {COMPILE_SECONDS[entry]} s"


def is_cached(entry: str) -> bool:
    """Whether ``kernel.<entry>`` is compiled in this process or has machine code for this CPU in the cache."""
    from flexlink.sim import kernel

    dispatcher = getattr(kernel, entry)
    if dispatcher.signatures:
        return True
    try:
        cache = dispatcher._cache
        index = cache._cache_file._load_index()  # {} when missing, stale or from another numba
        magic = dispatcher.targetctx.codegen().magic_tuple()
        return any(key[1] == magic for key in index)
    except Exception:  # numba internals moved: say nothing rather than something wrong
        return True


def before_kernel(entry: str) -> None:
    """Give the compile notice if ``kernel.<entry>`` is about to be compiled (once per process)."""
    callback = _notice
    if callback is None:
        return
    with _lock:
        if entry in _checked:
            return
        _checked.add(entry)
    if not is_cached(entry):
        callback(compile_message(entry))
