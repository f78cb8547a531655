"""Least-cost paths over the 8-connected grid with the edge cost of eq. 5 (docs/model.md#edge-cost).

C(m, n) = step * d(m, n) + node_cost[n], with step = (1 - w) * psi and
node_cost = w * P_s (linear) or w * -ln(1 - P_s) (survival).

Two searches, compiled with numba (cached on disk, so the JIT cost is paid once per machine):
- `astar`: exact single-pair A* with the admissible, consistent heuristic
  step * octile(n, goal) (docs/model.md#edge-cost);
- `GoalTree`: a Dijkstra rooted at the goal over reversed edges, which gives the least-cost
  path to that goal from every cell it settles: one search serves every UAV heading to the
  same goal (the w sweep of docs/model.md#time-bound for a whole fleet). It stops once all
  requested starts are settled.

Costs are lexicographic: (cost, then length). Ties are broken by a rule that depends only on
the final labels, never on the order cells are processed in: among neighbours offering the
same least (cost, length), a cell's successor (goal tree) or parent (A*) is the one with the
lowest flat index y * nx + x. The tie on length matters at w = 1, where zero-danger cells
make long detours as cheap as direct routes; the index rule matters at w = 0, where many
shortest paths tie exactly. Every cell's label is the lexicographic minimum over neighbours
that are all final before it (their (dist, length) is strictly smaller), so a goal tree's
paths are a function of (ncost, step, goal) alone: a UAV's path is the same whether it is
planned alone or with the fleet, and whichever queue discipline (`method`) the tree used.

Implementation (single-threaded): the grid is padded with a one-cell border that looks
settled, so neighbours are flat offsets without bounds checks; dist and length are
interleaved in one float64 array, a settled cell stores its length negated; successors are
one direction byte per cell. The goal tree's queue is a ring of buckets of width just under
the least positive edge cost (chunked FIFO lists; Dial's algorithm with real-valued
buckets): no cell can be improved from its own bucket, so every cell of the current bucket
is final and the bucket is drained first-in first-out, without a heap. Cells whose cheapest
out-edge is below the width (zero danger at w = 1) mark their bucket "hot", and a hot bucket
is drained through a binary heap keyed (dist, length, index), which is exact for any width;
width = inf makes the whole search one heap Dijkstra (`method="heap"`).

`tree_walks` may direct the tree toward its start (docs/model.md, "Directed goal tree"):
buckets keyed by dist + h, h = (1 - 1e-6) * step * octile to the start, a consistent
heuristic, so keys never decrease along a path. The buckets are one step wide and
label-correcting (`_directed_run`): a cell improved by a later cell of the bucket being
drained is queued there again and settled again, and the search stops when a bucket is
emptied with the start settled. Every cell whose key is no larger is final by then (the
cells its label and its tie depend on have keys no larger), so the labels, and the paths,
are those of the plain tree. Without a mask a search is also lazy: node costs are read
from the source map when a cell is reached, the labels are inf on entry and the ones set
are listed and put back afterwards, so nothing of the window's size is written.
"""

from __future__ import annotations

import logging
import math
import os
import time
import weakref
from collections.abc import Sequence
from dataclasses import dataclass

import numba
import numpy as np
import numpy.typing as npt

from mission_planner.scenario import Cell

log = logging.getLogger(__name__)

SQRT2 = math.sqrt(2.0)
SURVIVAL_CLAMP = 1.0 - 1e-12

FloatMap = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]
ByteArray = npt.NDArray[np.int8]

# neighbour order (dx, dy): fixed (the tie rule itself is by cell index, not by this order)
_DX = np.array([1, 0, -1, 0, 1, -1, -1, 1], dtype=np.int64)
_DY = np.array([0, 1, 0, -1, 1, 1, -1, -1], dtype=np.int64)
_DD = np.array([1.0, 1.0, 1.0, 1.0, SQRT2, SQRT2, SQRT2, SQRT2], dtype=np.float64)

MAX_BUCKET_SLOTS = 1 << 18  # largest edge cost / bucket width: bounds the ring of buckets
_FIFO_MARGIN = 1e-7      # width = least edge cost * (1 - margin): room for rounding
_CHUNK = 64              # entries per chunk of a bucket's FIFO list
_TAGMASK = (1 << 30) - 1  # bucket numbers are stored modulo 2**30 (ring spans < 2**19)

_UNSEEN = -1
_DONE = -2


def octile(a: Cell, b: Cell) -> float:
    """Length of the shortest 8-connected path between two cells, in cell units."""
    dx, dy = abs(a[0] - b[0]), abs(a[1] - b[1])
    return (SQRT2 - 1.0) * min(dx, dy) + max(dx, dy)


def node_costs(danger: FloatMap, w: float, mode: str = "linear") -> FloatMap:
    """w * P_s (linear, eq. 5) or w * -ln(1 - P_s) (survival), per entered cell."""
    if mode == "linear":
        return np.ascontiguousarray(w * danger, dtype=np.float64)
    if mode == "survival":
        p = np.minimum(danger, SURVIVAL_CLAMP)
        return np.ascontiguousarray(w * -np.log1p(-p), dtype=np.float64)
    raise ValueError(f"unknown cost mode {mode!r}")


# ----------------------------------------------------------------------------- helpers
# pragma: no cover below: numba-compiled bodies are invisible to coverage.


@numba.njit(cache=True, nogil=True)
def _deltas(pw: int) -> IntArray:  # pragma: no cover - jit
    out = np.empty(8, dtype=np.int64)
    for k in range(8):
        out[k] = _DY[k] * pw + _DX[k]
    return out


@numba.njit(cache=True, nogil=True)
def _pad(ncost: FloatMap, nx: int, ny: int) -> FloatMap:  # pragma: no cover - jit
    """Flat (ny + 2) x (nx + 2) copy with a zero border (border cells are never entered)."""
    pw = nx + 2
    out = np.zeros((ny + 2) * pw)
    for y in range(ny):
        row = (y + 1) * pw + 1
        src = y * nx
        for x in range(nx):
            out[row + x] = ncost[src + x]
    return out


@numba.njit(cache=True, nogil=True)
def _fresh_state(nx: int,
                 ny: int) -> tuple[FloatMap, npt.NDArray[np.int32], ByteArray]:  # pragma: no cover
    """dist/length interleaved (inf), state (unseen; border settled), successor (-1)."""
    pw, ph = nx + 2, ny + 2
    p = pw * ph
    dl = np.full(2 * p, np.inf)
    tag = np.full(p, _UNSEEN, dtype=np.int32)
    for x in range(pw):
        tag[x] = _DONE
        tag[(ph - 1) * pw + x] = _DONE
    for y in range(ph):
        tag[y * pw] = _DONE
        tag[y * pw + pw - 1] = _DONE
    succ = np.full(p, -1, dtype=np.int8)
    return dl, tag, succ


@numba.njit(cache=True, nogil=True)
def _range3(flat: FloatMap) -> tuple[float, float, float]:  # pragma: no cover - jit
    """(min, max, least positive) in one pass; max is NaN if any value is."""
    lo = np.inf
    hi = -np.inf
    pos = np.inf
    tot = 0.0
    for c in flat:
        lo = min(lo, c)
        hi = max(hi, c)
        if c > 0.0 and c < pos:
            pos = c
        tot += c
    if tot != tot:
        hi = np.nan
    return lo, hi, pos


@numba.njit(cache=True, nogil=True, inline="always")
def _key_less(a1: float, a2: float, ai: int, b1: float, b2: float,
              bi: int) -> bool:  # pragma: no cover - jit
    if a1 != b1:
        return a1 < b1
    if a2 != b2:
        return a2 < b2
    return ai < bi


