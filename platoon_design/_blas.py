"""OpenBLAS on one thread for small dense linear algebra: :func:`one_thread`.

The package's one switch of the BLAS thread count. The barrier method
(:mod:`platoon_design._barrier`) makes a few hundred BLAS calls on ``k×k`` matrices
(``k ≤ 192``) per solve: too small to gain from threads, and on a loaded machine a threaded
call waits for its helper thread to be scheduled. ``benchmarks/bench_cyclic_barrier.py``
prints one barrier solve on one thread against the default thread count, in one process.
numpy and scipy each bundle their own OpenBLAS (``numpy.libs``, ``scipy.libs``); both are
set, and restored on exit. Where there is no bundled OpenBLAS (another BLAS) nothing changes.
"""

from __future__ import annotations

import contextlib
import ctypes
import glob
import os

__all__ = ["one_thread"]

#: ``(set_num_threads, get_num_threads)`` of every bundled OpenBLAS (``None``: not looked up)
_CONTROLS: list | None = None


def _controls() -> list:
    global _CONTROLS
    if _CONTROLS is not None:
        return _CONTROLS
    import numpy as np
    import scipy

    out = []
    for pkg in (np, scipy):
        libs = os.path.join(os.path.dirname(os.path.dirname(pkg.__file__)), pkg.__name__ + ".libs")
        for path in sorted(glob.glob(os.path.join(libs, "*openblas*"))):
            try:
                lib = ctypes.CDLL(path)
            except OSError:
                continue
            for prefix in ("scipy_openblas_", "openblas_"):
                for suffix in ("64_", ""):
                    try:
                        pair = (
                            getattr(lib, f"{prefix}set_num_threads{suffix}"),
                            getattr(lib, f"{prefix}get_num_threads{suffix}"),
                        )
                    except AttributeError:
                        continue
                    pair[1].restype = ctypes.c_int
                    out.append(pair)
                    break
                else:
                    continue
                break
    _CONTROLS = out
    return out


@contextlib.contextmanager
def one_thread():
    """Context manager: the bundled OpenBLAS libraries on one thread inside.

    Examples
    --------
    >>> import numpy as np
    >>> with one_thread():
    ...     float(np.linalg.eigvalsh(np.eye(3))[0])
    1.0
    """
    saved = []
    for set_n, get_n in _controls():
        try:
            saved.append((set_n, int(get_n())))
            set_n(1)
        except Exception:  # pragma: no cover - a BLAS without these entry points
            continue
    try:
        yield
    finally:
        for set_n, k in saved:
            set_n(k)
