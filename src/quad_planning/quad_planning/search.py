"""Grid search: A* and D* Lite behind one interface, with exact integer costs (ROS-free).

Both search the padded flat storage of an :class:`OccupancyGrid` (no bounds checks: the border is
occupied). Move costs are integers, ``ceil(COST_SCALE * length_m)``, and heuristics are integers
consistent with them, so priority keys never tie by floating-point accident (the cause of several
public D* Lite implementations stopping early; docs/references.md, "D* Lite"). A move between two
free cells is allowed only if every cell its segment touches is free: a diagonal move never cuts
the corner of an occupied cell.

D* Lite is Koenig and Likhachev's optimized version (AAAI 2002, Fig. 4): a backward search from
the goal with keys ``[min(g, rhs) + h(start, s) + km; min(g, rhs)]``, ``km`` growing as the start
moves, and repairs that touch only the vertices whose outgoing edges changed. The priority queue
is a heapq with lazy deletion: each state's current key is kept in an array, stale heap entries
are skipped when popped.
"""
from __future__ import annotations

import heapq
import itertools
import math
import time
from array import array
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from quad_planning.grid import OccupancyGrid

#: Integer cost units per metre: costs are millimetres, rounded up per move.
COST_SCALE = 1000
#: "Infinite" cost (larger than any path cost) [cost units].
INF = 1 << 62
ALGORITHMS = ('dstar_lite', 'astar')
CONNECTIVITY = {2: (4, 8), 3: (6, 26)}
#: Key span for the second key component and g tie-breaking (2**36 mm = 68,719 km).
_SPAN = 1 << 36


@dataclass
class SearchStats:
    """Counters of one search or repair."""

    expansions: int = 0
    """States expanded (popped and processed)."""
    allocations: int = 0
    """States first given a finite g or rhs value (the thesis' "allocations")."""
    pushes: int = 0
    """Priority-queue insertions."""
    time_s: float = 0.0
    """Wall time of the search [s]."""
    changed_cells: int = 0
    """Cells whose occupancy changed before this search."""


@dataclass
class SearchResult:
    """A path of grid cells from start to goal, or ``found=False``."""

    found: bool
    cells: np.ndarray
    """Path cells, start first, shape (K, ndim)."""
    cost: int
    """Path cost [cost units]; INF when not found."""
    stats: SearchStats = field(default_factory=SearchStats)
    reason: str = ''

    @property
    def cost_m(self) -> float:
        """Path cost [m] (sum of rounded-up move costs)."""
        return self.cost / COST_SCALE if self.found else math.inf


class _MoveSets(dict):
    """``sets[bits]``: the (flat offset, cost) pairs of the moves in a mask, made on first use
    (a search then loops over allowed moves only)."""

    def __init__(self, moves: tuple[tuple[int, int, int], ...]) -> None:
        super().__init__()
        self.moves = moves

    def __missing__(self, bits: int) -> tuple[tuple[int, int], ...]:
        value = tuple((d, c) for bit, d, c in self.moves if bits & bit)
        self[bits] = value
        return value


