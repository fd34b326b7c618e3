"""Dynamic time warping of multichannel sequences: distance, path, warping, medoid, DBA barycenter."""

from __future__ import annotations

import operator
from dataclasses import dataclass

import numpy as np
from numpy.lib.stride_tricks import as_strided

from .limits import check_magnitude

__all__ = ["Barycenter", "dtw", "dtw_distance", "dtw_pairs", "warp", "warp_path", "distance_matrix", "medoid",
           "barycenter", "average_on_medoid"]

# DP cells per chunk (per buffer): bounds the working memory to a few MB whatever the clip
# lengths, and keeps the rows being scanned in cache.
_CHUNK_CELLS = 1 << 17
# Minimum rows per chunk, so that narrow bands still give the BLAS product some work.
_MIN_CHUNK_ROWS = 64
# Rows per chunk with a band at least: fewer make the per-chunk calls dominate.
_MIN_BAND_CHUNK_ROWS = 32
# Path cells whose cost is summed at once (bounds the temporary to ~1 MB at 93 channels).
_PATH_BLOCK = 1024
# Pairs with more cells run alone on the row kernel: their rows are long enough that the call
# overhead the wavefront saves no longer matters.
_STACK_PAIR_CELLS = 1 << 19
# Cells per stack of pairs: bounds the wavefront's block costs (8 bytes per cell and per empty
# position, ~1.5 positions per cell) and direction codes (1 byte per position) to ~30 MB.
_STACK_CELLS = 1 << 21
# Pairs run back to back per block of lanes in the wavefront, at most: longer chains make fewer
# lanes (less work) but more steps (more calls); the layout takes the chain length that minimises
# steps * _STEP_LANES + lane-steps of work (each step's three calls cost about as much as that
# many lanes: ~1.4 us against ~2.5 ns per lane, measured on 1-32 pairs of 2-200 x 600-3000 cells).
_CHAINS = (1, 2, 3, 4, 6, 8)
_STEP_LANES = 600
# Cost rows written into the wavefront's skewed layout per copy: with all rows at once the target
# lines (one per step and lane) leave the cache before they are full (groups of 8 clips of
# 150-300 frames: 64 rows ~1.9x faster than all, 8 rows slower again).
_SCATTER_ROWS = 64
# Wavefront steps per chunk: its buffers (a few hundred KB for groups of 8 clips) stay in L2.
_WAVE_CHUNK = 32
# Direction codes, one uint8 per cell: the step that reaches the cell; 3 (vertical beats diagonal,
# horizontal beats both) also means horizontal.
_DIAGONAL, _VERTICAL, _HORIZONTAL = 0, 1, 2


@dataclass(frozen=True, eq=False)
class Barycenter:
    """Result of :func:`barycenter` (DTW barycenter averaging).

    Attributes
    ----------
    average : (n_medoid_frames, n_channels) float64 array
        The barycenter, on the timeline of the medoid it started from.
    medoid : int
        Index of the group's DTW medoid, the starting point.
    costs : (n_iterations + 1,) float64 array
        Sum of squared DTW distances from the average to all members: ``costs[0]`` for the
        medoid, ``costs[k]`` after update ``k``. Non-increasing; ``n_iterations`` is at most the
        ``iterations`` asked for (fewer when the cost stopped decreasing).
    """

    average: np.ndarray
    medoid: int
    costs: np.ndarray

    @property
    def n_iterations(self) -> int:
        """Number of DBA updates kept."""
        return len(self.costs) - 1


@dataclass(frozen=True)
class _Grid:
    """The DP cells in band coordinates: row ``i`` holds columns ``j = slope*i - offset + k``, ``0 <= k < width``.

    Without a band ``slope = offset = 0`` and ``width = m``. With a band the row is the
    window of constant width ``|n - m| + 2*band + 1``, so every row has the same shape; its cells
    outside ``[0, m)`` ("phantoms") cost 0 and never feed a real cell: those left of column 0
    are inf (row 0 sets them, and they read only phantoms above them), those right of column
    m-1 are never read, since a real cell reads only columns up to its own.
    """

    n: int
    m: int
    width: int
    slope: int
    offset: int


# ---------------------------------------------------------------------------------------------
# Validation (one gate per concept; the kernels below assume valid input)

def _label(index: int, names) -> str:
    if names is None:
        return f"sequence {index}"
    return f"sequence {index} ('{names[index]}')"


def _check_sequence(values, label: str) -> np.ndarray:
    """(T,) or (T, d) real array -> (T, d) float64 C-ordered array; ValueError naming ``label`` otherwise."""
    array = np.asarray(values)
    if array.dtype.kind not in "fiu":
        raise ValueError(f"{label} has dtype {array.dtype}, expected a real number type")
    if array.ndim == 1:
        array = array[:, np.newaxis]
    if array.ndim != 2:
        raise ValueError(f"{label} has shape {array.shape}, expected (n_frames,) or (n_frames, n_channels)")
    if array.shape[0] == 0:
        raise ValueError(f"{label} has no frames")
    if array.shape[1] == 0:
        raise ValueError(f"{label} has no channels")
    # No copy when already float64 and C-ordered: nothing here writes into its inputs.
    array = np.asarray(array, dtype=np.float64, order="C")
    if not np.isfinite(array.sum()):  # cheap gate; a finite sum can still overflow, so look closer
        bad = ~np.isfinite(array)
        if bad.any():
            frame, channel = np.argwhere(bad)[0]
            raise ValueError(f"{label} is {array[frame, channel]} at frame {frame}, channel {channel}")
    check_magnitude(array, label)  # squared costs of larger values overflow
    return array


def _check_pair(x, y, labels=("x", "y")) -> tuple[np.ndarray, np.ndarray]:
    x = _check_sequence(x, labels[0])
    y = _check_sequence(y, labels[1])
    if x.shape[1] != y.shape[1]:
        raise ValueError(f"{labels[0]} has {x.shape[1]} channels but {labels[1]} has {y.shape[1]}")
    return x, y


