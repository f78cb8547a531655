"""The compiled kernels behind `Belief.danger()` (docs/model.md#belief).

Kept apart from `habitat` so that importing the belief (the SITL, the file tools, the
pytest plugin) does not import numba; only computing a danger map does.

A cell's danger depends only on the states of the cells its kernel reaches (unknown,
empty, occupied, or off the grid) and on the prior q. The belief keeps, per cell near an
observation or the border, that pattern as a code of 2 bits per kernel offset, updated
locally when an observation comes; a danger map is then the value of each distinct
pattern at the current q (a few thousand patterns), scattered to the cells that have it.
"""

from __future__ import annotations

import numba
import numpy as np
import numpy.typing as npt

FloatMap = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]

OFF_GRID = 3  # pattern digit of an offset that falls off the grid (states -1, 0, 1 are 0, 1, 2)


@numba.njit(cache=True, nogil=True)
def pattern_codes(state: npt.NDArray[np.int8], dxs: IntArray, dys: IntArray,
                  cells: IntArray) -> IntArray:  # pragma: no cover - jit
    """Per flat cell i: sum over offsets o of digit(state[i - d_o]) << 2 o."""
    ny, nx = state.shape
    out = np.empty(len(cells), dtype=np.int64)
    for n in range(len(cells)):
        i = cells[n]
        y = i // nx
        x = i - y * nx
        code = 0
        for o in range(len(dxs)):
            jx = x - dxs[o]
            jy = y - dys[o]
            digit = OFF_GRID
            if 0 <= jx < nx and 0 <= jy < ny:
                digit = state[jy, jx] + 1
            code |= digit << (2 * o)
        out[n] = code
    return out


@numba.njit(cache=True, nogil=True)
def pattern_values(codes: IntArray, q: float, fs: float,
                   ks: npt.NDArray[np.float64]) -> FloatMap:  # pragma: no cover - jit
    """`danger_map`'s value for each pattern: the same operations in the same order (a =
    p_O * fs, factors in offset order, off-grid offsets skipped), so the same bits."""
    tab = np.empty(3)
    tab[0] = q * fs     # unknown
    tab[1] = 0.0 * fs   # empty
    tab[2] = 1.0 * fs   # occupied
    out = np.empty(len(codes))
    for n in range(len(codes)):
        code = codes[n]
        survive = 1.0
        for o in range(len(ks)):
            digit = (code >> (2 * o)) & 3
            if digit != OFF_GRID:
                survive *= 1.0 - ks[o] * tab[digit]
        out[n] = 1.0 - survive
    return out


@numba.njit(cache=True, nogil=True)
def scatter(out: FloatMap, idx: IntArray, ids: npt.NDArray[np.int32],
            values: FloatMap) -> None:  # pragma: no cover - jit
    """out.flat[idx[n]] = values[ids[n]]."""
    flat = out.ravel()
    for n in range(len(idx)):
        flat[idx[n]] = values[ids[n]]


class DangerPatterns:
    """The kernel patterns of the cells whose danger is not the all-unknown value (within
    the kernel's reach of the border or of an observed cell), kept up to date locally."""

    def __init__(self, state: npt.NDArray[np.int8], dxs: IntArray, dys: IntArray) -> None:
        self.dxs, self.dys = dxs, dys
        self.reach = int(max([0, *np.abs(dxs).tolist(), *np.abs(dys).tolist()]))
        ny, nx = state.shape
        r = self.reach
        self.pos = np.full(ny * nx, -1, dtype=np.int32)  # index in idx, -1: not special
        border = np.zeros((ny, nx), dtype=bool)
        border[:r, :] = border[ny - r:, :] = True
        border[:, :r] = border[:, nx - r:] = True
        self.idx = np.zeros(0, dtype=np.int64)
        self.ids = np.zeros(0, dtype=np.int32)
        self._index: dict[int, int] = {}
        self.codes = np.zeros(0, dtype=np.int64)  # the distinct patterns, by id
        self._add(state, np.flatnonzero(border))
        ys, xs = np.nonzero(state != -1)
        self.update(state, xs.astype(np.int64), ys.astype(np.int64))

    def _add(self, state: npt.NDArray[np.int8], cells: IntArray) -> None:
        """(Re)code `cells` (distinct flat indices), adding the new ones to the index."""
        if len(cells) == 0:
            return
        new = cells[self.pos[cells] < 0]
        if len(new):
            self.pos[new] = np.arange(len(self.idx), len(self.idx) + len(new), dtype=np.int32)
            self.idx = np.concatenate([self.idx, new])
            self.ids = np.concatenate([self.ids, np.zeros(len(new), dtype=np.int32)])
        uniq, inv = np.unique(pattern_codes(state, self.dxs, self.dys, cells),
                              return_inverse=True)
        n0 = len(self._index)
        ids = np.array([self._index.setdefault(c, len(self._index)) for c in uniq.tolist()],
                       dtype=np.int32)
        if len(self._index) > n0:
            self.codes = np.fromiter(self._index.keys(), dtype=np.int64, count=len(self._index))
        self.ids[self.pos[cells]] = ids[inv.ravel()]

    def update(self, state: npt.NDArray[np.int8], xs: IntArray, ys: IntArray) -> None:
        """The cells observed at (xs, ys) changed state: recode every cell they reach."""
        if len(xs) == 0:
            return
        ny, nx = state.shape
        d = np.arange(-self.reach, self.reach + 1)
        cy = np.clip(ys[:, None, None] + d[None, :, None], 0, ny - 1)
        cx = np.clip(xs[:, None, None] + d[None, None, :], 0, nx - 1)
        self._add(state, np.unique((cy * nx + cx).ravel()))

    def fill(self, out: FloatMap, q: float, fs: float, ks: npt.NDArray[np.float64]) -> None:
        """Write the danger of every special cell into `out` (the others are untouched)."""
        scatter(out, self.idx, self.ids, pattern_values(self.codes, q, fs, ks))


__all__ = ["OFF_GRID", "DangerPatterns", "pattern_codes", "pattern_values", "scatter"]
