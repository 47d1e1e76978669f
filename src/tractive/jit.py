"""numba for tractive's kernels: ``from ..jit import njit``, without scipy.linalg at start-up.

The first numba compilation or cache load in a process imports numba's array-math module
(``numba.np.arraymath``), which checks for BLAS by importing ``scipy.linalg`` when scipy is
installed: 0.3-0.6 s of a one-shot command's start-up on a 2-core machine, and tractive's
kernels call no BLAS (no ``np.dot``, no ``np.linalg``). So that module is imported here
once, with ``scipy.linalg`` hidden for the duration of that import alone, and numba's BLAS
flag is then set to what numba would have found by itself (scipy installed or not). Code
compiled later in the same process, tractive's or a user's own ``@njit`` with ``np.dot``,
behaves as without this: numba imports ``scipy.linalg`` when such code is first compiled.
"""

from __future__ import annotations

import importlib.util
import sys


class _HideScipyLinalg:
    """A meta-path finder that refuses ``scipy.linalg`` and its submodules."""

    def find_spec(self, name, path=None, target=None):
        if name == "scipy.linalg" or name.startswith("scipy.linalg."):
            raise ModuleNotFoundError(f"{name} hidden while numba starts", name=name)
        return None


def _import_numba_array_math() -> None:
    if "numba.np.arraymath" in sys.modules or "scipy.linalg" in sys.modules:
        return                       # already paid (or scipy.linalg already loaded: nothing to save)
    hide = _HideScipyLinalg()
    sys.meta_path.insert(0, hide)
    try:
        import numba.np.arraymath as arraymath
    finally:
        sys.meta_path.remove(hide)
    # numba's own answer: BLAS-backed inner products when scipy is there (imported when used)
    arraymath._HAVE_BLAS = importlib.util.find_spec("scipy") is not None


_import_numba_array_math()

from numba import njit  # noqa: E402

__all__ = ["njit"]