def _check_group(sequences, names, minimum: int, what: str) -> list[np.ndarray]:
    """Validate a group: at least ``minimum`` sequences, all with the same number of channels."""
    sequences = list(sequences)
    if names is not None:
        names = [str(name) for name in names]
        if len(names) != len(sequences):
            raise ValueError(f"{what}: {len(names)} names for {len(sequences)} sequences")
    if len(sequences) < minimum:
        raise ValueError(f"{what} needs at least {minimum} sequence{'s' if minimum > 1 else ''}, "
                         f"got {len(sequences)}")
    group = [_check_sequence(values, _label(i, names)) for i, values in enumerate(sequences)]
    for i, values in enumerate(group[1:], start=1):
        if values.shape[1] != group[0].shape[1]:
            raise ValueError(f"{_label(i, names)} has {values.shape[1]} channels but "
                             f"{_label(0, names)} has {group[0].shape[1]}")
    return group


def _frames(value, name: str, what: str) -> int:
    """``value`` as a non-negative int [frames]; else ValueError naming ``name`` (``what``: the accepted values)."""
    message = f"{name} must be {what} [frames], got {value!r}"
    if isinstance(value, bool):
        raise ValueError(message)
    try:
        frames = operator.index(value)
    except TypeError:
        raise ValueError(message) from None
    if frames < 0:
        raise ValueError(message)
    return frames


def _check_band(band) -> int | None:
    return None if band is None else _frames(band, "band", "None or a non-negative integer")


def _check_skip(skip, n: int) -> int:
    """``skip`` as an int in [0, n - 1] (more than the sequence holds frees all of it); ValueError otherwise."""
    return min(_frames(skip, "skip", "a non-negative integer"), n - 1)


# ---------------------------------------------------------------------------------------------
# Kernel: row prefix sums of the costs by one BLAS product per chunk, DP rows as prefix scans

def _grid(n: int, m: int, band: int | None) -> _Grid:
    """dtaidistance's window, ``window = band + 1``: row i allows
    ``i - max(0, n - m) - band <= j <= i + max(0, m - n) + band``."""
    if band is None or band >= min(n, m) - 1:  # the window then holds every cell
        return _Grid(n, m, m, 0, 0)
    return _Grid(n, m, abs(n - m) + 2 * band + 1, 1, max(0, n - m) + band)