@numba.njit(cache=True, nogil=True)
def _hpush(k1: FloatMap, k2: FloatMap, ids: IntArray, size: int, a: float, b: float,
           i: int) -> int:  # pragma: no cover - jit
    """Push (a, b, i) on a binary min-heap with room for it; returns the new size."""
    j = size
    while j > 0:
        par = (j - 1) >> 1
        if _key_less(a, b, i, k1[par], k2[par], ids[par]):
            k1[j] = k1[par]
            k2[j] = k2[par]
            ids[j] = ids[par]
            j = par
        else:
            break
    k1[j] = a
    k2[j] = b
    ids[j] = i
    return size + 1


@numba.njit(cache=True, nogil=True)
def _hpop(k1: FloatMap, k2: FloatMap, ids: IntArray, size: int) -> int:  # pragma: no cover
    """Remove the top (read it before calling); returns the new size."""
    size -= 1
    if size == 0:
        return 0
    a, b, i = k1[size], k2[size], ids[size]
    j = 0
    while True:
        c = 2 * j + 1
        if c >= size:
            break
        r = c + 1
        if r < size and _key_less(k1[r], k2[r], ids[r], k1[c], k2[c], ids[c]):
            c = r
        if _key_less(k1[c], k2[c], ids[c], a, b, i):
            k1[j] = k1[c]
            k2[j] = k2[c]
            ids[j] = ids[c]
            j = c
        else:
            break
    k1[j] = a
    k2[j] = b
    ids[j] = i
    return size


# ----------------------------------------------------------------------------- A*


@numba.njit(cache=True, nogil=True)
def _astar_kernel(nx: int, ny: int, flat: FloatMap, step: float, start: int, goal: int,
                  cap: int) -> tuple[IntArray, float, float, int]:  # pragma: no cover - jit
    pw = nx + 2
    nc = _pad(flat, nx, ny)
    dl, tag, succ = _fresh_state(nx, ny)
    dlt = _deltas(pw)
    r2 = math.sqrt(2.0) - 1.0
    sx, sy = start % nx, start // nx
    gx, gy = goal % nx, goal // nx
    s = (sy + 1) * pw + sx + 1
    g = (gy + 1) * pw + gx + 1
    k1 = np.empty(cap)
    k2 = np.empty(cap)
    ids = np.empty(cap, dtype=np.int64)
    dl[2 * s] = 0.0
    dl[2 * s + 1] = 0.0
    ax, ay = abs(sx - gx), abs(sy - gy)
    h = r2 * min(ax, ay) + max(ax, ay)
    size = _hpush(k1, k2, ids, 0, step * h, h, s)
    expanded = 0
    reached = False
    gf = gl = 0.0
    while size > 0:
        if cap - size < 8:
            return np.empty(0, dtype=np.int64), 0.0, 0.0, -1  # overflow: rerun with more room
        top1, top2 = k1[0], k2[0]
        if reached and (top1 != gf or top2 != gl):
            break  # every cell keyed like the goal is expanded: its parent is final
        cur = ids[0]
        size = _hpop(k1, k2, ids, size)
        if tag[cur] == _DONE:
            continue  # an older, worse entry of a closed cell
        tag[cur] = _DONE
        expanded += 1
        if cur == g:
            reached = True
            gf, gl = top1, top2
            continue
        cyp = cur // pw
        cx, cy = cur - cyp * pw - 1, cyp - 1
        gc, lc = dl[2 * cur], dl[2 * cur + 1]
        for k in range(8):
            m = cur + dlt[k]
            cand = gc + step * _DD[k] + nc[m]
            clen = lc + _DD[k]
            d0 = dl[2 * m]
            l0 = dl[2 * m + 1]
            if tag[m] == _DONE:
                # a closed cell keeps its label, but an equal offer may still give it a
                # lower-index parent (parents strictly shorten the length: no cycle)
                if cand == d0 and clen == l0 and cur < m - dlt[succ[m]]:
                    succ[m] = k
                continue
            if cand < d0 or (cand == d0 and clen < l0):
                dl[2 * m] = cand
                dl[2 * m + 1] = clen
                succ[m] = k
                ax, ay = abs(cx + _DX[k] - gx), abs(cy + _DY[k] - gy)
                h = r2 * min(ax, ay) + max(ax, ay)
                size = _hpush(k1, k2, ids, size, cand + step * h, clen + h, m)
            elif cand == d0 and clen == l0 and cur < m - dlt[succ[m]]:
                succ[m] = k  # same (cost, length): the lower-index parent wins
    # walk back from the goal along the parents (succ[m] = k means parent = m - delta[k])
    count = 1
    node = g
    while node != s:
        node -= dlt[succ[node]]
        count += 1
    path = np.empty(count, dtype=np.int64)
    node = g
    for i in range(count - 1, -1, -1):
        yp = node // pw
        path[i] = (yp - 1) * nx + (node - yp * pw - 1)
        if i > 0:
            node -= dlt[succ[node]]
    return path, dl[2 * g], dl[2 * g + 1], expanded


# ----------------------------------------------------------------------------- goal tree
# Queue modes of `_tree_kernel`:
_FIFO = 0      # every bucket drained first-in first-out (no cheap cell exists)
_FIFO_HOT = 1  # FIFO, except buckets holding a cheap cell ("hot"), drained through the heap
_HEAPED = 2    # every bucket drained through the heap (width = inf: plain heap Dijkstra)

# Kernels never reallocate inside their loops (numba makes a loop that may rebind an array
# several times slower); they report OVERFLOW instead and are rerun with more room.
_OK = 0
_OVERFLOW = 1


@numba.njit(cache=True, nogil=True)
def _clean(dl: FloatMap, nx: int, ny: int) -> None:  # pragma: no cover - jit
    """The state a lazy search needs on entry: inf, the border settled at -1."""
    pw, ph = nx + 2, ny + 2
    dl[:2 * pw * ph] = np.inf
    for x in range(pw):
        for c in (x, (ph - 1) * pw + x):
            dl[2 * c] = -1.0
            dl[2 * c + 1] = -1.0
    for y in range(ph):
        for c in (y * pw, y * pw + pw - 1):
            dl[2 * c] = -1.0
            dl[2 * c + 1] = -1.0


@numba.njit(cache=True, nogil=True)
def _tree_state(nx: int, ny: int) -> FloatMap:  # pragma: no cover - jit
    """Interleaved (dist, length), inf; border cells: settled (length < 0) at dist -1."""
    dl = np.empty(2 * (nx + 2) * (ny + 2))
    _clean(dl, nx, ny)
    return dl


@numba.njit(cache=True, nogil=True)
def _prepare(src: FloatMap, ox: int, oy: int, ny: int, nx: int, factor: float,
             sec_src: FloatMap, has_sec: bool, allowed: npt.NDArray[np.bool_], has_mask: bool,
             step: float, nc: FloatMap, snc: FloatMap,
             dl: FloatMap) -> tuple[float, float, float]:  # pragma: no cover - jit
    """One pass over the (ny, nx) window at (ox, oy) of src and sec_src (same shape) into a
    search's padded arrays: node costs nc = factor * src (the same operation as
    `node_costs`' w * P_s), the second key's costs snc = sec_src, and dl = inf, with the
    border and the cells not allowed settled at dist -1 (never entered).

    With a mask, only the allowed cells and the cells next to them are written (row by
    row, between the allowed extents of the row and its two neighbours, one cell wider):
    a search reads nothing else. Returns (min, max, least c with c + step > 0) of
    factor * src over the allowed cells (the others are never entered)."""
    pw, ph = nx + 2, ny + 2
    first = np.zeros(ny + 2, dtype=np.int64)   # per padded row: allowed x extent
    last = np.full(ny + 2, -1, dtype=np.int64)
    first[0] = first[ny + 1] = nx
    for y in range(ny):
        if not has_mask:
            first[y + 1] = 0
            last[y + 1] = nx - 1
            continue
        f = nx
        lx = -1
        for x in range(nx):
            if allowed[y, x]:
                f = x
                break
        for x in range(nx - 1, f - 1, -1):
            if allowed[y, x]:
                lx = x
                break
        first[y + 1] = f
        last[y + 1] = lx
    for x in range(pw):
        for c in (x, (ph - 1) * pw + x):
            dl[2 * c] = -1.0
            dl[2 * c + 1] = -1.0
    lo = np.inf
    hi = -np.inf
    pos = np.inf
    nan = False
    for y in range(ny):
        row = (y + 1) * pw
        for c in (row, row + pw - 1):
            dl[2 * c] = -1.0
            dl[2 * c + 1] = -1.0
        a = min(first[y], first[y + 1], first[y + 2]) - 1
        b = max(last[y], last[y + 1], last[y + 2]) + 1
        a = max(a, 0)
        b = min(b, nx - 1)
        for x in range(a, b + 1):
            c = row + x + 1
            if has_mask and not allowed[y, x]:
                dl[2 * c] = -1.0
                dl[2 * c + 1] = -1.0
                continue
            v = factor * src[oy + y, ox + x]
            nc[c] = v
            if has_sec:
                snc[c] = sec_src[oy + y, ox + x]
            if v != v:
                nan = True
            lo = min(lo, v)
            hi = max(hi, v)
            if v + step > 0.0 and v < pos:
                pos = v
            dl[2 * c] = np.inf
            dl[2 * c + 1] = np.inf
    if nan:
        hi = np.nan
    if lo + step > 0.0:
        pos = lo
    return lo, hi, pos


