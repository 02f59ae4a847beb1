"""Keep numpy's BLAS single-threaded for the controller's small matrices.

On a loaded 2-core machine OpenBLAS's worker threads turn a 0.1 ms product of 100 x 100
matrices into tens of milliseconds. Setting OPENBLAS_NUM_THREADS only works before numpy
loads, so this calls the library's own setter through ctypes when it can be found.
"""

from __future__ import annotations

import ctypes
import glob
import os

import numpy as np

_SETTERS = ("scipy_openblas_set_num_threads64_", "scipy_openblas_set_num_threads", "openblas_set_num_threads64_",
            "openblas_set_num_threads")


def limit_blas_threads(threads: int = 1) -> bool:
    """Limit numpy's OpenBLAS to ``threads`` threads; False when no OpenBLAS setter was found."""
    folder = os.path.dirname(np.__file__) + ".libs"
    for path in glob.glob(os.path.join(folder, "*openblas*")):
        try:
            lib = ctypes.CDLL(path)
        except OSError:
            continue
        for name in _SETTERS:
            setter = getattr(lib, name, None)
            if setter is not None:
                setter(ctypes.c_int(threads))
                return True
    return False