class GridGraph:
    """Moves, costs, heuristics and per-state move masks of a grid, in padded flat indices.

    ``mask[s]`` has bit i set when move i is allowed from state s: the target and every cell
    the move's segment touches are free (so occupied states have no moves at all). The masks
    are computed with numpy and refreshed around changed cells.
    """

    def __init__(self, grid: OccupancyGrid, connectivity: int | None = None) -> None:
        allowed = CONNECTIVITY[grid.ndim]
        connectivity = connectivity or allowed[-1]
        if connectivity not in allowed:
            raise ValueError(f'search: {grid.ndim}D grids are {" or ".join(map(str, allowed))}'
                             f'-connected, not {connectivity}')
        self.grid = grid
        self.connectivity = connectivity
        self.size = len(grid.buffer)
        strides = grid.strides
        vectors, moves = [], []
        for d in itertools.product((-1, 0, 1), repeat=grid.ndim):
            k = sum(1 for x in d if x)
            if k == 0 or (connectivity in (4, 6) and k > 1):
                continue
            length = math.sqrt(sum((x * c) ** 2 for x, c in zip(d, grid.cell_size, strict=True)))
            moves.append((1 << len(moves), sum(x * s for x, s in zip(d, strides, strict=True)),
                          math.ceil(COST_SCALE * length - 1e-9)))
            vectors.append(d)
        self.moves = tuple(moves)
        """(mask bit, flat offset, cost) of each move."""
        self.vectors = tuple(vectors)
        """The moves as cell steps, e.g. (1, -1)."""
        self.move_sets = _MoveSets(self.moves)
        """Allowed (offset, cost) pairs per mask value."""
        self.isotropic = bool(np.all(grid.cell_size == grid.cell_size[0]))
        # The rounded-down Euclidean heuristic (anisotropic 26-connected voxels) can break the
        # triangle inequality by one unit: D* Lite then adds one to km per move, so stored keys
        # stay lower bounds (floor(a) <= floor(b) + floor(c) + 1 when a <= b + c).
        self.km_slack = int(grid.ndim == 3 and not self.isotropic and connectivity == 26)
        self._axis_cost = {sum(1 for x in d if x): c
                           for d, (_, _, c) in zip(vectors, moves, strict=True)}
        dtype = np.uint8 if len(moves) <= 8 else np.uint32
        self._mask_np = np.zeros(grid.padded_shape, dtype=dtype)
        self.mask = memoryview(self._mask_np.reshape(-1))
        """Allowed-move bits per flat state (indexing gives an int)."""
        self.refresh()

    def refresh(self, cells: np.ndarray | None = None) -> None:
        """Recompute the masks everywhere, or around ``cells`` (shape (K, ndim)) that changed."""
        shape = np.array(self.grid.shape)
        if cells is None:
            lo, hi = np.zeros(self.grid.ndim, dtype=int), shape - 1
        else:
            cells = np.asarray(cells).reshape(-1, self.grid.ndim)
            if not len(cells):
                return
            lo = np.maximum(cells.min(axis=0) - 1, 0)
            hi = np.minimum(cells.max(axis=0) + 1, shape - 1)
        free = self.grid._padded == 0  # padded: a shift by one stays inside
        region = tuple(slice(a + 1, b + 2) for a, b in zip(lo, hi, strict=True))

        def shifted(e: tuple[int, ...]) -> np.ndarray:
            return free[tuple(slice(a + 1 + x, b + 2 + x)
                              for a, b, x in zip(lo, hi, e, strict=True))]

        out = np.zeros(tuple(b - a + 1 for a, b in zip(lo, hi, strict=True)),
                       dtype=self._mask_np.dtype)
        base = free[region]
        for (bit, _, _), d in zip(self.moves, self.vectors, strict=True):
            ok = base & shifted(d)
            for e in itertools.product(*[(0, x) if x else (0,) for x in d]):
                if any(e) and e != d:
                    ok = ok & shifted(e)
            out |= ok.astype(out.dtype) * out.dtype.type(bit)
        self._mask_np[region] = out

    def heuristic(self, target: int):
        """A function ``h(s)``: consistent lower bound of the cost from state ``s`` to
        ``target`` (flat indices). Exact free-lattice distance on isotropic grids (octile),
        rounded-down Euclidean distance otherwise."""
        strides = self.grid.strides
        coords = self._coords(target)
        c1 = self._axis_cost[1]
        if self.grid.ndim == 2:
            s0 = strides[0]
            tx, ty = coords
            if self.connectivity == 4:
                def h4(s: int) -> int:
                    x, y = divmod(s, s0)
                    return c1 * (abs(x - tx) + abs(y - ty))
                return h4
            c2 = self._axis_cost[2]

            def h8(s: int) -> int:
                x, y = divmod(s, s0)
                dx, dy = abs(x - tx), abs(y - ty)
                return c2 * dx + c1 * (dy - dx) if dx < dy else c2 * dy + c1 * (dx - dy)
            return h8
        s0, s1 = strides[0], strides[1]
        tx, ty, tz = coords
        if self.isotropic and self.connectivity == 26:
            c2, c3 = self._axis_cost[2], self._axis_cost[3]

            def h26(s: int) -> int:
                x, r = divmod(s, s0)
                y, z = divmod(r, s1)
                a, b, c = sorted((abs(x - tx), abs(y - ty), abs(z - tz)))
                return c3 * a + c2 * (b - a) + c1 * (c - b)
            return h26
        sx, sy, sz = (self._axis_step(i) for i in range(3))
        if self.connectivity == 6:
            def h6(s: int) -> int:
                x, r = divmod(s, s0)
                y, z = divmod(r, s1)
                return int(sx * abs(x - tx) + sy * abs(y - ty) + sz * abs(z - tz))
            return h6

        def h_euclid(s: int) -> int:
            x, r = divmod(s, s0)
            y, z = divmod(r, s1)
            return int(math.sqrt((sx * (x - tx)) ** 2 + (sy * (y - ty)) ** 2
                                 + (sz * (z - tz)) ** 2))
        return h_euclid

    def _axis_step(self, axis: int) -> float:
        """Cost of one step along ``axis`` (exact for 6-connected moves, metric otherwise)."""
        length = float(self.grid.cell_size[axis])
        if self.connectivity == 6:
            return float(math.ceil(COST_SCALE * length - 1e-9))
        return COST_SCALE * length

    def heuristic_table(self, target: int) -> memoryview:
        """``heuristic(target)`` for every state at once (numpy), as an array indexed by flat
        state: ``table.__getitem__`` is a much faster ``h`` than the Python function, worth
        its build time (milliseconds) for a whole search."""
        ndim, shape = self.grid.ndim, self.grid.padded_shape
        # |cell - target| per axis, as broadcastable 1D arrays (no full-size index arrays)
        delta = [np.abs(np.arange(n, dtype=np.int64) - t).reshape(
            [n if i == axis else 1 for i in range(ndim)])
            for axis, (n, t) in enumerate(zip(shape, self._coords(target), strict=True))]
        if self.isotropic and self.connectivity in (8, 26):
            c1, c2 = self._axis_cost[1], self._axis_cost[2]
            if ndim == 2:
                lo, hi = np.minimum(delta[0], delta[1]), np.maximum(delta[0], delta[1])
                table = c2 * lo + c1 * (hi - lo)
            else:  # smallest, middle and largest offset without sorting full arrays
                c3 = self._axis_cost[3]
                small = np.minimum(np.minimum(delta[0], delta[1]), delta[2])
                large = np.maximum(np.maximum(delta[0], delta[1]), delta[2])
                middle = delta[0] + delta[1] + delta[2] - small - large
                table = c3 * small + c2 * (middle - small) + c1 * (large - middle)
        elif self.connectivity == 4:
            table = self._axis_cost[1] * (delta[0] + delta[1])
        else:
            steps = [self._axis_step(i) for i in range(ndim)]
            if self.connectivity == 6:
                table = np.floor(sum(d * s for d, s in zip(delta, steps, strict=True)))
            else:
                table = np.floor(np.sqrt(sum((d * s) ** 2 for d, s in
                                             zip(delta, steps, strict=True))))
        table = np.ascontiguousarray(np.broadcast_to(table, shape), dtype=np.int64)
        return memoryview(table.reshape(-1))  # indexing gives Python ints, no copy

    def _coords(self, index: int) -> tuple[int, ...]:
        out = []
        for stride in self.grid.strides[:-1]:
            q, index = divmod(index, stride)
            out.append(q)
        out.append(index)
        return tuple(out)

    def best_successor(self, s: int, g: array) -> tuple[int, int]:
        """(min over allowed moves of cost + g, that successor) of state ``s``; INF if none."""
        best, arg = INF, -1
        for d, c in self.move_sets[self.mask[s]]:
            value = c + g[s + d]
            if value < best:
                best, arg = value, s + d
        return best, arg

    def to_csgraph(self) -> Any:
        """The allowed moves as a scipy CSR matrix over flat states (for comparisons with
        scipy.sparse.csgraph on exactly the same graph)."""
        from scipy.sparse import csr_matrix

        mask = self._mask_np.reshape(-1)
        rows, cols, data = [], [], []
        for bit, d, c in self.moves:
            src = np.flatnonzero(mask & bit)
            rows.append(src)
            cols.append(src + d)
            data.append(np.full(len(src), c, dtype=np.int64))
        return csr_matrix((np.concatenate(data), (np.concatenate(rows), np.concatenate(cols))),
                          shape=(self.size, self.size))

    def path_cells(self, flat_path: list[int]) -> np.ndarray:
        """(K, ndim) cells of a list of flat indices."""
        if not flat_path:
            return np.zeros((0, self.grid.ndim), dtype=np.int64)
        idx = np.unravel_index(np.asarray(flat_path, dtype=np.int64), self.grid.padded_shape)
        return np.column_stack(idx) - 1