@numba.njit(cache=True, nogil=True, inline="always")
def _h_one(x: int, y: int, tx: int, ty: int, hs: float) -> float:  # pragma: no cover - jit
    """hs * the octile distance from (x, y) to the target (tx, ty) (padded coordinates)."""
    dx = abs(x - tx)
    dy = abs(y - ty)
    return hs * (max(dx, dy) + (SQRT2 - 1.0) * min(dx, dy))


@numba.njit(cache=True, nogil=True, inline="always")
def _col_row(c: int, pw: int, inv_pw: float) -> tuple[int, int]:  # pragma: no cover - jit
    """(x, y) of padded cell c: the row by a float product (an integer division costs more
    in the search's inner loop), corrected by one where it rounds the wrong way."""
    y = int(c * inv_pw)
    x = c - y * pw
    if x < 0:
        y -= 1
        x += pw
    elif x >= pw:
        y += 1
        x -= pw
    return x, y


@numba.njit(cache=True, nogil=True, inline="always")
def _node_cost(nc: FloatMap, c: int, lazy: bool, src: FloatMap, factor: float,
               si: int) -> float:  # pragma: no cover - jit
    return factor * src[si] if lazy else nc[c]


@numba.njit(cache=True, nogil=True)
def _reset(dl: FloatMap, touched: npt.NDArray[np.int32], n: int) -> None:  # pragma: no cover
    """Labels back to inf where a lazy search set them (its workspace is clean again)."""
    for i in range(n):
        c = touched[i]
        dl[2 * c] = np.inf
        dl[2 * c + 1] = np.inf


