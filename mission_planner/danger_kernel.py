"""The compiled kernel behind `Belief.danger()` (docs/model.md#belief).

Kept apart from `habitat` so that importing the belief (the SITL, the file tools, the
pytest plugin) does not import numba; only computing a danger map does.
"""

from __future__ import annotations

import numba
import numpy as np
import numpy.typing as npt

FloatMap = npt.NDArray[np.float64]


@numba.njit(cache=True, nogil=True)
def belief_danger(state: npt.NDArray[np.int8], q: float, fs: float, dxs: npt.NDArray[np.int64],
                   dys: npt.NDArray[np.int64], ks: npt.NDArray[np.float64],
                   idx: npt.NDArray[np.int64], out: FloatMap) -> None:  # pragma: no cover
    """`danger_map` of a belief at the flat cells `idx` of `out`: the same operations in
    the same order, so the same numbers to the bit (a = p_O * fs, factors in offset order)."""
    ny, nx = state.shape
    a_unk = q * fs
    a_occ = 1.0 * fs
    a_emp = 0.0 * fs
    flat = out.ravel()
    for i in idx:
        y = i // nx
        x = i - y * nx
        survive = 1.0
        for o in range(len(ks)):
            jx = x - dxs[o]
            jy = y - dys[o]
            if 0 <= jx < nx and 0 <= jy < ny:
                st = state[jy, jx]
                a = a_unk if st == -1 else (a_occ if st == 1 else a_emp)
                survive *= 1.0 - ks[o] * a
        flat[i] = 1.0 - survive


__all__ = ["belief_danger"]