class GridPlanner:
    """The interface both algorithms share: ``plan`` once, then ``replan`` after the vehicle
    moved and cells changed (the grid's storage is shared, so changes are already visible)."""

    algorithm = ''

    def __init__(self, grid: OccupancyGrid, connectivity: int | None = None) -> None:
        self.graph = GridGraph(grid, connectivity)
        self.grid = grid
        self.start = -1
        self.goal = -1

    def _check(self, cell: tuple[int, ...], what: str) -> str:
        if not self.grid.in_bounds(cell):
            return f'{what} cell {cell} is outside the grid {self.grid.shape}'
        if self.grid.cells[cell]:
            return f'{what} cell {cell} is occupied'
        return ''

    def plan(self, start: tuple[int, ...], goal: tuple[int, ...],
             changed: np.ndarray | None = None) -> SearchResult:
        """A new plan from ``start`` to ``goal`` (cells); ``changed`` cells (shape (K, ndim))
        became occupied since the planner was made or last searched."""
        raise NotImplementedError

    def replan(self, start: tuple[int, ...], changed: np.ndarray) -> SearchResult:
        """Plan again from ``start`` after ``changed`` cells (shape (K, ndim)) became occupied."""
        raise NotImplementedError


def _failure(reason: str, ndim: int, stats: SearchStats | None = None) -> SearchResult:
    return SearchResult(False, np.zeros((0, ndim), dtype=np.int64), INF, stats or SearchStats(),
                        reason)


