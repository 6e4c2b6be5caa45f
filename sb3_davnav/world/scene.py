"""Scene: the navigation graph of a floor plan, and what an agent sees and hears in it.

Agents and sound sources stand on grid nodes only (as in SoundSpaces). Nodes are the
centres of the ``grid_size`` cells of the plan that an agent of radius ``agent_radius``
fits on; edges join 4-neighbours where the agent can pass between them (no wall in the
way, doorways open, no furniture within the radius). Only the largest connected component
is kept, so every node reaches every other.

Headings are degrees counter-clockwise from +x (0 = east, 90 = north); only the four
multiples of 90 occur. Geodesic distances are graph shortest paths, in hops times the grid
size (metres), as SoundSpaces measures them.
"""

from __future__ import annotations

from collections.abc import Hashable
from typing import TYPE_CHECKING

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import connected_components, shortest_path

from sb3_davnav.common.caching import LRUCache
from sb3_davnav.world.floorplan import FloorPlan
from sb3_davnav.world.headings import GRID_STEPS, HEADINGS, heading_index

if TYPE_CHECKING:  # pragma: no cover
    from sb3_davnav.world.depth import DepthRenderer
    from sb3_davnav.world.hearing import BinauralHearing

__all__ = ["Scene", "build_graph", "spectrogram_cache_stats"]

# Process-wide bounds of the per-observation caches, shared by every scene (a training run
# visits several scenes in each worker process): depth images are kept as float16 (5 mm
# steps at 10 m), about 32 KiB each; spectrograms about 36 KiB at 44.1 kHz. The process's
# cache budget (sb3_davnav.common.caching, SB3_DAVNAV_CACHE_MB) bounds them, and every scene's
# RIR-spectrum caches together, in bytes too.
DEPTH_CACHE_ENTRIES = 4096
SPECTROGRAM_CACHE_ENTRIES = 4096
RIR_CACHE_MB_PER_SCENE = 32.0


def _free_cells(plan: FloorPlan, cx: np.ndarray, cy: np.ndarray, r: float) -> np.ndarray:
    """Which cell centres are free: the agent's disc touches no furniture and lies in a room."""
    free = plan.room_of(cx, cy) >= 0
    for box in plan.furniture:
        dx = np.maximum(np.maximum(box.x0 - cx, cx - box.x1), 0.0)
        dy = np.maximum(np.maximum(box.y0 - cy, cy - box.y1), 0.0)
        free &= np.hypot(dx, dy) > r
    return free


def _blocked_east(
    x: np.ndarray, y: np.ndarray, grid_size: float, vwalls: np.ndarray, furn: np.ndarray, r: float
) -> np.ndarray:
    """Is the move from (x, y) to (x + grid, y) blocked by a wall (``vwalls``: x = const) or
    furniture?"""
    xb = x + grid_size
    out = np.zeros(x.shape, dtype=bool)
    if len(vwalls):
        wx = vwalls[:, 0][None, :]
        ylo = np.minimum(vwalls[:, 1], vwalls[:, 3])[None, :] - r
        yhi = np.maximum(vwalls[:, 1], vwalls[:, 3])[None, :] + r
        cross = (wx > x[:, None]) & (wx < xb[:, None]) & (y[:, None] > ylo) & (y[:, None] < yhi)
        out |= cross.any(axis=1)
    if len(furn):
        hit = (
            (y[:, None] > furn[None, :, 1] - r)
            & (y[:, None] < furn[None, :, 3] + r)
            & (xb[:, None] > furn[None, :, 0] - r)
            & (x[:, None] < furn[None, :, 2] + r)
        )
        out |= hit.any(axis=1)
    return out


def _blocked_north(
    x: np.ndarray, y: np.ndarray, grid_size: float, hwalls: np.ndarray, furn: np.ndarray, r: float
) -> np.ndarray:
    """Is the move from (x, y) to (x, y + grid) blocked by a wall (``hwalls``: y = const) or
    furniture?"""
    yb = y + grid_size
    out = np.zeros(x.shape, dtype=bool)
    if len(hwalls):
        wy = hwalls[:, 1][None, :]
        xlo = np.minimum(hwalls[:, 0], hwalls[:, 2])[None, :] - r
        xhi = np.maximum(hwalls[:, 0], hwalls[:, 2])[None, :] + r
        cross = (wy > y[:, None]) & (wy < yb[:, None]) & (x[:, None] > xlo) & (x[:, None] < xhi)
        out |= cross.any(axis=1)
    if len(furn):
        hit = (
            (x[:, None] > furn[None, :, 0] - r)
            & (x[:, None] < furn[None, :, 2] + r)
            & (yb[:, None] > furn[None, :, 1] - r)
            & (y[:, None] < furn[None, :, 3] + r)
        )
        out |= hit.any(axis=1)
    return out