@numba.njit(cache=True, nogil=True)
def _mark_targets(targets: IntArray, want: npt.NDArray[np.uint8], nx: int,
                  value: int) -> int:  # pragma: no cover - jit
    """want[padded target] = value for every target; returns how many distinct ones."""
    pw = nx + 2
    n = 0
    for t in targets:
        tp = (t // nx + 1) * pw + t % nx + 1
        if want[tp] != value:
            want[tp] = value
            n += 1
    return n


@numba.njit(cache=True, nogil=True)
def _ring(nslots: int, cnext: npt.NDArray[np.int32], ent: npt.NDArray[np.int32], first: int,
          slot: int) -> tuple[npt.NDArray[np.int32], npt.NDArray[np.int32],
                              npt.NDArray[np.int32], int]:  # pragma: no cover - jit
    """A ring of nslots FIFO lists (head chunk, tail chunk, fill of the tail) holding cell
    `first` alone, in `slot` (chunk 0); every other chunk of the pool on the free list
    (cnext), whose head is returned last."""
    for c in range(len(cnext) - 1):
        cnext[c] = c + 1
    cnext[len(cnext) - 1] = -1
    free = cnext[0]
    cnext[0] = -1
    ent[0] = first
    head = np.full(nslots, -1, dtype=np.int32)
    tail = np.full(nslots, -1, dtype=np.int32)
    fill = np.zeros(nslots, dtype=np.int32)
    head[slot] = 0
    tail[slot] = 0
    fill[slot] = 1
    return head, tail, fill, free


@numba.njit(cache=True, nogil=True)
def _root(goal: int, nx: int, dl: FloatMap, touched: npt.NDArray[np.int32],
          lazy: bool) -> tuple[int, int]:  # pragma: no cover - jit
    """The goal's padded index, labelled (0, 0); listed as set when lazy. Returns it and
    the number of labels listed."""
    g = (goal // nx + 1) * (nx + 2) + goal % nx + 1
    dl[2 * g] = 0.0
    dl[2 * g + 1] = 0.0
    if lazy:
        touched[0] = g
        return g, 1
    return g, 0


@numba.njit(cache=True, nogil=True)
def _tree_run(nx: int, ny: int, nc: FloatMap, snc: FloatMap, sec_fac: float, dl: FloatMap,
              succ: ByteArray, want: npt.NDArray[np.uint8], step: float, goal: int,
              targets: IntArray, width: float, nslots: int, mode: int, cheap: float,
              ent: npt.NDArray[np.int32], cnext: npt.NDArray[np.int32], k1: FloatMap,
              k2: FloatMap, ids: IntArray, lazy: bool, src: FloatMap, sec_src: FloatMap,
              has_sec: bool,
              factor: float, ox: int, oy: int, snx: int,
              touched: npt.NDArray[np.int32]) -> tuple[int, int, int]:  # pragma: no cover
    # The search proper, over arrays prepared by `_prepare` (or `_tree_kernel`) and owned
    # by the caller: nothing of the grid's size is allocated here. `want` is all zero on
    # entry and on return; succ needs no initial value (read only where a label was set).
    # A cell is settled when its length is stored negated (-0.0 for the goal, which no
    # relaxation can improve anyway). An entry of a bucket is stale exactly when its cell is
    # settled: improvements only move a cell to an earlier bucket, drained before. Indices
    # are cast to uint64 in the hot loops: numba then skips its negative-index wraparound.
    # The second key is the length plus sec_fac * snc[entered cell] (sec_fac = 0: the
    # length alone). Blocked cells look like the border: settled, never entered.
    pw = nx + 2
    dlt = _deltas(pw)
    sd = np.empty(8)
    for k in range(8):
        sd[k] = step * _DD[k]
    remaining = _mark_targets(targets, want, nx, 1)
    inv = 0.0 if width == np.inf else 1.0 / width
    inv_pw = 1.0 / pw
    cx = cy = 0
    # lazy: dl is inf but on the border (-1) on entry, node costs are read from the source
    # grid (flat, rows of snx, the window at (ox, oy)) and every cell whose label is set is
    # listed in `touched`, for the caller to reset
    sx0 = ox - 1 - snx * (1 - oy)  # source index of padded cell (cx, cy): sx0 + cy*snx + cx
    mask = nslots - 1
    check = mode == _FIFO_HOT
    # bucket ring: each slot a FIFO list of chunks from one pool (cnext doubles as free list)
    ch = _CHUNK
    heap_cap = len(k1)
    hot = np.zeros(nslots, dtype=np.uint8)
    # heap that drains a bucket whose cells may improve each other
    hsize = 0
    g, nt = _root(goal, nx, dl, touched, lazy)
    curb = 0
    s0 = curb & mask
    head, tail, fill, free = _ring(nslots, cnext, ent, g, s0)
    nfree = len(cnext) - 1
    if check and _node_cost(nc, g, lazy, src, factor, sx0 + (goal // nx + 1) * snx
                            + goal % nx + 1) + step < cheap:
        hot[s0] = 1
    queued = 1
    settled = 0
    status = _OK
    stop = False
    while queued > 0 and not stop:
        s = curb & mask
        c = head[s]
        if c == -1:
            curb += 1
            continue
        last = tail[s]
        lastfill = fill[s]
        head[s] = -1
        tail[s] = -1
        fill[s] = 0
        heaped = mode == _HEAPED or hot[s] != 0
        hot[s] = 0
        while c != -1:  # walk the bucket's chunks
            cnt = lastfill if c == last else ch
            for j in range(cnt):
                cur = ent[np.uint64(c * ch + j)]
                queued -= 1
                lc = dl[np.uint64(2 * cur + 1)]
                if lc < 0.0:
                    continue  # stale
                if heaped:
                    if hsize == heap_cap:
                        status = _OVERFLOW
                        stop = True
                        break
                    hsize = _hpush(k1, k2, ids, hsize, dl[2 * cur], lc, cur)
                    continue
                if nfree < 8:
                    status = _OVERFLOW  # no room for this cell's pushes
                    stop = True
                    break
                # FIFO: cur is final (every cell that could improve it is in an earlier bucket)
                dl[np.uint64(2 * cur + 1)] = -lc
                settled += 1
                if want[np.uint64(cur)]:
                    remaining -= 1
                    if remaining == 0:
                        stop = True
                        break
                if lazy:
                    cx, cy = _col_row(cur, pw, inv_pw)
                    si = sx0 + cy * snx + cx
                    base = dl[np.uint64(2 * cur)] + factor * src[np.uint64(si)]
                    sbase = lc + sec_src[np.uint64(si)] if has_sec else lc
                else:
                    base = dl[np.uint64(2 * cur)] + nc[np.uint64(cur)]  # m -> cur enters cur
                    sbase = lc + sec_fac * snc[np.uint64(cur)]
                for k in range(8):
                    # no test for settled neighbours: their dist is at most dist[cur] < cand
                    # and their length is negative, so neither branch below can fire
                    m = cur + dlt[k]
                    i0 = np.uint64(2 * m)
                    i1 = np.uint64(2 * m + 1)
                    cand = base + sd[k]
                    d0 = dl[i0]
                    if cand > d0:
                        continue
                    clen = sbase + _DD[k]
                    l0 = dl[i1]
                    if cand < d0 or clen < l0:
                        dl[i0] = cand
                        dl[i1] = clen
                        succ[np.uint64(m)] = k
                        b = int(cand * inv)
                        if d0 < np.inf:
                            if int(d0 * inv) == b:
                                continue  # already queued in that bucket
                        elif lazy:
                            touched[nt] = m
                            nt += 1
                        if b <= curb:
                            b = curb + 1  # rounding guard: never into the bucket being drained
                        s2 = np.uint64(b & mask)
                        if check and _node_cost(nc, m, lazy, src, factor, sx0 + (cy + _DY[k])
                                                * snx + cx + _DX[k]) + step < cheap:
                            hot[s2] = 1
                        t2 = tail[s2]
                        f2 = fill[s2]
                        if t2 == -1 or f2 == ch:  # open a chunk (inlined: calls cost here)
                            c2 = free
                            free = cnext[c2]
                            nfree -= 1
                            cnext[c2] = -1
                            if t2 == -1:
                                head[s2] = c2
                            else:
                                cnext[t2] = c2
                            tail[s2] = c2
                            t2 = c2
                            f2 = 0
                        ent[np.uint64(t2 * ch + f2)] = m
                        fill[s2] = f2 + 1
                        queued += 1
                    elif clen == l0 and cur < m - dlt[succ[m]]:
                        succ[m] = k  # same (cost, length): the lower-index successor wins
            nxt = cnext[c]
            cnext[c] = free
            free = c
            nfree += 1
            c = nxt
            if stop:
                break
        if stop:
            break
        # heap drain of this bucket: exact Dijkstra order (dist, length, index)
        while hsize > 0:
            if nfree < 8 or heap_cap - hsize < 8:
                status = _OVERFLOW
                stop = True
                break
            cur = ids[0]
            hsize = _hpop(k1, k2, ids, hsize)
            lc = dl[2 * cur + 1]
            if lc < 0.0:
                continue  # an older, worse entry
            dl[2 * cur + 1] = -lc
            settled += 1
            if want[cur]:
                remaining -= 1
                if remaining == 0:
                    stop = True
                    break
            if lazy:
                cx, cy = _col_row(cur, pw, inv_pw)
                si = sx0 + cy * snx + cx
                base = dl[2 * cur] + factor * src[si]
                sbase = lc + sec_src[si] if has_sec else lc
            else:
                base = dl[2 * cur] + nc[cur]
                sbase = lc + sec_fac * snc[cur]
            for k in range(8):
                m = cur + dlt[k]
                cand = base + sd[k]
                d0 = dl[2 * m]
                if cand > d0:
                    continue
                clen = sbase + _DD[k]
                l0 = dl[2 * m + 1]
                if cand < d0 or clen < l0:
                    dl[2 * m] = cand
                    dl[2 * m + 1] = clen
                    succ[m] = k
                    b = int(cand * inv)
                    if lazy and d0 == np.inf:
                        touched[nt] = m
                        nt += 1
                    if b <= curb:
                        hsize = _hpush(k1, k2, ids, hsize, cand, clen, m)
                        continue
                    if d0 < np.inf and int(d0 * inv) == b:
                        continue
                    s2 = np.uint64(b & mask)
                    if check and _node_cost(nc, m, lazy, src, factor, sx0 + (cy + _DY[k]) * snx
                                            + cx + _DX[k]) + step < cheap:
                        hot[s2] = 1
                    t2 = tail[s2]
                    f2 = fill[s2]
                    if t2 == -1 or f2 == ch:
                        c2 = free
                        free = cnext[c2]
                        nfree -= 1
                        cnext[c2] = -1
                        if t2 == -1:
                            head[s2] = c2
                        else:
                            cnext[t2] = c2
                        tail[s2] = c2
                        t2 = c2
                        f2 = 0
                    ent[t2 * ch + f2] = m
                    fill[s2] = f2 + 1
                    queued += 1
                elif clen == l0 and cur < m - dlt[succ[m]]:
                    succ[m] = k
        curb += 1
    _mark_targets(targets, want, nx, 0)
    return settled, status, nt


@numba.njit(cache=True, nogil=True)
def _directed_run(nx: int, ny: int, nc: FloatMap, snc: FloatMap, sec_fac: float,
                  dl: FloatMap, succ: ByteArray, want: npt.NDArray[np.uint8], step: float,
                  goal: int, targets: IntArray, width: float, nslots: int,
                  ent: npt.NDArray[np.int32], cnext: npt.NDArray[np.int32], tx: int,
                  ty: int, hs: float, lazy: bool, src: FloatMap, sec_src: FloatMap,
                  has_sec: bool, factor: float, ox: int, oy: int, snx: int,
                  touched: npt.NDArray[np.int32]) -> tuple[int, int, int]:  # pragma: no cover
    # A goal tree toward its one target (the start), on the arrays `_tree_run` takes:
    # buckets of the key dist + h, h = hs * octile to (tx, ty) (a consistent heuristic), drained
    # first-in first-out and label-correcting: a cell is settled when its entry is taken,
    # and settled again if a later cell of the same bucket improves it (its length is made
    # positive, it is queued in the bucket being drained). The search stops when a bucket
    # is emptied with every target settled: by then every cell whose key is no larger is
    # final (module docstring). Returns (cells settled, counting a cell again each time,
    # status, labels set).
    pw = nx + 2
    dlt = _deltas(pw)
    sd = np.empty(8)
    for k in range(8):
        sd[k] = step * _DD[k]
    remaining = _mark_targets(targets, want, nx, 1)
    inv = 1.0 / width
    inv_pw = 1.0 / pw
    sx0 = ox - 1 - snx * (1 - oy)  # source index of padded cell (cx, cy): sx0 + cy*snx + cx
    mask = nslots - 1
    ch = _CHUNK
    g, nt = _root(goal, nx, dl, touched, lazy)
    curb = int(_h_one(goal % nx + 1, goal // nx + 1, tx, ty, hs) * inv)
    head, tail, fill, free = _ring(nslots, cnext, ent, g, curb & mask)
    nfree = len(cnext) - 1
    queued = 1
    settled = 0
    status = _OK
    while queued > 0:
        s = curb & mask
        c = head[s]
        if c == -1:
            if remaining == 0:
                break  # bucket curb emptied, every target settled: all final
            curb += 1
            continue
        last = tail[s]
        lastfill = fill[s]
        head[s] = -1
        tail[s] = -1
        fill[s] = 0
        while c != -1:  # walk the bucket's chunks; re-queued cells start a new list
            cnt = lastfill if c == last else ch
            for j in range(cnt):
                cur = ent[np.uint64(c * ch + j)]
                queued -= 1
                lc = dl[np.uint64(2 * cur + 1)]
                if lc < 0.0:
                    continue  # settled with its current label: a stale entry
                if nfree < 8:
                    status = _OVERFLOW  # no room for this cell's pushes
                    break
                dl[np.uint64(2 * cur + 1)] = -lc
                settled += 1
                if want[np.uint64(cur)] == 1:  # a target, counted once: settled again, it
                    want[np.uint64(cur)] = 2   # is in the bucket being drained, before the end
                    remaining -= 1
                cx, cy = _col_row(cur, pw, inv_pw)
                if lazy:
                    si = sx0 + cy * snx + cx
                    base = dl[np.uint64(2 * cur)] + factor * src[np.uint64(si)]
                    sbase = lc + sec_src[np.uint64(si)] if has_sec else lc
                else:
                    base = dl[np.uint64(2 * cur)] + nc[np.uint64(cur)]
                    sbase = lc + sec_fac * snc[np.uint64(cur)]
                for k in range(8):
                    m = cur + dlt[k]
                    i0 = np.uint64(2 * m)
                    i1 = np.uint64(2 * m + 1)
                    cand = base + sd[k]
                    d0 = dl[i0]
                    if cand > d0:
                        continue  # the border and blocked cells (dist -1) end here
                    clen = sbase + _DD[k]
                    l0 = dl[i1]
                    done = l0 < 0.0
                    if done:
                        l0 = -l0
                    if cand < d0 or clen < l0:
                        dl[i0] = cand
                        dl[i1] = clen  # positive: to settle (again)
                        succ[np.uint64(m)] = k
                        hm = _h_one(cx + _DX[k], cy + _DY[k], tx, ty, hs)
                        b = max(int((cand + hm) * inv), curb)
                        if d0 < np.inf:
                            if not done and max(int((d0 + hm) * inv), curb) == b:
                                continue  # already queued in that bucket
                        elif lazy:
                            touched[nt] = m
                            nt += 1
                        s2 = np.uint64(b & mask)
                        t2 = tail[s2]
                        f2 = fill[s2]
                        if t2 == -1 or f2 == ch:  # open a chunk (inlined: a call doubles the time)
                            c2 = free
                            free = cnext[c2]
                            nfree -= 1
                            cnext[c2] = -1
                            if t2 == -1:
                                head[s2] = c2
                            else:
                                cnext[t2] = c2
                            tail[s2] = c2
                            t2 = c2
                            f2 = 0
                        ent[np.uint64(t2 * ch + f2)] = m
                        fill[s2] = f2 + 1
                        queued += 1
                    elif clen == l0 and cur < m - dlt[succ[m]]:
                        succ[m] = k  # same (cost, length): the lower-index successor wins
            nxt = cnext[c]
            cnext[c] = free
            free = c
            nfree += 1
            c = nxt
            if status != _OK:
                break
        if status != _OK:
            break
    _mark_targets(targets, want, nx, 0)
    return settled, status, nt


@numba.njit(cache=True, nogil=True)
def _tree_kernel(nx: int, ny: int, flat: FloatMap, step: float, goal: int, targets: IntArray,
                 width: float, nslots: int, mode: int, cheap: float, pool_chunks: int,
                 heap_cap: int, sec_flat: FloatMap, sec_fac: float,
                 blocked: npt.NDArray[np.uint8]
                 ) -> tuple[FloatMap, ByteArray, int, int]:  # pragma: no cover - jit
    """`_tree_run` on freshly allocated arrays (flat node costs, flat blocked mask)."""
    pw = nx + 2
    nc = _pad(flat, nx, ny)
    snc = _pad(sec_flat, nx, ny) if sec_fac != 0.0 else nc
    dl = _tree_state(nx, ny)
    p = pw * (ny + 2)
    if len(blocked) > 0:
        for y in range(ny):
            for x in range(nx):
                if blocked[y * nx + x]:
                    c = (y + 1) * pw + x + 1
                    dl[2 * c] = -1.0
                    dl[2 * c + 1] = -1.0
    succ = np.full(p, -1, dtype=np.int8)
    want = np.zeros(p, dtype=np.uint8)
    ent = np.empty(pool_chunks * _CHUNK, dtype=np.int32)
    cnext = np.empty(pool_chunks, dtype=np.int32)
    k1 = np.empty(heap_cap)
    k2 = np.empty(heap_cap)
    ids = np.empty(heap_cap, dtype=np.int64)
    nosrc = np.zeros(1)
    settled, status, _ = _tree_run(nx, ny, nc, snc, sec_fac, dl, succ, want, step, goal,
                                   targets, width, nslots, mode, cheap, ent, cnext, k1, k2, ids,
                                   False, nosrc, nosrc, False, 1.0, 0, 0,
                                   0, np.zeros(1, dtype=np.int32))
    return dl, succ, settled, status


@numba.njit(cache=True, nogil=True)
def _walk(dl: FloatMap, succ: npt.NDArray[np.int8], nx: int, start: int,
          goal: int) -> IntArray:  # pragma: no cover - jit
    """x0, y0, x1, y1, ... from start to goal along the successors; empty if not settled."""
    pw = nx + 2
    dlt = _deltas(pw)
    s = (start // nx + 1) * pw + start % nx + 1
    g = (goal // nx + 1) * pw + goal % nx + 1
    if s != g and not dl[2 * s + 1] < 0.0:
        return np.empty(0, dtype=np.int64)
    count = 1
    node = s
    while node != g:
        node -= dlt[succ[node]]
        count += 1
    out = np.empty(2 * count, dtype=np.int64)
    node = s
    for i in range(count):
        yp = node // pw
        out[2 * i] = node - yp * pw - 1
        out[2 * i + 1] = yp - 1
        if i + 1 < count:
            node -= dlt[succ[node]]
    return out


# ----------------------------------------------------------------------------- API


@dataclass(frozen=True)
class SearchResult:
    """A least-cost path (start first), its eq. 5 cost, its length (cell units), and the
    number of cells the search expanded (A*) or settled (goal tree)."""

    path: list[Cell]
    cost: float
    length: float
    expanded: int


def _check(shape: tuple[int, ...], cell: Cell) -> int:
    ny, nx = shape
    x, y = cell
    if not (0 <= x < nx and 0 <= y < ny):
        raise ValueError(f"cell {cell} outside the {nx} x {ny} grid")
    return y * nx + x


def _check_costs(step: float, lo: float, hi: float) -> None:
    """Dijkstra and A* need finite, non-negative edge costs (w in [0, 1], P_s in [0, 1])."""
    if not (step >= 0.0 and lo >= step and math.isfinite(hi)):
        raise ValueError("edge costs must be finite and non-negative (step >= 0, ncost >= 0)")


def _flat(ncost: FloatMap) -> FloatMap:
    if ncost.ndim != 2:
        raise ValueError("ncost must be an (ny, nx) array")
    return np.ascontiguousarray(ncost, np.float64).ravel()


def astar(ncost: FloatMap, step: float, start: Cell, goal: Cell) -> SearchResult:
    """Exact least-cost path from start to goal (eq. 5 costs precomputed in `ncost`)."""
    ny, nx = ncost.shape
    s, g = _check(ncost.shape, start), _check(ncost.shape, goal)
    flat = _flat(ncost)
    _check_costs(float(step), float(step) + float(flat.min()), float(step) + float(flat.max()))
    cap = 1 << 16
    while True:
        path, cost, length, expanded = _astar_kernel(nx, ny, flat, float(step), s, g, cap)
        if expanded >= 0:
            break
        cap *= 4
    cells = path.tolist()
    return SearchResult([(i % nx, i // nx) for i in cells], float(cost), float(length),
                        int(expanded))


@dataclass(frozen=True)
class BucketPlan:
    """Queue discipline of a goal tree (see the module docstring)."""

    width: float   # bucket width (inf: one bucket, i.e. a plain heap)
    nslots: int    # ring size, a power of two > largest edge cost / width + 2
    mode: int      # _FIFO, _FIFO_HOT or _HEAPED
    cheap: float   # cells with ncost + step below this may improve cells of their own bucket

    @property
    def method(self) -> str:
        if self.width == math.inf:
            return "heap"
        return {_FIFO: "bucket", _FIFO_HOT: "bucket/hot", _HEAPED: "bucket+heap"}[self.mode]


METHODS = ("bucket", "bucket/hot", "bucket+heap", "heap")


def _pow2(n: int) -> int:
    return 1 << max(0, (n - 1).bit_length())


def bucket_plan(ncost: FloatMap, step: float, method: str | None = None) -> BucketPlan:
    """Pick the queue from the edge costs only (never from the starts).

    Width: just under the least positive edge cost, but at least largest / MAX_BUCKET_SLOTS.
    A cell whose cheapest out-edge is below the width ("cheap": zero-danger cells at w = 1)
    can improve cells of its own bucket, so buckets holding one are drained through a heap
    (`bucket/hot`); without cheap cells every bucket is FIFO (`bucket`). `bucket+heap` and
    `heap` force the heap for every bucket / a plain heap Dijkstra (tests, benchmarks).
    """
    if method is not None and method not in METHODS:
        raise ValueError(f"unknown goal-tree method {method!r}")
    cmin, cmax, cpos = _scaled_range(_range3(np.ascontiguousarray(ncost, np.float64).ravel()),
                                     1.0, step)
    return _plan_from_range(cmin, cmax, cpos, step, method)


def _plan_from_range(cmin: float, cmax: float, cpos: float, step: float,
                     method: str | None) -> BucketPlan:
    """`bucket_plan` from the node costs' (min, max, least c with c + step > 0)."""
    lo = step + cmin
    hi = step * SQRT2 + cmax
    _check_costs(step, lo, hi)
    if method == "heap" or not hi > 0.0:
        return BucketPlan(math.inf, 1, _HEAPED, 0.0)
    lo_pos = lo if lo > 0.0 else step + cpos
    width = max(lo_pos * (1.0 - _FIFO_MARGIN), hi / MAX_BUCKET_SLOTS)
    cheap = width / (1.0 - _FIFO_MARGIN)
    mode = _FIFO_HOT if lo < cheap else _FIFO
    if method == "bucket" and mode != _FIFO:
        raise ValueError("FIFO buckets need every edge cost above the bucket width")
    if method == "bucket+heap":
        mode = _HEAPED
    elif method == "bucket/hot":
        mode = _FIFO_HOT
    return BucketPlan(width, _pow2(int(hi / width) + 3), mode, cheap)


_RANGES: list[tuple[weakref.ref[npt.NDArray[np.float64]], tuple[float, float, float]]] = []


def _danger_range(danger: FloatMap) -> tuple[float, float, float]:
    """(min, max, least positive) of a danger map; kept for read-only maps (a belief's),
    which every search of one instant shares."""
    frozen = not danger.flags.writeable
    if frozen:
        for ref, rng in _RANGES:
            if ref() is danger:
                return rng
    rng = _range3(danger.ravel())
    if frozen:
        _RANGES.append((weakref.ref(danger), rng))
        del _RANGES[:-4]
    return rng


def _scaled_range(rng: tuple[float, float, float], factor: float,
                  step: float) -> tuple[float, float, float]:
    """`_prepare`'s (min, max, least c with c + step > 0) of factor * danger."""
    lo, hi, pos = factor * rng[0], factor * rng[1], factor * rng[2]
    if hi != hi:
        return lo, hi, pos
    if lo + step > 0.0:
        return lo, hi, lo
    return lo, hi, pos if pos + step > 0.0 else np.inf


# more starts: the heuristic costs more than it saves (bench_planner, part trees)
DIRECTED_MAX_TARGETS = 1
# heuristic = (1 - this) * step * octile: every step raises the key by at least this part
# of its length cost, far above the rounding of the sums (the stopping rule needs keys
# that never decrease along a path, module docstring)
_DIRECTED_SLACK = 1e-6


def _heuristic_scale(step: float, cmax: float, goal: Cell, starts: Sequence[Cell]) -> float:
    """The directed tree's heuristic scale hs (h = hs * octile(n, start)); 0 for none:
    more starts than DIRECTED_MAX_TARGETS, no length cost, or keys so large that the
    slack would drown in their rounding."""
    if not starts or len(starts) > DIRECTED_MAX_TARGETS or not step > 0.0:
        return 0.0
    slack = _DIRECTED_SLACK * step
    far = max(max(abs(s[0] - goal[0]), abs(s[1] - goal[1])) for s in starts)
    bound = (step * SQRT2 + cmax) * (far + 1)
    if not (math.isfinite(bound) and slack > 1e-12 * bound):
        return 0.0
    return step - slack


def _directed_plan(cmin: float, cmax: float, step: float) -> BucketPlan:
    """The ring of a directed tree: buckets one step wide (label-correcting, so any width
    is exact; measured in bench_planner, part trees), enough slots for the largest
    increment of the key over one step."""
    lo = step + cmin
    hi = 2.0 * step * SQRT2 + cmax  # the largest increment of the key over one step
    _check_costs(step, lo, hi)
    width = max(step, hi / MAX_BUCKET_SLOTS)
    return BucketPlan(width, _pow2(int(hi / width) + 3), _FIFO, 0.0)


@dataclass
class TreeStats:
    """What one `tree_walks` search did."""

    settled: int = 0        # cells settled (a directed tree counts a cell settled again)
    directed: bool = False  # searched toward the starts (A* order), not in Dijkstra order
    lazy: bool = False      # node costs read from the danger map, no whole-window pass


@dataclass(frozen=True)
class Region:
    """A window of the grid (x0, y0 its south-west cell) and the cells allowed in it.

    A goal tree over a region searches only the allowed cells: the others are never
    entered, as if they were off the grid (docs/model.md, "Search only where a path can be").
    """

    x0: int
    y0: int
    allowed: npt.NDArray[np.bool_]  # (h, w)

    @property
    def shape(self) -> tuple[int, int]:
        h, w = self.allowed.shape
        return int(h), int(w)


_NO_BLOCK = np.zeros(0, dtype=np.uint8)


def path_length(xy: IntArray) -> float:
    """Length in cell units of an (n, 2) array path (1 per straight, sqrt 2 per diagonal)."""
    if len(xy) < 2:
        return 0.0
    d = np.abs(np.diff(xy, axis=0))
    diag = int(np.count_nonzero(d[:, 0] & d[:, 1]))
    return (len(xy) - 1 - diag) + diag * SQRT2


class GoalTree:
    """Least-cost paths to one goal from every settled cell (reverse Dijkstra).

    `starts=None` settles the whole grid (or region). `method` forces a queue discipline
    (see `bucket_plan`); every method gives the same paths. `sec` (same shape as ncost)
    adds `sec[n]` to the second key (the length) of every edge entering n: with it the
    ties on cost go to the least length + sec (at w = 0: the least danger among the
    shortest paths). `region` restricts the search to the allowed cells of a window.
    `dist` is an (h, w) view of the window (inf where not reached; final only where settled).
    """

    def __init__(self, ncost: FloatMap, step: float, goal: Cell,
                 starts: list[Cell] | None = None, method: str | None = None,
                 sec: FloatMap | None = None, region: Region | None = None,
                 windowed: bool = False) -> None:
        # windowed: ncost and sec already hold only the region's window
        x0 = y0 = 0
        blocked = _NO_BLOCK
        if region is not None:
            x0, y0 = region.x0, region.y0
            h, w = region.shape
            if not windowed:
                ncost = ncost[y0:y0 + h, x0:x0 + w]
                if sec is not None:
                    sec = sec[y0:y0 + h, x0:x0 + w]
            if not region.allowed.all():
                blocked = np.ascontiguousarray(~region.allowed, dtype=np.uint8).ravel()
        ny, nx = ncost.shape
        self.goal = goal
        self.nx, self.x0, self.y0 = nx, x0, y0
        local = (goal[0] - x0, goal[1] - y0)
        if not (0 <= local[0] < nx and 0 <= local[1] < ny):
            raise ValueError(f"cell {goal} outside the {nx} x {ny} search grid")
        self._g = local[1] * nx + local[0]
        if starts is None:
            targets = np.arange(nx * ny, dtype=np.int64)
        else:
            idx = []
            for c in starts:
                lc = (c[0] - x0, c[1] - y0)
                if not (0 <= lc[0] < nx and 0 <= lc[1] < ny):
                    raise ValueError(f"cell {c} outside the {nx} x {ny} search grid")
                idx.append(lc[1] * nx + lc[0])
            targets = np.array(idx or [self._g], dtype=np.int64)
        flat = _flat(ncost)
        sec_flat = flat if sec is None else _flat(sec)
        plan = bucket_plan(flat, float(step), method)
        self.method = plan.method
        # room: untouched pages of np.empty cost nothing, so be generous (overflow = rerun)
        cells = (nx + 2) * (ny + 2)
        pool = cells // (_CHUNK * 4) + min(plan.nslots, cells // _CHUNK) + 64
        heap_cap = max(1 << 14, cells // 16)
        while True:
            self._dl, self._succ, settled, status = _tree_kernel(
                nx, ny, flat, float(step), self._g, targets, plan.width, plan.nslots,
                plan.mode, plan.cheap, pool, heap_cap, sec_flat,
                0.0 if sec is None else 1.0, blocked)
            if status == _OK:
                break
            pool, heap_cap = 4 * pool, 4 * heap_cap  # rare: rerun with more room
            log.debug("goal tree queue overflow on %d x %d: rerun", nx, ny)
        self.settled = int(settled)
        self._secondary = sec is not None
        self.dist: FloatMap = self._dl.reshape(ny + 2, nx + 2, 2)[1:-1, 1:-1, 0]

    def _local(self, cell: Cell) -> tuple[int, int] | None:
        x, y = cell[0] - self.x0, cell[1] - self.y0
        if not (0 <= x < self.nx and 0 <= y < self.dist.shape[0]):
            return None
        return x, y

    def is_settled(self, cell: Cell) -> bool:
        loc = self._local(cell)
        if loc is None:
            return False
        x, y = loc
        return bool(self._dl[2 * ((y + 1) * (self.nx + 2) + x + 1) + 1] < 0.0
                    or cell == self.goal)

    def _walk_from(self, start: Cell) -> IntArray:
        loc = self._local(start)
        if loc is None:
            raise ValueError(f"cell {start} outside the grid")
        x, y = loc
        flat = _walk(self._dl, self._succ, self.nx, y * self.nx + x, self._g)
        if len(flat) == 0:
            raise ValueError(f"cell {start} was not settled by this goal tree")
        if self.x0 or self.y0:
            flat = flat.copy()
            flat[0::2] += self.x0
            flat[1::2] += self.y0
        return flat

    def cost_at(self, start: Cell) -> float:
        """The eq. 5 cost of the path from a settled cell."""
        loc = self._local(start)
        if loc is None:
            raise ValueError(f"cell {start} outside the grid")
        return float(self._dl[2 * ((loc[1] + 1) * (self.nx + 2) + loc[0] + 1)])

    def _length_of(self, start: Cell, arr: IntArray) -> float:
        if self._secondary:
            return path_length(arr.reshape(-1, 2))
        loc = self._local(start)
        assert loc is not None
        return -float(self._dl[2 * ((loc[1] + 1) * (self.nx + 2) + loc[0] + 1) + 1]) + 0.0

    def path_from(self, start: Cell) -> SearchResult:
        arr = self._walk_from(start)
        it = iter(arr.tolist())
        return SearchResult(list(zip(it, it, strict=True)), self.cost_at(start),
                            self._length_of(start, arr), self.settled)

    def walk(self, start: Cell) -> tuple[IntArray, float, float]:
        """(path as an (n, 2) array, cost, length) from a settled cell: one walk."""
        arr = self._walk_from(start)
        return arr.reshape(-1, 2), self.cost_at(start), self._length_of(start, arr)

    def path_array(self, start: Cell) -> IntArray:
        """The path of `path_from` as an (n, 2) array of (x, y): for vectorised sums."""
        return self._walk_from(start).reshape(-1, 2)


class _Workspace:
    """The arrays of one goal-tree search of up to `cells` padded cells, reused from search
    to search (allocating and zeroing some 40 bytes per cell costs milliseconds per search
    on a large grid)."""

    def __init__(self, cells: int) -> None:
        self.cells = cells
        self.nc = np.empty(cells)
        self.snc = np.empty(cells)
        self.dl = np.empty(2 * cells)
        self.succ = np.empty(cells, dtype=np.int8)
        self.want = np.zeros(cells, dtype=np.uint8)
        self.touched = np.empty(cells, dtype=np.int32)
        self.clean_for: tuple[int, int] | None = None  # (nx, ny): dl ready for a lazy search
        self.room(cells // (_CHUNK * 4) + min(MAX_BUCKET_SLOTS, cells // _CHUNK) + 64,
                  max(1 << 14, cells // 16))

    def room(self, pool: int, heap_cap: int) -> None:
        self.ent = np.empty(pool * _CHUNK, dtype=np.int32)
        self.cnext = np.empty(pool, dtype=np.int32)
        self.k1 = np.empty(heap_cap)
        self.k2 = np.empty(heap_cap)
        self.ids = np.empty(heap_cap, dtype=np.int64)


# Workspaces not in use. list.pop and list.append are atomic, so searches in several
# threads each take their own; at most _POOL_SIZE are kept, none above _POOL_MAX_CELLS.
_POOL: list[_Workspace] = []
_POOL_SIZE = 4
_POOL_MAX_CELLS = 1 << 22


def _restore(ws: _Workspace, touched: int, nx: int, ny: int) -> None:
    """Make `ws` clean for lazy searches of nx x ny again after one that set `touched`
    labels: cell by cell, or in one sequential pass when that is most of the grid."""
    if touched * 4 > (nx + 2) * (ny + 2):
        _clean(ws.dl, nx, ny)
    else:
        _reset(ws.dl, ws.touched, touched)
    ws.clean_for = (nx, ny)


def _take_workspace(cells: int) -> _Workspace:
    try:
        ws = _POOL.pop()
    except IndexError:
        return _Workspace(cells)
    if ws.cells < cells:
        return _Workspace(max(cells, ws.cells))
    return ws


def _give_back(ws: _Workspace) -> None:
    if ws.cells <= _POOL_MAX_CELLS and len(_POOL) < _POOL_SIZE:
        _POOL.append(ws)


def tree_walks(danger: FloatMap, w: float, step: float, goal: Cell, starts: Sequence[Cell],
               region: Region | None = None, cost_mode: str = "linear",
               tie_to_risk: bool = False, stats: TreeStats | None = None,
               directed: bool = True) -> list[tuple[IntArray, float, float]]:
    """The paths of `GoalTree(node_costs(danger, w, cost_mode), step, goal, starts,
    region=region, sec=node_costs(danger, 1, cost_mode) if tie_to_risk)` from each start.

    The same labels and paths, but the node costs are computed in the search's own pass
    over the window (no whole-grid temporaries), the search's arrays are reused from call
    to call, and the paths are read before they are released.

    Parameters
    ----------
    danger : P_s over the whole grid, (ny, nx).
    w, step : the eq. 5 weight and the step cost (1 - w) * psi.
    goal, starts : grid cells (starts inside the region).
    region : search only its allowed cells (None: the whole grid).
    cost_mode : "linear" or "survival".
    tie_to_risk : ties on cost go to the least length + risk (at w = 0: the least risk
        among the shortest paths).
    stats : filled with what the search did (cells settled, directed, lazy).
    directed : allow the directed tree (same result; False: the plain one, for tests and
        benchmarks).

    Returns
    -------
    (path as an (n, 2) array of grid (x, y), start first; cost; length) per start.

    Raises
    ------
    ValueError : a cell outside the search grid, or costs that are not finite and
        non-negative.
    """
    x0 = y0 = 0
    ny, nx = danger.shape
    if region is not None:
        x0, y0 = region.x0, region.y0
        ny, nx = region.shape
    if danger.dtype != np.float64 or not danger.flags.c_contiguous:
        danger = np.ascontiguousarray(danger, dtype=np.float64)
    ox, oy = x0, y0
    if cost_mode == "linear":
        src, factor, sec_src = danger, float(w), danger   # node_costs: w * P_s; sec: 1 * P_s
    else:
        win = danger[y0:y0 + ny, x0:x0 + nx]
        src, factor, ox, oy = node_costs(win, w, cost_mode), 1.0, 0, 0
        sec_src = node_costs(win, 1.0, cost_mode) if tie_to_risk else src
    g = _local_index(goal, x0, y0, nx, ny)
    targets = np.array([_local_index(c, x0, y0, nx, ny) for c in starts] or [g],
                       dtype=np.int64)
    cells = (nx + 2) * (ny + 2)
    mask = region.allowed if region is not None else _NO_MASK
    has_mask = region is not None and not bool(region.allowed.all())
    if has_mask:
        for c in (goal, *starts):
            if not mask[c[1] - y0, c[0] - x0]:
                raise ValueError(f"cell {c} outside the search region")
    lazy = not has_mask
    ws = _take_workspace(cells)
    nt = 0
    try:
        snc = ws.snc if tie_to_risk else ws.nc
        if lazy and ws.clean_for != (nx, ny):
            _clean(ws.dl, nx, ny)
        ws.clean_for = None
        while True:
            if lazy:
                lo, hi, pos = _scaled_range(_danger_range(src), factor, float(step))
            else:
                lo, hi, pos = _prepare(src, ox, oy, ny, nx, factor, sec_src, tie_to_risk, mask,
                                       has_mask, float(step), ws.nc, snc, ws.dl)
            hs = _heuristic_scale(float(step), hi, goal, starts) if directed else 0.0
            if hs > 0.0:
                plan = _directed_plan(lo, hi, float(step))
                settled, status, nt = _directed_run(
                    nx, ny, ws.nc, snc, 1.0 if tie_to_risk else 0.0, ws.dl, ws.succ, ws.want,
                    float(step), g, targets, plan.width, plan.nslots, ws.ent, ws.cnext,
                    int(targets[0]) % nx + 1, int(targets[0]) // nx + 1,  # padded (x, y)
                    hs, lazy, src.ravel(), sec_src.ravel(), tie_to_risk, factor, ox, oy,
                    src.shape[1], ws.touched)
            else:
                plan = _plan_from_range(lo, hi, pos, float(step), None)
                settled, status, nt = _tree_run(
                    nx, ny, ws.nc, snc, 1.0 if tie_to_risk else 0.0, ws.dl, ws.succ, ws.want,
                    float(step), g, targets, plan.width, plan.nslots, plan.mode, plan.cheap,
                    ws.ent, ws.cnext, ws.k1, ws.k2, ws.ids, lazy, src.ravel(),
                    sec_src.ravel(), tie_to_risk, factor, ox, oy, src.shape[1], ws.touched)
            if status == _OK:
                break
            if lazy:
                _restore(ws, nt, nx, ny)
                nt = 0
            ws.room(4 * len(ws.cnext), 4 * len(ws.k1))  # rare: rerun with more room
            log.debug("goal tree queue overflow on %d x %d: rerun", nx, ny)
        if stats is not None:
            stats.settled, stats.directed, stats.lazy = int(settled), hs > 0.0, lazy
        out = []
        pw = nx + 2
        for c, t in zip(starts, targets.tolist(), strict=False):
            flat = _walk(ws.dl, ws.succ, nx, t, g)
            if len(flat) == 0:
                raise ValueError(f"cell {c} was not settled by this goal tree")
            xy = flat.reshape(-1, 2)
            if x0 or y0:
                xy = xy + np.array([x0, y0], dtype=np.int64)
            p = 2 * ((t // nx + 1) * pw + t % nx + 1)
            length = (path_length(xy) if tie_to_risk else -float(ws.dl[p + 1]) + 0.0)
            out.append((xy, float(ws.dl[p]), length))
        return out
    finally:
        if lazy:
            _restore(ws, nt, nx, ny)
        _give_back(ws)


def _local_index(cell: Cell, x0: int, y0: int, nx: int, ny: int) -> int:
    x, y = cell[0] - x0, cell[1] - y0
    if not (0 <= x < nx and 0 <= y < ny):
        raise ValueError(f"cell {cell} outside the {nx} x {ny} search grid")
    return y * nx + x


_NO_MASK = np.ones((1, 1), dtype=np.bool_)


def goal_tree_paths(ncost: FloatMap, step: float, goal: Cell,
                    starts: list[Cell]) -> list[SearchResult]:
    """One reverse search for every start heading to `goal`."""
    tree = GoalTree(ncost, step, goal, starts)
    return [tree.path_from(s) for s in starts]


def _kernel_modules() -> list[dict[str, object]]:
    # the modules whose kernels a plan uses (imported here: they import this module)
    from mission_planner import danger_kernel, ellipse

    return [globals(), vars(ellipse), vars(danger_kernel)]


def kernels_cached() -> bool:
    """True if numba's on-disk cache has an index for every kernel a plan uses (this
    module's, the budget ellipse's and the danger map's), i.e. using them loads machine
    code instead of compiling it (the first run on an install)."""
    for objs in _kernel_modules():
        for obj in list(objs.values()):
            if not isinstance(obj, numba.core.registry.CPUDispatcher):
                continue
            if obj.targetoptions.get("inline", "never") != "never":
                continue  # inlined into its callers, never compiled (nor cached) on its own
            cache = getattr(obj, "_cache", None)
            index = getattr(getattr(cache, "_cache_file", None), "_index_path", None)
            if not isinstance(index, str) or not os.path.exists(index):
                return False
    return True


def warm_up() -> float:
    """Compile (or load from the on-disk cache) every search kernel; returns seconds spent."""
    from mission_planner.danger_kernel import DangerPatterns
    from mission_planner.ellipse import budget_region

    t0 = time.perf_counter()
    ncost = np.zeros((3, 3))
    ncost[1, 1] = 1.0
    astar(ncost, 1.0, (0, 0), (2, 2))
    for method in METHODS:
        GoalTree(ncost, 1.0, (2, 2), [(0, 0)], method=method).path_from((0, 0))
    region = budget_region((3, 3), (2, 2), [((0, 0), 4.0)])
    frozen = ncost.copy()
    frozen.setflags(write=False)   # a belief's danger map is read-only
    for danger in (ncost, frozen):
        for mode in ("linear", "survival"):
            tree_walks(danger, 0.5, 0.5, (2, 2), [(0, 0)], region, mode, tie_to_risk=True)
    state = np.full((3, 3), -1, dtype=np.int8)
    state[1, 1] = 1
    pat = DangerPatterns(state, np.array([0, 1]), np.array([0, 0]))
    pat.fill(np.zeros((3, 3)), 0.1, 0.5, np.array([1.0, 0.5]))
    return time.perf_counter() - t0