class AStar(GridPlanner):
    """A* from scratch on every call (``replan`` starts over from the vehicle's cell)."""

    algorithm = 'astar'

    def __init__(self, grid: OccupancyGrid, connectivity: int | None = None) -> None:
        super().__init__(grid, connectivity)
        self._table_goal = -1
        self._table: memoryview | None = None

    def plan(self, start: tuple[int, ...], goal: tuple[int, ...],
             changed: np.ndarray | None = None) -> SearchResult:
        """Search from ``start`` to ``goal`` (cells)."""
        if changed is None:
            changed = np.zeros((0, self.grid.ndim), dtype=np.int64)
        reason = self._check(goal, 'goal')
        if reason:
            self.graph.refresh(changed)
            return _failure(reason, self.grid.ndim)
        self.goal = self.grid.flat(goal)
        return self.replan(start, changed)

    def replan(self, start: tuple[int, ...], changed: np.ndarray) -> SearchResult:
        """Search from scratch from ``start``; ``changed`` cells only refresh the masks."""
        t0 = time.perf_counter()
        reason = ('no goal' if self.goal < 0 else self._check(start, 'start')
                  or self._check(self.grid.unflat(self.goal), 'goal'))
        stats = SearchStats(changed_cells=len(changed))
        self.graph.refresh(changed)
        if reason:
            return _failure(reason, self.grid.ndim, stats)
        self.start = s = self.grid.flat(start)
        found, path, cost = self._search(s, self.goal, stats)
        stats.time_s = time.perf_counter() - t0
        if not found:
            return _failure('no path', self.grid.ndim, stats)
        return SearchResult(True, self.graph.path_cells(path), cost, stats)

    def _search(self, start: int, goal: int, stats: SearchStats) -> tuple[bool, list[int], int]:
        graph = self.graph
        mask, move_sets, size = graph.mask, graph.move_sets, graph.size
        if self._table_goal != goal:  # the goal stays while the start moves: build it once
            self._table, self._table_goal = graph.heuristic_table(goal), goal
        h = self._table.__getitem__
        g = array('q', [INF]) * size
        closed = bytearray(size)
        shift = size.bit_length()
        low = (1 << shift) - 1
        g[start] = 0
        heap = [((h(start) * _SPAN + _SPAN - 1) << shift) | start]
        push, pop = heapq.heappush, heapq.heappop
        expansions, allocations, pushes = 0, 1, 1
        found = False
        while heap:
            u = pop(heap) & low
            if closed[u]:
                continue
            if u == goal:
                found = True
                break
            closed[u] = 1
            expansions += 1
            gu = g[u]
            for d, c in move_sets[mask[u]]:
                v = u + d
                nv = gu + c
                gv = g[v]
                if nv < gv and not closed[v]:
                    if gv == INF:
                        allocations += 1
                    g[v] = nv
                    push(heap, (((nv + h(v)) * _SPAN + _SPAN - 1 - nv) << shift) | v)
                    pushes += 1
        stats.expansions, stats.allocations, stats.pushes = expansions, allocations, pushes
        if not found:
            return False, [], INF
        # walk back along predecessors whose g plus the move's cost is exactly g (moves are
        # symmetric, so the mask of u tells which of its neighbours reach it)
        path, u = [goal], goal
        while u != start:
            gu = g[u]
            for d, c in move_sets[mask[u]]:
                if g[u + d] + c == gu and closed[u + d]:
                    u += d
                    break
            path.append(u)
        path.reverse()
        return True, path, g[goal]