def _chunk_rows(grid: _Grid) -> int:
    """Rows per chunk: about ``_CHUNK_CELLS`` cells; with a band ~``width / 4`` rows,
    since the BLAS rectangle of k band rows is k x (k + width) and wastes the excess."""
    rows = max(_MIN_CHUNK_ROWS, _CHUNK_CELLS // grid.width)
    if grid.slope:  # measured (bench/dtw.py): ~width / 4, within 32..64, is fastest
        rows = min(rows, max(_MIN_BAND_CHUNK_ROWS, min(_MIN_CHUNK_ROWS, grid.width // 4)))
    return max(1, min(grid.n, rows))


@dataclass(frozen=True, eq=False)
class _Workspace:
    """Buffers for one chunk of DP rows, and per-row views into them made once per DP.

    ``d`` (rows+1, width+2): D rows of the chunk, row 0 the row before it, an inf column on each
    side (column 0 stands for the cell left of a row's first cell, the last for the cell past its
    window). ``u`` (rows, width): best non-horizontal predecessor. ``product``: the GEMM output,
    viewed as ``before``/``through`` (rows, width), the row's cost sums left of / up to each cell.
    """

    rows: int
    d: np.ndarray
    u: np.ndarray
    product: np.ndarray
    row_views: tuple[list, ...]  # per row: D[i-1, j-1], D[i-1, j], u, before, through, D[i, j]


def _workspace(grid: _Grid) -> _Workspace:
    rows, width = _chunk_rows(grid), grid.width
    d = np.full((rows + 1, width + 2), np.inf)
    u = np.empty((rows, width))
    if grid.slope:
        # Band row r starts r prefixes further right: the band is a skewed view of the rectangle.
        product = np.empty((rows, rows + width))
        strides = (product.strides[0] + product.strides[1], product.strides[1])
        before = as_strided(product, (rows, width), strides, writeable=False)
        through = as_strided(product[:, 1:], (rows, width), strides, writeable=False)
    else:
        product = np.empty((rows, width + 1))
        before, through = product[:, :-1], product[:, 1:]
    left = grid.slope  # the band moves right one column per row, so D[i-1, j-1] sits at k, not k-1
    views = (d[:-1, left:left + width], d[:-1, left + 1:left + 1 + width], u, before, through, d[1:, 1:width + 1])
    return _Workspace(rows, d, u, product, tuple(list(view) for view in views))


def _centre(sequences: list[np.ndarray]) -> np.ndarray:
    """(n_channels,) point to centre sequences on before a GEMM of costs: their mean, rounded to a
    multiple of the power of two at most each channel's spread (its value if constant).

    Centring leaves the costs unchanged and keeps the cancellation error of
    ``|x|^2 + |y|^2 - 2 x.y`` small for clips far from the origin; the rounding keeps integer-valued
    data integer, so their costs, sums and ties are exact.
    """
    low = np.min([s.min(axis=0) for s in sequences], axis=0)
    high = np.max([s.max(axis=0) for s in sequences], axis=0)
    mean = sum(s.sum(axis=0) for s in sequences) / sum(len(s) for s in sequences)
    spread = high - low
    step = np.exp2(np.floor(np.log2(np.where(spread > 0, spread, 1.0))))
    return np.where(spread > 0, np.round(mean / step) * step, low)


def _prefix_operands(x: np.ndarray, y: np.ndarray, grid: _Grid, rows: int) -> tuple[np.ndarray, np.ndarray]:
    """(n, d+2) and (n_prefixes, d+2) arrays whose product is half the row prefix sums of the costs.

    ``[|x_i|^2 / 2, -x_i, 1/2] . [q, Y_q, Q_q] = half the sum over the q first columns of
    |x_i - y_k|^2``, with ``Y_q``, ``Q_q`` the prefix sums of ``y_k`` and ``|y_k|^2``: one GEMM gives
    what the scan needs without forming the cost matrix. The factor 1/2 is exact (a power of two),
    so the DP runs on exactly half the costs (bit for bit; ``_accumulate`` doubles the result)
    and x needs no scaling pass. Both sequences are centred on :func:`_centre`. With a band the
    columns get ``offset`` phantoms on the left and enough on the right for the last
    chunk's full rectangle; phantoms add 0.
    """
    n, channels = x.shape
    centre = _centre([x, y])
    xa = np.empty((n, channels + 2))
    centred = np.subtract(centre, x, out=xa[:, 1:-1])
    np.einsum("ij,ij->i", centred, centred, out=xa[:, 0])
    xa[:, 0] *= 0.5
    xa[:, -1] = 0.5
    prefixes = -(-n // rows) * rows + grid.width if grid.slope else grid.m
    ya = np.zeros((prefixes + 1, channels + 2))  # row q+1: the terms of padded column q
    real = ya[grid.offset + 1:grid.offset + grid.m + 1]
    real[:, 0] = 1.0
    np.subtract(y, centre, out=real[:, 1:-1])
    np.einsum("ij,ij->i", real[:, 1:-1], real[:, 1:-1], out=real[:, -1])
    if not (np.isfinite(xa[:, 0]).all() and np.isfinite(real[:, -1].sum())):
        raise ValueError("sequence values are too large to square in float64")
    return xa, np.cumsum(ya, axis=0, out=ya)


def _accumulate(x: np.ndarray, y: np.ndarray, grid: _Grid, codes: np.ndarray | None,
                skip: int = 0) -> tuple[float, int]:
    """(accumulated cost, end row) of the symmetric step pattern; direction codes into ``codes``.

    ``D[i, j] = c[i, j] + min(D[i-1, j-1], D[i-1, j], D[i, j-1])``. With
    ``u_j = min(D[i-1, j-1], D[i-1, j])`` and the row's cost sums ``B_j`` (left of j) and
    ``T_j = B_j + c[i, j]`` the horizontal chain unrolls to
    ``D[i, j] = min_{k<=j}(u_k + T_j - B_k) = T_j + minimum.accumulate(u - B)_j``.

    ``skip`` > 0 frees up to that many rows of x at each end (:func:`dtw`): rows ``1..skip`` may
    start afresh at column 0 (``u_0 = 0``), and the path ends at the row of
    ``n-1-skip..n-1`` whose ``D[i, m-1]`` is least (the last of equals). Without it the end row is n-1.
    """
    work = _workspace(grid)
    xa, ya = _prefix_operands(x, y, grid, work.rows)
    last = grid.n - 1
    ends = np.full(skip + 1, np.inf)  # D[i, m-1] of the rows a path may end on, n-1-skip..n-1
    for a in range(0, grid.n, work.rows):
        k = min(grid.n - a, work.rows)
        if grid.slope:
            np.matmul(xa[a:a + k], ya[a:a + work.rows + grid.width].T, out=work.product[:k])
        else:
            np.matmul(xa[a:a + k], ya.T, out=work.product[:k])
        first = 0
        if a == 0:
            _first_row(grid, work)
            first = 1
        restarts = min(k, skip + 1 - a)  # rows of this chunk that may start a path afresh
        if restarts > first:
            _scan_rows(work.row_views, first, restarts, _restart_columns(grid, a, first, restarts))
            first = restarts
        _scan_rows(work.row_views, first, k)
        if codes is not None:
            _directions(work.d[:k + 1], work.u[:k], grid.slope, codes[a:a + k])
        for i in range(max(a, last - skip), a + k):
            column = _band_column(grid, i, grid.m - 1)
            if column < grid.width:
                ends[i - last + skip] = work.d[1 + i - a, 1 + column]
        work.d[0] = work.d[k]
    if codes is not None:
        codes[0] = _HORIZONTAL  # row 0 is reached from its left only
    end = last - int(np.argmin(ends[::-1]))
    return 2.0 * float(ends[end - last + skip]), end  # the DP ran on half costs


def _restart_columns(grid: _Grid, a: int, first: int, stop: int) -> list:
    """Per chunk row ``first:stop`` (chunk from row ``a``), the band index of column 0, or None outside the band."""
    columns = [_band_column(grid, a + r, 0) for r in range(first, stop)]
    return [c if 0 <= c < grid.width else None for c in columns]


def _scan_rows(row_views: tuple[list, ...], first: int, stop: int, restarts: list | None = None) -> None:
    """Rows ``first:stop`` of a chunk: four vectorised calls each (positional ``out``: cheaper).

    ``restarts``: per row, the band index of column 0 where a path may start afresh (``u = 0``), or None.
    """
    minimum, subtract, add, scan = np.minimum, np.subtract, np.add, np.fmin.accumulate
    starts = restarts or [None] * (stop - first)
    for above_left, above, best, before, through, out, start in zip(*(views[first:stop] for views in row_views),
                                                                    starts):
        minimum(above_left, above, best)
        if start is not None:
            best[start] = 0.0
        subtract(best, before, out)
        scan(out, out=out)  # fmin = minimum here (no NaN can occur), and faster
        add(out, through, out)


def _first_row(grid: _Grid, work: _Workspace) -> None:
    """Row 0 by hand: ``D[0, j] = sum of c[0, :j+1]``; its cells left of column 0 are unreachable.

    (A virtual row above with a single 0 would leak into the phantom cell left of (0, 0).)
    """
    _, _, best, before, through, out = (views[0] for views in work.row_views)
    np.subtract(through, before[grid.offset], out=out)  # before[offset] sums only phantoms: 0
    out[:grid.offset] = np.inf
    best[:] = np.inf  # no predecessor above row 0


def _directions(d: np.ndarray, best_above: np.ndarray, left: int, codes: np.ndarray) -> None:
    """Direction codes of one chunk (k rows) from its D rows ``d`` (k+1, width+2) and ``u`` rows.

    Ties go to the diagonal, then the vertical, then the horizontal step (tslearn's order):
    vertical iff ``D[i-1, j] < D[i-1, j-1]``, horizontal iff ``D[i, j-1] < u_j``.
    """
    k, width = best_above.shape
    horizontal = np.less(d[1:, ..., 0:width], best_above).view(np.uint8)
    np.greater(d[:k, ..., left:left + width], d[:k, ..., left + 1:left + 1 + width], out=codes.view(bool))
    np.add(codes, horizontal, out=codes)  # code = vertical + 2 * horizontal: two adds are far
    np.add(codes, horizontal, out=codes)  # cheaper than copyto(..., where=horizontal)


def _band_column(grid: _Grid, i: int, j: int) -> int:
    return j - grid.slope * i + grid.offset


def _backtrack(codes: np.ndarray, grid: _Grid, end: int | None = None, skip: int = 0) -> np.ndarray:
    """The optimal path, (K, 2) intp from its start to (end, m-1) (end: n-1 by default), from the direction codes.

    The path starts at (0, 0), or with ``skip`` at the first cell (i <= skip, 0) it reaches (those
    cells start afresh, :func:`_accumulate`). One short Python step per path cell (K < n + m),
    not per matrix cell: each code moves the flat index of the cell by a constant.
    """
    flat = memoryview(codes.reshape(-1))
    width, slope = grid.width, grid.slope
    steps = (width + 1 - slope, width - slope, 1, 1)  # diagonal, vertical, horizontal (2 and 3)
    end = grid.n - 1 if end is None else end
    cell = end * width + _band_column(grid, end, grid.m - 1)
    cells = [cell]
    append = cells.append
    if skip:
        starts = {i * width + c for i in range(min(skip, grid.n - 1) + 1)
                  if 0 <= (c := _band_column(grid, i, 0)) < width}
        while cell not in starts:
            cell -= steps[flat[cell]]
            append(cell)
    else:
        stop = _band_column(grid, 0, 0)
        while cell > stop:
            cell -= steps[flat[cell]]
            append(cell)
    cells = np.array(cells[::-1], dtype=np.intp)
    rows, columns = np.divmod(cells, width)
    columns += slope * rows - grid.offset
    return np.column_stack([rows, columns])


def _path_cost(x: np.ndarray, y: np.ndarray, path: np.ndarray) -> float:
    """Summed squared distances along ``path``, computed directly (no cancellation), in blocks
    of ``_PATH_BLOCK`` cells so no (K, n_channels) temporary is made."""
    total = 0.0
    for start in range(0, len(path), _PATH_BLOCK):
        block = path[start:start + _PATH_BLOCK]
        difference = x[block[:, 0]] - y[block[:, 1]]
        total += float(np.einsum("ij,ij->", difference, difference))
    return total


def _distance(x: np.ndarray, y: np.ndarray, band: int | None) -> float:
    grid = _grid(len(x), len(y), band)
    return float(np.sqrt(max(_accumulate(x, y, grid, None)[0], 0.0)))


def _dtw(x: np.ndarray, y: np.ndarray, band: int | None, skip: int = 0) -> tuple[float, np.ndarray]:
    grid = _grid(len(x), len(y), band)
    codes = np.empty((grid.n, grid.width), dtype=np.uint8)
    _, end = _accumulate(x, y, grid, codes, skip)
    path = _backtrack(codes, grid, end, skip)
    return float(np.sqrt(_path_cost(x, y, path))), path


def _group_mean(values: np.ndarray, keys: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Sums and counts of ``values`` rows per key; ``keys`` non-decreasing and covering 0..max (a path)."""
    starts = np.flatnonzero(np.concatenate(([True], keys[1:] != keys[:-1])))
    return np.add.reduceat(values, starts, axis=0), np.diff(np.append(starts, len(keys)))


# ---------------------------------------------------------------------------------------------
# Wavefront kernel: the anti-diagonals of many small pairs in lock-step, three numpy calls per
# step for all of them (for small pairs the per-call overhead and the row kernel's non-SIMD scan,
# not the arithmetic, are what cost)

@dataclass(frozen=True, eq=False)
class _Layout:
    """Where every pair's cells sit in the wavefront grid of (step, lane).

    Cell (i, j) of pair p is at step ``starts[p] + i + j``, lane ``lanes[p] + i``: a lane runs one
    row of the pair's cost matrix, one cell per step, the next lane one step later. A step is then
    one anti-diagonal of every pair, and a cell reads only the two steps before it, at its own lane
    and the lane before: ``D[s, l] = c[s, l] + min(D[s-1, l-1], D[s-1, l], D[s-2, l-1])`` (up,
    left, diagonal). Pairs sit in blocks of lanes, each block led by an empty lane; a block runs
    its pairs back to back, the next pair's row i starting one step after the previous pair's row i
    ends. Every grid position no pair owns costs inf, so no pair reads another's cells.

    Blocks are ordered by their last step, latest first: the lanes still running at step s are
    ``[0, active[s])``.
    """

    rows: np.ndarray  # (n_pairs,) n of each pair
    columns: np.ndarray  # (n_pairs,) m of each pair
    lanes: np.ndarray  # (n_pairs,) lane of each pair's row 0
    starts: np.ndarray  # (n_pairs,) step of each pair's cell (0, 0)
    blocks: tuple  # per block (first lane (the empty one), end lane, number of steps, member pairs)
    n_lanes: int
    n_steps: int
    active: np.ndarray  # (n_steps,) end lane of the blocks still running at each step

    @property
    def ends(self) -> np.ndarray:
        """(n_pairs,) step of each pair's last cell (n-1, m-1)."""
        return self.starts + self.rows + self.columns - 2


def _layout(shapes: np.ndarray) -> _Layout:
    """The cheapest layout of (n_pairs, 2) shapes (n, m) among chains of ``_CHAINS`` pairs."""
    by_height = np.argsort(-shapes[:, 0], kind="stable")
    best = None
    for chain in _CHAINS:
        if chain > 1 and chain >= len(shapes):
            break
        members, widths, durations = _blocks(shapes, by_height, chain)
        cost = int(durations.max()) * _STEP_LANES + int(widths @ durations)  # a block runs until its end
        if best is None or cost < best[0]:
            best = cost, members, widths, durations
    return _placed(shapes, *best[1:])


def _blocks(shapes: np.ndarray, order: np.ndarray, chain: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Pairs in ``order`` cut into blocks of ``chain``: (n_blocks, chain) members (-1: none),
    (n_blocks,) widths in lanes (with the leading empty lane) and durations in steps."""
    members = np.full(-(-len(order) // chain) * chain, -1)
    members[:len(order)] = order
    members = members.reshape(-1, chain)
    rows, columns = (np.where(members >= 0, shapes[members, k], 0) for k in (0, 1))
    starts = np.cumsum(columns + 1, axis=1) - (columns + 1)
    ends = np.where(members >= 0, starts + rows + columns - 1, 0)  # a short last pair may end first
    return members, rows.max(axis=1) + 1, ends.max(axis=1)


def _placed(shapes: np.ndarray, members: np.ndarray, widths: np.ndarray, durations: np.ndarray) -> _Layout:
    """Blocks side by side, latest-ending first; each block's pairs back to back."""
    rows, columns = shapes[:, 0], shapes[:, 1]
    lanes = np.empty(len(shapes), dtype=np.intp)
    starts = np.empty(len(shapes), dtype=np.intp)
    order = np.argsort(durations, kind="stable")[::-1]
    blocks, lane = [], 0
    for b in order:
        step = 0
        block = tuple(int(p) for p in members[b] if p >= 0)
        for p in block:
            lanes[p], starts[p] = lane + 1, step
            step += int(columns[p]) + 1
        blocks.append((lane, lane + int(widths[b]), int(durations[b]), block))
        lane += int(widths[b])
    # the end lane of the last block still running, per step: durations are non-increasing
    ends, steps = np.cumsum(widths[order]), durations[order]
    active = np.empty(int(steps[0]), dtype=np.intp)
    for end, start, stop in zip(ends, np.append(steps[1:], 0), steps):
        active[start:stop] = end
    return _Layout(rows, columns, lanes, starts, tuple(blocks), lane, int(steps[0]), active)


def _cost_operands(sequences: list[np.ndarray]) -> dict[int, tuple[np.ndarray, np.ndarray]]:
    """Per distinct sequence (by id) the GEMM operands ``[|s|^2, s, 1]`` and ``[1, -2 s, |s|^2]``:
    their product is the cost matrix ``|x_i - y_j|^2``; sequences with the same number of channels
    are centred on one :func:`_centre`."""
    distinct = list({id(s): s for s in sequences}.values())
    centres = {}
    for channels in {s.shape[1] for s in distinct}:
        centres[channels] = _centre([s for s in distinct if s.shape[1] == channels])
    operands = {}
    for sequence in distinct:
        centre = centres[sequence.shape[1]]
        left = np.empty((len(sequence), sequence.shape[1] + 2))
        centred = np.subtract(sequence, centre, out=left[:, 1:-1])
        np.einsum("ij,ij->i", centred, centred, out=left[:, 0])
        left[:, -1] = 1.0
        right = np.empty_like(left)
        right[:, 0] = 1.0
        np.multiply(centred, -2.0, out=right[:, 1:-1])
        right[:, -1] = left[:, 0]
        operands[id(sequence)] = (left, right)
    return operands


def _block_costs(pairs: list, band: int | None, layout: _Layout) -> list[np.ndarray]:
    """Per block its (n_steps, n_lanes) costs: inf, and every member pair's cost matrix (one GEMM per
    pair) written through a skewed view, cell (i, j) to step ``start + i + j``, lane ``i``."""
    operands = _cost_operands([s for pair in pairs for s in pair])
    product = np.empty(int((layout.rows * layout.columns).max()))
    sizes = [steps * (end - first) for first, end, steps, _ in layout.blocks]
    memory = np.full(sum(sizes), np.inf)  # one allocation: the OS maps it in huge pages
    blocks = []
    for (first, end, steps, members), offset in zip(layout.blocks, np.cumsum([0] + sizes)):
        width = end - first
        block = memory[offset:offset + steps * width].reshape(steps, width)
        strides = ((width + 1) * block.itemsize, width * block.itemsize)  # cell (i, j) -> (i+j, i)
        for p in members:
            x, y = pairs[p]
            costs = np.matmul(operands[id(x)][0], operands[id(y)][1].T, out=product[:len(x) * len(y)]
                              .reshape(len(x), len(y)))
            _mask_band(costs, band)
            origin = block.reshape(-1)[layout.starts[p] * width + layout.lanes[p] - first:]
            skewed = as_strided(origin, costs.shape, strides)
            for a in range(0, len(x), _SCATTER_ROWS):  # the rows' target cache lines stay in cache
                np.copyto(skewed[a:a + _SCATTER_ROWS], costs[a:a + _SCATTER_ROWS])
        blocks.append(block)
    return blocks


def _mask_band(costs: np.ndarray, band: int | None) -> None:
    """Cells outside the band (see :func:`_grid`) cost inf, so the DP cannot use them."""
    grid = _grid(*costs.shape, band)
    if grid.slope:
        offsets = np.subtract.outer(-np.arange(grid.n), -np.arange(grid.m))  # j - i
        costs[(offsets < -grid.offset) | (offsets >= grid.width - grid.offset)] = np.inf


def _wavefront(pairs: list, band: int | None, with_paths: bool) -> tuple[np.ndarray, np.ndarray | None, _Layout]:
    """(n_pairs,) accumulated costs ``D[n-1, m-1]`` of every pair, and the (n_steps, n_lanes) uint8
    direction codes of the grid when ``with_paths``.

    The grid is swept in chunks of ``_WAVE_CHUNK`` steps held in a buffer of two more steps (the
    two before the chunk), so the DP works in cache; each chunk's costs are copied in from the
    blocks, one copy per running block.
    """
    layout = _layout(np.array([(len(x), len(y)) for x, y in pairs], dtype=np.intp))
    blocks = _block_costs(pairs, band, layout)
    lanes, chunk = layout.n_lanes, _WAVE_CHUNK
    d = np.full((chunk + 2, lanes), np.inf)
    codes = np.empty((layout.n_steps, lanes), dtype=np.uint8) if with_paths else None
    best = np.full((chunk, lanes), np.inf) if with_paths else None  # min(up, diagonal): the codes need it
    horizontal = np.empty(chunk * lanes, dtype=bool) if with_paths else None
    restarts = _restarts(layout, blocks)
    views = {}
    totals = np.empty(len(pairs))
    ends = layout.ends
    for a in range(0, layout.n_steps, chunk):
        k = min(chunk, layout.n_steps - a)
        stop = int(layout.active[a])
        for (first, end, steps, _), block in zip(layout.blocks, blocks):
            if first >= stop:
                break
            d[2:2 + min(k, steps - a), first:end] = block[a:a + k]
        if stop not in views:
            views[stop] = _step_views(d, best, stop)
        _sweep(views[stop][:k], d, a, restarts)
        if with_paths:
            _wavefront_directions(d[:k + 2], best[:k], codes[a:a + k], horizontal)
        ending = np.flatnonzero((ends >= a) & (ends < a + k))
        totals[ending] = d[ends[ending] - a + 2, layout.lanes[ending] + layout.rows[ending] - 1]
        d[:2] = d[k:k + 2]
    return totals, codes, layout


def _restarts(layout: _Layout, blocks: list[np.ndarray]) -> dict[int, tuple[np.ndarray, np.ndarray]]:
    """Step -> (lanes, costs) of the cells (0, 0) at that step: they have no predecessor, so after
    their step their D is set to their cost."""
    cells = {}
    for (first, _, _, members), block in zip(layout.blocks, blocks):
        for p in members:
            lane, step = int(layout.lanes[p]), int(layout.starts[p])
            cells.setdefault(step, []).append((lane, block[step, lane - first]))
    return {step: (np.array([lane for lane, _ in found]), np.array([cost for _, cost in found]))
            for step, found in cells.items()}


def _step_views(d: np.ndarray, best: np.ndarray | None, stop: int) -> list[tuple[np.ndarray, ...]]:
    """Per chunk row: flat views of lanes ``[1, stop)`` of D one step up one lane back (up), two
    steps up one lane back (diagonal), one step up (left), the row itself (costs, then D), the
    row of ``best`` (the scratch row when None) and a scratch row.

    Flat, so that the lane before lane 1 of a block is the previous block's last lane and each
    call is one contiguous run over every pair (2-D strided views are several times slower)."""
    lanes = d.shape[1]
    flat = d.reshape(-1)
    scratch = np.empty(stop - 1)
    views = []
    for r in range(2, len(d)):
        row = r * lanes
        views.append((flat[row - lanes:row - lanes + stop - 1], flat[row - 2 * lanes:row - 2 * lanes + stop - 1],
                      flat[row - lanes + 1:row - lanes + stop], flat[row + 1:row + stop],
                      scratch if best is None else best[r - 2, 1:stop], scratch))
    return views


def _sweep(views: list, d: np.ndarray, first_step: int, restarts: dict) -> None:
    """The DP steps of one chunk: three vectorised calls each (positional ``out``: cheaper)."""
    minimum, add = np.minimum, np.add
    for r, (up, diagonal, left, out, best, scratch) in enumerate(views):
        minimum(up, diagonal, best)
        minimum(best, left, scratch)
        add(scratch, out, out)
        if first_step + r in restarts:
            lanes, costs = restarts[first_step + r]
            d[r + 2, lanes] = costs


def _wavefront_directions(d: np.ndarray, best: np.ndarray, codes: np.ndarray, horizontal: np.ndarray) -> None:
    """Direction codes of a chunk's k steps, into ``codes`` (k, n_lanes), from its D buffer ``d``
    (k+2, n_lanes) and the DP's ``best`` = min(up, diagonal) (k, n_lanes); positions no pair owns
    get meaningless codes, never read.

    As :func:`_directions`: vertical (up) iff ``up < diagonal``, horizontal (left) iff
    ``left < best``; code = vertical + 2 * horizontal, 3 meaning horizontal.
    """
    lanes = d.shape[1]
    flat, out = d.reshape(-1), codes.reshape(-1)[1:]  # lane 0 is an empty lane: its code is unused
    size = len(out)
    up, diagonal, left = flat[lanes:lanes + size], flat[:size], flat[lanes + 1:lanes + 1 + size]
    np.greater(diagonal, up, out=out.view(bool))
    np.less(left, best.reshape(-1)[1:], out=horizontal[:size])
    step = horizontal[:size].view(np.uint8)
    np.add(out, step, out=out)
    np.add(out, step, out=out)


def _wavefront_backtrack(codes: np.ndarray, layout: _Layout, pair: int) -> np.ndarray:
    """Optimal path (K, 2) intp of one pair from the grid's codes (as :func:`_backtrack`)."""
    lanes = layout.n_lanes
    flat = memoryview(codes.reshape(-1))
    steps = (2 * lanes + 1, lanes + 1, lanes, lanes)  # diagonal, vertical, horizontal (2 and 3)
    n, m, lane, start = (int(v[pair]) for v in (layout.rows, layout.columns, layout.lanes, layout.starts))
    cell = (start + n + m - 2) * lanes + lane + n - 1
    stop = start * lanes + lane  # cell (0, 0)
    cells = [cell]
    append = cells.append
    while cell > stop:
        cell -= steps[flat[cell]]
        append(cell)
    step, position = np.divmod(np.array(cells[::-1], dtype=np.intp), lanes)
    rows = position - lane
    return np.column_stack([rows, step - start - rows])


def _stack_batches(pairs: list[tuple[np.ndarray, np.ndarray]]) -> list[list[int]]:
    """Pair indices in stacks of at most ``_STACK_CELLS`` cells; a pair with more than
    ``_STACK_PAIR_CELLS`` cells is alone in its list and runs on the row kernel."""
    batches, current, cells = [], [], 0
    for index, (x, y) in enumerate(pairs):
        size = len(x) * len(y)
        if size > _STACK_PAIR_CELLS:
            batches.append([index])
            continue
        if current and cells + size > _STACK_CELLS:
            batches.append(current)
            current, cells = [], 0
        current.append(index)
        cells += size
    if current:
        batches.append(current)
    return batches


def _many(pairs: list[tuple[np.ndarray, np.ndarray]], band: int | None, with_paths: bool) -> list:
    """:func:`dtw_distance` (``with_paths`` False) or :func:`dtw` of many pairs, small ones on the
    wavefront kernel (a lone pair on the row kernel: it makes n calls' rows, not n + m steps)."""
    results = [None] * len(pairs)
    for batch in _stack_batches(pairs):
        if len(batch) == 1:
            x, y = pairs[batch[0]]
            results[batch[0]] = _dtw(x, y, band) if with_paths else _distance(x, y, band)
            continue
        stacked = [pairs[i] for i in batch]
        totals, codes, layout = _wavefront(stacked, band, with_paths)
        for pair, index in enumerate(batch):
            if not with_paths:
                results[index] = float(np.sqrt(max(totals[pair], 0.0)))
                continue
            x, y = stacked[pair]
            path = _wavefront_backtrack(codes, layout, pair)
            results[index] = (float(np.sqrt(_path_cost(x, y, path))), path)
    return results


# ---------------------------------------------------------------------------------------------
# Public API

def dtw(x, y, band=None, *, skip=0) -> tuple[float, np.ndarray]:
    """Exact multichannel dynamic time warping: distance and optimal path.

    Parameters
    ----------
    x : (n,) or (n, n_channels) array_like
        First sequence, time-major; 1-D means one channel.
    y : (m,) or (m, n_channels) array_like
        Second sequence, same channels as ``x``.
    band : int or None
        Sakoe-Chiba radius [frames] with dtaidistance's ``window`` semantics
        (``window = band + 1``): cell (i, j) is allowed iff
        ``i - max(0, n - m) - band <= j <= i + max(0, m - n) + band``, i.e. the band is widened
        by the length difference so (n-1, m-1) stays reachable. None: no constraint.
    skip : int
        Open ends on x [frames]: the path may leave up to ``skip`` frames of x unmatched at its
        start and as many at its end (it starts at some (i0 <= skip, 0) and ends at some
        (i1 >= n-1-skip, m-1)); every frame of y stays matched. 0 (default): the classic
        closed ends. For aligning clips cut at different points of one motion (:func:`warp`).

    Returns
    -------
    distance : float
        ``sqrt(sum over the path of |x[i] - y[j]|^2)`` [units of x] (dtaidistance/tslearn
        convention), summed directly along the path.
    path : (K, 2) intp array
        Index pairs (i into x, j into y) from (0, 0) to (n-1, m-1) (with ``skip``, from its start
        to its end cell), each step (1, 1), (1, 0) or (0, 1).

    Raises
    ------
    ValueError
        Non-numeric dtype, wrong ndim, no frames or channels, NaN/inf (frame named),
        different channel counts, band or skip not a non-negative integer.

    Notes
    -----
    Symmetric step pattern with unit weights:
    ``D[i, j] = |x[i] - y[j]|^2 + min(D[i-1, j-1], D[i-1, j], D[i, j-1])``. Each row is one prefix
    scan, ``D[i, j] = T_j + minimum.accumulate(u - B)_j`` with ``u_j = min(D[i-1, j-1], D[i-1, j])``
    and ``B_j``/``T_j`` the row's cost sums before/through column j, which one BLAS product per
    chunk of rows gives (``_prefix_operands``); no cost matrix is formed. Memory: one uint8 per
    allowed cell plus a few MB (about 140 MB for 10,000 x 10,000 frames).

    Ties go to the diagonal, then the vertical (advance in x), then the horizontal step
    (advance in y), as in tslearn; on random data the path is that of a plain DP. The DP's
    sums carry a rounding error of about eps * m * mean(|x - mean|^2 + |y - mean|^2), which can
    only matter for near-ties; the returned distance is re-summed along the path directly.
    """
    x, y = _check_pair(x, y)
    return _dtw(x, y, _check_band(band), _check_skip(skip, len(x)))


def dtw_distance(x, y, band=None) -> float:
    """DTW distance only, as :func:`dtw`'s but in O(m) memory (no path is kept).

    Parameters and errors as :func:`dtw`. The value is the DP's own sum and can differ from
    :func:`dtw`'s, which is re-summed along the path, by rounding (see :func:`dtw`, Notes): for
    nearly identical sequences the squared distance has an absolute error of about
    eps * m * mean(|x|^2), so a zero distance comes out as ~1e-6 rather than 0.
    """
    x, y = _check_pair(x, y)
    return _distance(x, y, _check_band(band))


def dtw_pairs(pairs, band=None) -> list[tuple[float, np.ndarray]]:
    """:func:`dtw` of many pairs at once: small pairs run stacked, three numpy calls per anti-diagonal for all.

    Parameters
    ----------
    pairs : sequence of (x, y)
        Each as :func:`dtw`'s ``x`` (n_k, n_channels) and ``y`` (m_k, n_channels); lengths and
        channel counts may differ from pair to pair.
    band : int or None
        See :func:`dtw`; the same for every pair.

    Returns
    -------
    list of (distance, path)
        Per pair :func:`dtw`'s optimal path and its distance, summed along the path. Stacked pairs
        (each at most ``_STACK_PAIR_CELLS`` = 2^19 cells, two or more per call) get their costs
        from one GEMM of the cost matrix instead of :func:`dtw`'s row prefix sums, so the DP's
        rounding differs by a few ulps: only a near-tie within that rounding can pick another,
        equally optimal, path. On integer-valued data both are exact and agree bit for bit.

    Raises
    ------
    ValueError
        As :func:`dtw`, naming the pair.

    Notes
    -----
    The wavefront kernel runs all stacked pairs' anti-diagonals in lock-step:
    ``D[i, j] = c[i, j] + min(D[i-1, j], D[i, j-1], D[i-1, j-1])`` for every cell with
    ``i + j = s`` of every pair is three numpy calls on one contiguous run (pairs laid out in
    lanes, see ``_Layout``), so the per-call overhead is paid once per step for all pairs and no
    (non-SIMD) prefix scan is needed. Memory: about 13 bytes per cell of the stack (8-byte costs
    and 1-byte direction codes per grid position, ~1.5 positions per cell), so at most ~30 MB
    for a stack of ``_STACK_CELLS`` = 2^21 cells; groups of 8 clips of 150-300 frames: ~18 MB.
    """
    checked = [_check_pair(x, y, (f"pair {k} x", f"pair {k} y")) for k, (x, y) in enumerate(pairs)]
    return _many(checked, _check_band(band), True)


def warp_path(reference, target, band=None, *, skip=0, centred=False) -> np.ndarray:
    """The DTW path that :func:`warp` resamples ``reference`` along (parameters as :func:`warp`).

    Returns
    -------
    (K, 2) intp array
        Index pairs (i into reference, j into target), every target frame at least once.
    """
    reference, target = _check_pair(reference, target, ("reference", "target"))
    return _warp_path(reference, target, _check_band(band), _check_skip(skip, len(reference)), centred)


def _warp_path(reference: np.ndarray, target: np.ndarray, band: int | None, skip: int, centred) -> np.ndarray:
    if not isinstance(centred, (bool, np.bool_)):
        raise ValueError(f"centred must be True or False, got {centred!r}")
    aligned = (reference - reference.mean(axis=0), target - target.mean(axis=0)) if centred else (reference, target)
    return _dtw(*aligned, band, skip)[1]


def warp(reference, target, band=None, *, skip=0, centred=False) -> np.ndarray:
    """Resample ``reference`` onto ``target``'s timeline along their DTW path.

    Parameters
    ----------
    reference : (n, n_channels) array_like
    target : (m, n_channels) array_like
    band : int or None
        See :func:`dtw`.
    skip : int
        See :func:`dtw` [frames of the reference]: the target may begin and end inside the
        reference rather than at its ends (clips cut at different phases of a walk).
    centred : bool
        Align each sequence less its own mean over its frames, so a constant offset between
        them (a performer's posture) does not bend the timing; the values stay the reference's.

    Returns
    -------
    (m, n_channels) float64 array
        Frame j is the mean of the reference frames the path maps to target frame j.
    """
    reference, target = _check_pair(reference, target, ("reference", "target"))
    path = _warp_path(reference, target, _check_band(band), _check_skip(skip, len(reference)), centred)
    sums, counts = _group_mean(reference[path[:, 0]], path[:, 1])
    return sums / counts[:, None]


def distance_matrix(sequences, band=None, *, names=None) -> np.ndarray:
    """Pairwise DTW distances.

    Parameters
    ----------
    sequences : sequence of (n_k, n_channels) array_like
        At least 1; lengths may differ, channels may not.
    band : int or None
        See :func:`dtw`.
    names : sequence of str, optional
        Used in error messages.

    Returns
    -------
    (k, k) float64 array
        Symmetric, zero diagonal, entry (a, b) = ``dtw_distance(sequences[a], sequences[b])`` (up
        to rounding: small pairs run stacked, see :func:`dtw_pairs`).
    """
    group = _check_group(sequences, names, 1, "distance_matrix")
    return _distance_matrix(group, _check_band(band))


def _distance_matrix(group: list[np.ndarray], band: int | None) -> np.ndarray:
    first, second = np.triu_indices(len(group), 1)
    distances = np.zeros((len(group), len(group)))
    distances[first, second] = _many([(group[a], group[b]) for a, b in zip(first, second)], band, False)
    return distances + distances.T


def medoid(sequences, band=None, *, names=None) -> int:
    """Index of the DTW medoid: the member with the least summed DTW distance to the others.

    Parameters
    ----------
    sequences : sequence of (n_k, n_channels) array_like
        At least 2.
    band : int or None
        See :func:`dtw`.
    names : sequence of str, optional
        Used in error messages.

    Returns
    -------
    int
        The first such index on ties.
    """
    group = _check_group(sequences, names, 2, "medoid")
    return _medoid(group, _check_band(band))


def _medoid(group: list[np.ndarray], band: int | None) -> int:
    return int(np.argmin(_distance_matrix(group, band).sum(axis=1)))


def barycenter(sequences, iterations=10, band=None, tol=1e-12, *, names=None) -> Barycenter:
    """DTW barycenter averaging (DBA, Petitjean et al. 2011) started from the medoid.

    Parameters
    ----------
    sequences : sequence of (n_k, n_channels) array_like
        At least 2.
    iterations : int
        Maximum number of DBA updates (>= 0).
    band : int or None
        See :func:`dtw`; applies to every average-to-member alignment.
    tol : float
        Stop when an update lowers the cost by no more than ``tol`` times the previous cost.
    names : sequence of str, optional
        Used in error messages.

    Returns
    -------
    Barycenter
        ``average`` (n_medoid_frames, n_channels), ``medoid``, ``costs`` (non-increasing).

    Notes
    -----
    Each update aligns every member to the current average and replaces each average frame by
    the mean of all member frames aligned to it. With the alignments fixed that mean minimises
    the summed squared cost, and re-aligning can only lower it further, so the cost
    ``sum_k dtw(average, member_k)^2`` never rises in exact arithmetic; an update that raises it
    by rounding is discarded and ends the iteration.

    References
    ----------
    F. Petitjean, A. Ketterlin, P. Gancarski, "A global averaging method for dynamic time
    warping, with applications to clustering", Pattern Recognition 44(3), 2011.
    """
    group = _check_group(sequences, names, 2, "barycenter")
    iterations = _check_count(iterations, "iterations")
    if not (isinstance(tol, (int, float, np.integer, np.floating)) and np.isfinite(tol) and tol >= 0):
        raise ValueError(f"tol must be a finite number >= 0, got {tol!r}")
    band = _check_band(band)
    start = _medoid(group, band)
    average = group[start].copy()
    paths, cost = _align(average, group, band)
    costs = [cost]
    for _ in range(iterations):
        candidate = _dba_update(average, group, paths)
        candidate_paths, candidate_cost = _align(candidate, group, band)
        if candidate_cost > cost:  # only rounding can do this (see Notes): keep the better average
            break
        average, paths, cost = candidate, candidate_paths, candidate_cost
        costs.append(cost)
        if costs[-2] - cost <= tol * costs[-2]:
            break
    return Barycenter(average=average, medoid=start, costs=np.array(costs))


def _check_count(value, what: str) -> int:
    try:
        count = operator.index(value)
    except TypeError:
        raise ValueError(f"{what} must be a non-negative integer, got {value!r}") from None
    if count < 0 or isinstance(value, bool):
        raise ValueError(f"{what} must be a non-negative integer, got {value!r}")
    return count


def _align(average: np.ndarray, group: list[np.ndarray], band: int | None) -> tuple[list[np.ndarray], float]:
    """Paths from ``average`` to every member and the summed squared DTW distance."""
    results = _many([(average, member) for member in group], band, True)
    return [path for _, path in results], sum(distance ** 2 for distance, _ in results)


def _dba_update(average: np.ndarray, group: list[np.ndarray], paths: list[np.ndarray]) -> np.ndarray:
    """Each average frame -> mean of all member frames the paths align to it."""
    sums = np.zeros_like(average)
    counts = np.zeros(len(average))
    for member, path in zip(group, paths):
        member_sums, member_counts = _group_mean(member[path[:, 1]], path[:, 0])
        sums += member_sums
        counts += member_counts
    return sums / counts[:, None]


def average_on_medoid(sequences, medoid_index=None, band=None, *, names=None) -> np.ndarray:
    """The paper's "average motion": every member warped onto the medoid's timeline, averaged.

    Parameters
    ----------
    sequences : sequence of (n_k, n_channels) array_like
        At least 2.
    medoid_index : int or None
        The member whose timeline is used; None: :func:`medoid`.
    band : int or None
        See :func:`dtw`.
    names : sequence of str, optional
        Used in error messages.

    Returns
    -------
    (n_medoid_frames, n_channels) float64 array
        Frame-by-frame mean of ``warp(member, medoid)`` over all members (the medoid included).
    """
    group = _check_group(sequences, names, 2, "average_on_medoid")
    band = _check_band(band)
    if medoid_index is None:
        medoid_index = _medoid(group, band)
    index = _check_count(medoid_index, "medoid_index")
    if index >= len(group):
        raise ValueError(f"medoid_index {index} is out of range for {len(group)} sequences")
    target = group[index]
    total = np.zeros_like(target)
    for member, (_, path) in zip(group, _many([(member, target) for member in group], band, True)):
        sums, counts = _group_mean(member[path[:, 0]], path[:, 1])
        total += sums / counts[:, None]
    return total / len(group)