def _open_edges(
    plan: FloorPlan, free: np.ndarray, index: np.ndarray, grid_size: float, r: float
) -> tuple[np.ndarray, np.ndarray]:
    """The east then north edges between free cells that no wall or furniture blocks, as
    (source, destination) indices of the free cells (``index``: cell -> free-cell index)."""
    nx_cells, ny_cells = free.shape
    fi, fj = np.nonzero(free)
    x, y = (fi + 0.5) * grid_size, (fj + 0.5) * grid_size
    walls = plan.walls
    vert = np.abs(walls[:, 0] - walls[:, 2]) < 1e-9
    furn = plan.furniture_array()
    rows, cols = [], []
    # East edges (past vertical walls, x = const).
    cand = np.nonzero(fi + 1 < nx_cells)[0]
    cand = cand[free[fi[cand] + 1, fj[cand]]]
    cand = cand[~_blocked_east(x[cand], y[cand], grid_size, walls[vert], furn, r)]
    rows.append(cand)
    cols.append(index[fi[cand] + 1, fj[cand]])
    # North edges (past horizontal walls, y = const).
    cand = np.nonzero(fj + 1 < ny_cells)[0]
    cand = cand[free[fi[cand], fj[cand] + 1]]
    cand = cand[~_blocked_north(x[cand], y[cand], grid_size, walls[~vert], furn, r)]
    rows.append(cand)
    cols.append(index[fi[cand], fj[cand] + 1])
    return np.concatenate(rows), np.concatenate(cols)


def _largest_component(src: np.ndarray, dst: np.ndarray, n: int) -> np.ndarray:
    """The indices (sorted) of the nodes of the largest connected component of ``n`` nodes."""
    adj = csr_matrix((np.ones(len(src)), (src, dst)), shape=(n, n))
    _, labels = connected_components(adj, directed=False)
    keep_label = np.bincount(labels).argmax()
    return np.nonzero(labels == keep_label)[0]


def _neighbour_table(
    cells: np.ndarray, keep: np.ndarray, index: np.ndarray, edges: set[tuple[int, int]]
) -> np.ndarray:
    """(N, 4) neighbour of each kept node per heading index, -1 where no edge joins them.
    ``cells``: the kept nodes' cells; ``keep``: their free-cell indices; ``index``: cell ->
    free-cell index; ``edges``: (west or south, east or north) free-cell index pairs."""
    nx_cells, ny_cells = index.shape
    new_index = -np.ones((nx_cells, ny_cells), dtype=np.int64)
    new_index[cells[:, 0], cells[:, 1]] = np.arange(len(keep))
    neighbors = -np.ones((len(keep), 4), dtype=np.int64)
    for k, old in enumerate(keep.tolist()):
        ci, cj = cells[k]
        for h, (di, dj) in enumerate(GRID_STEPS):
            ni, nj = ci + di, cj + dj
            if not (0 <= ni < nx_cells and 0 <= nj < ny_cells):
                continue
            nb_new = new_index[ni, nj]
            if nb_new < 0:
                continue
            nb_old = index[ni, nj]
            a, b = (old, nb_old) if h in (0, 1) else (nb_old, old)
            if (a, b) in edges:
                neighbors[k, h] = nb_new
    return neighbors