class DStarLite(GridPlanner):
    """D* Lite (optimized version); ``replan`` moves the start and repairs."""

    algorithm = 'dstar_lite'

    def __init__(self, grid: OccupancyGrid, connectivity: int | None = None) -> None:
        super().__init__(grid, connectivity)
        self._reset()

    def _reset(self) -> None:
        """Forget every search: a new plan starts from nothing."""
        size = self.graph.size
        self.g = array('q', [INF]) * size
        self.rhs = array('q', [INF]) * size
        self.key = array('q', [-1]) * size  # current key while in the queue, -1 when not
        self.key_km = array('q', [-1]) * size  # km when that key was computed
        self.seen = bytearray(size)
        self.heap: list[int] = []
        self.shift = size.bit_length()  # heap entries: key << shift | state
        self.km = 0
        self.last = -1
        self._h = None
        self._stats = SearchStats()

    # -- the algorithm ------------------------------------------------------------------------
    def _calc(self, s: int) -> int:
        m = min(self.g[s], self.rhs[s])
        return (m + self._h(s) + self.km) * _SPAN + m

    def _update_vertex(self, u: int) -> None:
        if not self.seen[u] and self.rhs[u] < INF:
            self.seen[u] = 1
            self._stats.allocations += 1
        if self.g[u] != self.rhs[u]:
            k = self._calc(u)
            self.key[u] = k
            self.key_km[u] = self.km
            heapq.heappush(self.heap, (k << self.shift) | u)
            self._stats.pushes += 1
        else:
            self.key[u] = -1

    def _compute_shortest_path(self) -> None:
        """Koenig and Likhachev's ComputeShortestPath (optimized), locals for speed."""
        g, rhs, key, key_km, heap = self.g, self.rhs, self.key, self.key_km, self.heap
        shift, low = self.shift, (1 << self.shift) - 1
        mask, move_sets, goal = self.graph.mask, self.graph.move_sets, self.goal
        best_successor, update_vertex = self.graph.best_successor, self._update_vertex
        start, km, h, seen = self.start, self.km, self._h, self.seen
        pop, push = heapq.heappop, heapq.heappush
        expansions = allocations = pushes = 0

        def start_key() -> int:  # h(start, start) = 0
            gs, rs = g[start], rhs[start]
            ms = gs if gs < rs else rs
            return (ms + km) * _SPAN + ms

        # The start's key, refreshed when its rhs falls; checked again before stopping.
        k_start = start_key()
        while heap:
            top = pop(heap)
            u = top & low
            k_old = top >> shift
            if key[u] != k_old:
                continue  # stale entry
            if k_old >= k_start and rhs[start] <= g[start]:
                k_start = start_key()
                if k_old >= k_start:
                    push(heap, top)  # still inconsistent: it stays queued
                    break
            gu, ru = g[u], rhs[u]
            if km and key_km[u] != km:  # keyed before the start last moved: may be low
                mu = gu if gu < ru else ru
                k_new = (mu + h(u) + km) * _SPAN + mu
                if k_old < k_new:
                    key[u], key_km[u] = k_new, km
                    push(heap, (k_new << shift) | u)
                    pushes += 1
                    continue
            expansions += 1
            if gu > ru:  # overconsistent: settle u, relax its predecessors
                g[u] = ru
                key[u] = -1
                for d, c in move_sets[mask[u]]:
                    s = u + d
                    value = c + ru
                    rs = rhs[s]
                    if value < rs:  # never the goal: its rhs is 0
                        if rs == INF and not seen[s]:
                            seen[s] = 1
                            allocations += 1
                        rhs[s] = value
                        if s == start:
                            k_start = start_key()
                        gs = g[s]
                        if gs != value:
                            m = gs if gs < value else value
                            ks = (m + h(s) + km) * _SPAN + m
                            key[s] = ks
                            if km:  # keys made at km = 0 need no mark: see the pop above
                                key_km[s] = km
                            push(heap, (ks << shift) | s)
                            pushes += 1
                        else:
                            key[s] = -1
            else:  # underconsistent: raise u, recompute what depended on it
                g[u] = INF
                update_vertex(u)
                # no moves from an occupied u: it was repaired when it changed
                for d, c in move_sets[mask[u]]:
                    s = u + d
                    if s != goal and rhs[s] == c + gu:
                        rhs[s] = best_successor(s, g)[0]
                        update_vertex(s)
                        if s == start:
                            k_start = start_key()
        stats = self._stats
        stats.expansions += expansions
        stats.allocations += allocations
        stats.pushes += pushes

    def _path(self) -> tuple[list[int], int]:
        """Follow the cheapest successors from the start; (flat path, its cost)."""
        g, start, goal = self.g, self.start, self.goal
        if self.rhs[start] >= INF or self.grid.buffer[goal]:
            return [], INF
        path, cost, s = [start], 0, start
        for _ in range(self.graph.size):
            if s == goal:
                return path, cost
            value, nxt = self.graph.best_successor(s, g)
            if value >= INF:
                return [], INF
            cost += value - g[nxt]
            path.append(nxt)
            s = nxt
        return [], INF

    def _result(self, t0: float) -> SearchResult:
        path, cost = self._path()
        self._stats.time_s = time.perf_counter() - t0
        if not path:
            return _failure('no path', self.grid.ndim, self._stats)
        return SearchResult(True, self.graph.path_cells(path), cost, self._stats)

    def _apply(self, changed: np.ndarray) -> None:
        """Cells became occupied: refresh the move masks, then recompute rhs of every vertex
        whose outgoing edges changed (the cells and their neighbours). Done at once, even when
        no search follows, so later repairs stay exact."""
        self.graph.refresh(changed)
        rhs, goal = self.rhs, self.goal
        offsets = [0] + [d for _, d, _ in self.graph.moves]
        flats = {int(f) for f in np.ravel_multi_index(
            (np.asarray(changed) + 1).T, self.grid.padded_shape)}
        for u in {f + d for f in flats for d in offsets}:
            if u == goal:
                continue
            rhs[u] = self.graph.best_successor(u, self.g)[0]  # INF when occupied
            self._update_vertex(u)

    # -- the interface ------------------------------------------------------------------------
    def plan(self, start: tuple[int, ...], goal: tuple[int, ...],
             changed: np.ndarray | None = None) -> SearchResult:
        """Initialize on ``goal`` and search back to ``start`` (cells)."""
        t0 = time.perf_counter()
        if changed is not None and len(changed):
            self.graph.refresh(changed)
        if self.goal >= 0:
            self._reset()  # a second plan: the old goal must not act as one
        reason = self._check(start, 'start') or self._check(goal, 'goal')
        self._stats = SearchStats()
        if reason:
            self.goal = -1
            return _failure(reason, self.grid.ndim)
        self.start, self.goal = self.grid.flat(start), self.grid.flat(goal)
        self.last = self.start
        self._h = self.graph.heuristic_table(self.start).__getitem__  # a whole search: a table
        self.rhs[self.goal] = 0
        self._update_vertex(self.goal)
        self._compute_shortest_path()
        return self._result(t0)

    def replan(self, start: tuple[int, ...], changed: np.ndarray) -> SearchResult:
        """Move the start to ``start`` and repair after ``changed`` cells became occupied."""
        t0 = time.perf_counter()
        self._stats = SearchStats(changed_cells=len(changed))
        if self.goal < 0:
            return _failure('no goal', self.grid.ndim, self._stats)
        if len(changed):
            self._apply(changed)
        if not self.grid.in_bounds(start):
            return _failure(self._check(start, 'start'), self.grid.ndim, self._stats)
        new_start = self.grid.flat(start)
        if new_start != self.start:
            self.km += self.graph.heuristic(self.last)(new_start) + self.graph.km_slack
            self.start = self.last = new_start
            self._h = self.graph.heuristic(self.start)
        reason = self._check(start, 'start') or self._check(self.grid.unflat(self.goal), 'goal')
        if reason:
            return _failure(reason, self.grid.ndim, self._stats)
        self._compute_shortest_path()
        return self._result(t0)


def make_planner(algorithm: str, grid: OccupancyGrid,
                 connectivity: int | None = None) -> GridPlanner:
    """The planner named ``algorithm`` ('dstar_lite' or 'astar') on ``grid``."""
    if algorithm == 'dstar_lite':
        return DStarLite(grid, connectivity)
    if algorithm == 'astar':
        return AStar(grid, connectivity)
    raise ValueError(f'unknown algorithm {algorithm!r}; choose one of {", ".join(ALGORITHMS)}')
