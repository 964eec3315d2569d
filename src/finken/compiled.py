"""How finken's compiled kernels are built (numba), in one place.

Cached on disk, IEEE division (``inf`` on x / 0 instead of an exception) and no
fast-math: the kernels must give the same bits as the numpy and Python code they
replace, so no reassociation and no fused multiply-adds.
"""

from __future__ import annotations

import numba

__all__ = ["kernel", "parallel_kernel", "small_kernel"]

#: A compiled function.
kernel = numba.njit(cache=True, error_model="numpy")
#: A small scalar function called in hot loops: inlined into the caller (numba does not
#: inline one compiled function into another by itself).
small_kernel = numba.njit(cache=True, error_model="numpy", inline="always")
#: The same loop compiled with ``numba.prange`` running on several threads.
parallel_kernel = numba.njit(cache=True, error_model="numpy", parallel=True)