def build_graph(
    plan: FloorPlan, grid_size: float, agent_radius: float = 0.1
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Nodes and 4-neighbour edges of ``plan`` at ``grid_size``.

    Returns ``(cells, positions, neighbors)``: integer cell coordinates (N, 2), node
    positions in metres (N, 2), and the neighbour of each node per heading index (N, 4),
    -1 where blocked. Only the largest connected component is kept.
    """
    nx_cells = int(round(plan.width / grid_size))
    ny_cells = int(round(plan.length / grid_size))
    ii, jj = np.meshgrid(np.arange(nx_cells), np.arange(ny_cells), indexing="ij")
    free = _free_cells(plan, (ii + 0.5) * grid_size, (jj + 0.5) * grid_size, agent_radius)
    fi, fj = np.nonzero(free)
    index = -np.ones((nx_cells, ny_cells), dtype=np.int64)
    index[fi, fj] = np.arange(len(fi))
    src, dst = _open_edges(plan, free, index, grid_size, agent_radius)
    if len(fi) == 0:
        raise ValueError(f"floor plan (seed {plan.seed}) has no navigable node at grid {grid_size}")
    keep = _largest_component(src, dst, len(fi))
    cells = np.stack([fi[keep], fj[keep]], axis=1).astype(np.int64)
    neighbors = _neighbour_table(cells, keep, index, set(zip(src.tolist(), dst.tolist())))
    positions = (cells.astype(np.float64) + 0.5) * grid_size
    return cells, positions, neighbors


_DEPTH_CACHE = LRUCache(DEPTH_CACHE_ENTRIES, group="depth")
_SPECTROGRAM_CACHE = LRUCache(SPECTROGRAM_CACHE_ENTRIES, group="spectrograms")


def spectrogram_cache_stats() -> tuple[int, int]:
    """``(hits, misses)`` of the process's spectrogram cache since it started: every
    :meth:`Scene.hear` is one lookup, and a miss costs an RIR, a convolution and a
    spectrogram."""
    return _SPECTROGRAM_CACHE.hits, _SPECTROGRAM_CACHE.misses


class Scene:
    """One home: its floor plan, navigation graph, depth images and binaural audio.

    :ivar plan: the :class:`~sb3_davnav.world.floorplan.FloorPlan`.
    :ivar family: the scene's family (where it comes from).
    :ivar split: its split.
    :ivar index: its index in the split.
    :ivar name: ``family/split/index``, unique.
    :ivar grid_size: node spacing (m).
    :ivar sample_rate: audio sample rate (Hz).
    :ivar positions: (N, 2) float64 node positions (m), x east, y north.
    :ivar cells: (N, 2) int64 grid cell of each node.
    :ivar neighbors: (N, 4) int64 neighbour per heading index (0 E, 1 N, 2 W, 3 S), -1 blocked.
    """

    def __init__(
        self,
        plan: FloorPlan,
        *,
        grid_size: float,
        sample_rate: int,
        family: str = "custom",
        split: str = "none",
        index: int = 0,
        positions: np.ndarray | None = None,
        cells: np.ndarray | None = None,
        neighbors: np.ndarray | None = None,
    ) -> None:
        self.plan = plan
        self.family = family
        self.split = split
        self.index = int(index)
        self.name = f"{family}/{split}/{index:03d}"
        # What identifies this scene's content in the process-wide caches (subclasses that
        # read files use their folder too, so two copies of a scene never collide).
        self._cache_id: Hashable = self.name
        self.grid_size = float(grid_size)
        self.sample_rate = int(sample_rate)
        if positions is None or cells is None or neighbors is None:
            cells, positions, neighbors = build_graph(plan, grid_size)
        self.positions = np.asarray(positions, dtype=np.float64)
        self.cells = np.asarray(cells, dtype=np.int64)
        self.neighbors = np.asarray(neighbors, dtype=np.int64)
        self._cell_index: dict[tuple[int, int], int] | None = None
        self._hops: np.ndarray | None = None
        self._depth_renderer: DepthRenderer | None = None
        self._hearing: BinauralHearing | None = None

    # ---------------------------------------------------------------- graph
    @property
    def num_nodes(self) -> int:
        return int(len(self.positions))

    def _check_node(self, node: int, field: str = "node") -> int:
        node = int(node)
        if not 0 <= node < self.num_nodes:
            raise ValueError(f"{field} must be in [0, {self.num_nodes - 1}] for {self.name}, got {node}")
        return node

    def forward_neighbor(self, node: int, heading: float) -> int | None:
        """The node one step ahead of ``node`` facing ``heading``, or None where blocked."""
        nb = int(self.neighbors[self._check_node(node), heading_index(heading)])
        return None if nb < 0 else nb

    def node_at(self, x: float, y: float) -> int | None:
        """The node whose cell contains the point ``(x, y)`` (m), or None."""
        if self._cell_index is None:
            self._cell_index = {(i, j): k for k, (i, j) in enumerate(self.cells.tolist())}
        key = (int(np.floor(x / self.grid_size)), int(np.floor(y / self.grid_size)))
        return self._cell_index.get(key)

    def nearest_node(self, x: float, y: float) -> int:
        """The node closest to the point ``(x, y)`` (m)."""
        d = np.hypot(self.positions[:, 0] - x, self.positions[:, 1] - y)
        return int(np.argmin(d))

    @property
    def hops(self) -> np.ndarray:
        """All-pairs shortest path lengths in graph hops, (N, N) int32 (computed once)."""
        if self._hops is None:
            n = self.num_nodes
            src = np.repeat(np.arange(n), 4)
            dst = self.neighbors.reshape(-1)
            ok = dst >= 0
            adj = csr_matrix((np.ones(ok.sum()), (src[ok], dst[ok])), shape=(n, n))
            d = shortest_path(adj, method="D", directed=False, unweighted=True)
            d[~np.isfinite(d)] = -1
            self._hops = d.astype(np.int32)
        return self._hops

    def geodesic_distance(self, a: int, b: int) -> float:
        """Shortest-path distance between nodes ``a`` and ``b`` in metres (inf if unreachable)."""
        h = self.hops[self._check_node(a, "a"), self._check_node(b, "b")]
        return float("inf") if h < 0 else float(h) * self.grid_size

    def euclidean_distance(self, a: int, b: int) -> float:
        """Straight-line distance between two nodes (m)."""
        return float(np.hypot(*(self.positions[int(a)] - self.positions[int(b)])))

    def shortest_path(self, a: int, b: int) -> list[int]:
        """A shortest node path from ``a`` to ``b`` (both included), deterministic: among
        equal choices the neighbour with the lowest heading index wins."""
        a, b = self._check_node(a, "a"), self._check_node(b, "b")
        # Not scipy.sparse.csgraph's predecessors: among equal-length paths they keep
        # whichever the search met first, while this walk down the hop table (already held
        # for the geodesics) breaks ties by heading index, the rule the oracle and the
        # recorded episodes rely on.
        hb = self.hops[b]
        if hb[a] < 0:
            return []
        path = [a]
        node = a
        while node != b:
            nbs = self.neighbors[node]
            for nb in nbs:
                if nb >= 0 and hb[nb] == hb[node] - 1:
                    node = int(nb)
                    break
            path.append(node)
        return path

    # ---------------------------------------------------------------- vision
    def depth(self, node: int, heading: float) -> np.ndarray:
        """The depth image at ``node`` facing ``heading``: float32 (128, 128, 1) in [0, 1]
        (perpendicular depth / 10 m), cached per (node, heading)."""
        key = (self._cache_id, self._check_node(node), heading_index(heading))
        cached = _DEPTH_CACHE.get(key)
        if cached is None:
            if self._depth_renderer is None:
                from sb3_davnav.world.depth import DepthRenderer

                self._depth_renderer = DepthRenderer(self.plan)
            x, y = self.positions[key[1]]
            cached = self._depth_renderer.render(float(x), float(y), float(HEADINGS[key[2]]))
            cached = cached.astype(np.float16)
            _DEPTH_CACHE.put(key, cached, cached.nbytes)
        return cached.astype(np.float32)

    # ---------------------------------------------------------------- hearing
    @property
    def hearing(self) -> BinauralHearing:
        """The scene's :class:`~sb3_davnav.world.hearing.BinauralHearing` (built on first use)."""
        if self._hearing is None:
            from sb3_davnav.world.acoustics import BinauralRIRModel
            from sb3_davnav.world.hearing import BinauralHearing

            self._hearing = BinauralHearing(
                BinauralRIRModel(self.plan, self.sample_rate), rir_cache_mb=RIR_CACHE_MB_PER_SCENE
            )
        return self._hearing

    def _xy(self, node: int, field: str) -> tuple[float, float]:
        x, y = self.positions[self._check_node(node, field)]
        return float(x), float(y)

    def binaural_rir(self, source_node: int, receiver_node: int, heading: float) -> np.ndarray:
        """The binaural room impulse response from ``source_node`` to a listener on
        ``receiver_node`` facing ``heading``: float32 (2, n) at :attr:`sample_rate`, channel
        0 = left ear; sources and ears 1.5 m above the floor."""
        heading_index(heading)
        return self.hearing.model.rir(
            self._xy(source_node, "source_node"), self._xy(receiver_node, "receiver_node"), float(heading) % 360
        )

    def hear_audio(
        self, sound_key: Hashable, clip: np.ndarray, source_node: int, receiver_node: int, heading: float
    ) -> np.ndarray:
        """``clip`` played on ``source_node`` as heard on ``receiver_node`` facing ``heading``:
        float32 (2, len(clip)), the clip convolved with the RIR, first len(clip) samples.
        ``sound_key`` names the clip's samples (its cache key)."""
        h = HEADINGS[heading_index(heading)]
        return self.hearing.hear(
            clip, self._xy(source_node, "source_node"), self._xy(receiver_node, "receiver_node"), h, sound_key
        )

    def hear(
        self, sound_key: Hashable, clip: np.ndarray, source_node: int, receiver_node: int, heading: float
    ) -> np.ndarray:
        """The binaural spectrogram of :meth:`hear_audio`, float32 (65, T, 2), read-only,
        cached per (sound, source, receiver, heading)."""
        key = (self._cache_id, sound_key, self._check_node(source_node, "source_node"),
               self._check_node(receiver_node, "receiver_node"), heading_index(heading))
        spec = _SPECTROGRAM_CACHE.get(key)
        if spec is None:
            from sb3_davnav.world.spectrogram import binaural_spectrogram

            spec = binaural_spectrogram(self.hear_audio(sound_key, clip, source_node, receiver_node, heading))
            spec.setflags(write=False)
            _SPECTROGRAM_CACHE.put(key, spec, spec.nbytes)
        return spec

    def __repr__(self) -> str:
        return (
            f"Scene({self.name!r}, nodes={self.num_nodes}, area={self.plan.area:.1f} m^2, "
            f"grid={self.grid_size} m, rate={self.sample_rate} Hz)"
        )
