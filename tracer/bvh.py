"""Bounding-volume hierarchy over spheres: binned SAH, built breadth-first with numpy.

All nodes of one tree level are split together with vectorised numpy (segmented reductions over a
permutation in which every node owns a contiguous range), so Python runs once per level, not per node.
Spheres are reordered so that every leaf's spheres are contiguous.

The shader reads one record of four RGBA32F texels per interior node, holding both children, so that
a visit tests both children's boxes with the texels it has fetched anyway:
  texels 0, 1: left child's bounds min xyz, w = sphere count (leaf) or -1; bounds max xyz,
               w = first sphere (leaf) or the child's record (interior)
  texels 2, 3: the same for the right child
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

BINS = 16
MAX_LEAF = 4            # a node this small becomes a leaf
MAX_DEPTH = 60          # the shader's traversal stack holds 64 entries
TRAVERSAL_COST = 1.0    # SAH: cost of visiting a node, relative to one ray-sphere test


@dataclass
class BVH:
    """Nodes in breadth-first order, an interior node's children next to each other."""
    lo: np.ndarray       # (nodes, 3) float32 bounds, rounded outward
    hi: np.ndarray
    count: np.ndarray    # spheres in a leaf; 0 for an interior node
    link: np.ndarray     # a leaf's first sphere slot, or an interior node's left child
    order: np.ndarray    # sphere index in the scene for each BVH sphere slot
    build_ms: float = 0.0

    @property
    def node_count(self) -> int:
        return len(self.lo)

    def texels(self) -> np.ndarray:
        """The shader's layout: (4 * records, 4) float32, a record per interior node (see above)."""
        interior = np.flatnonzero(self.count == 0)
        if len(interior) == 0:  # a single leaf: a root record with it on the left and, on the right,
            far = 3.0e38        # a point box so far away that every ray misses it before NO_HIT
            record = np.array([[*self.lo[0], self.count[0]], [*self.hi[0], self.link[0]],
                               [far, far, far, -1.0], [far, far, far, 0.0]])
            return record.astype(np.float32)
        record_of = np.full(len(self.lo), -1)
        record_of[interior] = np.arange(len(interior))
        texels = np.empty((len(interior), 4, 4), dtype=np.float32)
        for side, child in enumerate((self.link[interior], self.link[interior] + 1)):
            leaf = self.count[child] > 0
            texels[:, 2 * side, :3] = self.lo[child]
            texels[:, 2 * side, 3] = np.where(leaf, self.count[child], -1)
            texels[:, 2 * side + 1, :3] = self.hi[child]
            texels[:, 2 * side + 1, 3] = np.where(leaf, self.link[child], record_of[child])
        return texels.reshape(-1, 4)


def _outward(lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """float64 bounds rounded outward to float32, so that the float32 boxes still contain the spheres."""
    lo32, hi32 = lo.astype(np.float32), hi.astype(np.float32)
    lo32 = np.where(lo32 > lo, np.nextafter(lo32, np.float32(-np.inf)), lo32)
    hi32 = np.where(hi32 < hi, np.nextafter(hi32, np.float32(np.inf)), hi32)
    return lo32, hi32


def _area(extent: np.ndarray) -> np.ndarray:
    e = np.maximum(extent, 0.0)
    return e[..., 0] * e[..., 1] + e[..., 1] * e[..., 2] + e[..., 2] * e[..., 0]


def build_bvh(centers: np.ndarray, radii: np.ndarray) -> BVH:
    start = time.perf_counter()
    n = len(radii)
    box_lo, box_hi = centers - radii[:, None], centers + radii[:, None]
    order = np.arange(n)
    # Nodes of the current level: contiguous ranges [first, first + count) of `order`.
    level_first, level_count = np.array([0]), np.array([n])
    node_lo, node_hi, node_count, node_link = [], [], [], []   # per level, later concatenated
    level_base = 0   # index of the first node of the current level
    depth = 0
    while len(level_first):
        depth += 1
        if depth > MAX_DEPTH:
            raise ValueError(f"BVH deeper than {MAX_DEPTH} levels")
        k = len(level_first)
        # This level's elements, gathered node after node (leaves of earlier levels keep their slots).
        offsets = np.cumsum(level_count) - level_count
        owner = np.repeat(np.arange(k), level_count)
        within = np.arange(len(owner)) - offsets[owner]
        slots = level_first[owner] + within
        active = order[slots]
        elem_lo, elem_hi, c = box_lo[active], box_hi[active], centers[active]
        lo = np.minimum.reduceat(elem_lo, offsets, axis=0)
        hi = np.maximum.reduceat(elem_hi, offsets, axis=0)
        c_lo = np.minimum.reduceat(c, offsets, axis=0)
        c_hi = np.maximum.reduceat(c, offsets, axis=0)
        extent = c_hi - c_lo
        # Bin every element on every axis, then per (node, axis, bin): count and box.
        scale = np.where(extent > 0, BINS / np.where(extent > 0, extent, 1.0), 0.0)
        bins = np.minimum(((c - c_lo[owner]) * scale[owner]).astype(np.int64), BINS - 1)   # (m, 3)
        best_cost = np.full(k, np.inf)
        best_axis = np.zeros(k, dtype=np.int64)
        best_split = np.zeros(k, dtype=np.int64)
        for axis in range(3):
            key = owner * BINS + bins[:, axis]
            counts = np.bincount(key, minlength=k * BINS).reshape(k, BINS)
            b_lo = np.full((k * BINS, 3), np.inf)
            b_hi = np.full((k * BINS, 3), -np.inf)
            np.minimum.at(b_lo, key, elem_lo)
            np.maximum.at(b_hi, key, elem_hi)
            b_lo, b_hi = b_lo.reshape(k, BINS, 3), b_hi.reshape(k, BINS, 3)
            left_n = np.cumsum(counts, axis=1)[:, :-1]
            right_n = np.cumsum(counts[:, ::-1], axis=1)[:, ::-1][:, 1:]
            left_area = _area(np.maximum.accumulate(b_hi, axis=1) - np.minimum.accumulate(b_lo, axis=1))[:, :-1]
            right_area = _area(np.maximum.accumulate(b_hi[:, ::-1], axis=1)
                               - np.minimum.accumulate(b_lo[:, ::-1], axis=1))[:, ::-1][:, 1:]
            cost = left_n * left_area + right_n * right_area
            cost = np.where((left_n > 0) & (right_n > 0), cost, np.inf)
            split = np.argmin(cost, axis=1)
            axis_cost = cost[np.arange(k), split]
            better = axis_cost < best_cost
            best_cost[better], best_axis[better], best_split[better] = axis_cost[better], axis, split[better]
        parent_area = np.maximum(_area(hi - lo), 1e-300)
        sah = TRAVERSAL_COST + best_cost / parent_area
        # Leaves: small nodes, and nodes no split improves; nodes whose centroids coincide (no bin
        # split exists) are halved in place instead, so no leaf grows large.
        unsplittable = ~np.isfinite(best_cost)
        leaf = (level_count <= MAX_LEAF) | ((sah >= level_count) & (level_count <= 4 * MAX_LEAF))
        interior = ~leaf
        # Partition each interior node's range: left elements first, stably.
        chosen = bins[np.arange(len(owner)), best_axis[owner]] > best_split[owner]
        halves = within >= level_count[owner] // 2
        goes_right = np.where(unsplittable[owner], halves, chosen) & interior[owner]
        order[slots] = active[np.lexsort((goes_right, owner))]
        left_count = level_count - np.bincount(owner, weights=goes_right, minlength=k).astype(np.int64)
        lo32, hi32 = _outward(lo, hi)
        interior_index = np.cumsum(interior) - 1
        next_base = level_base + k
        node_lo.append(lo32)
        node_hi.append(hi32)
        node_count.append(np.where(leaf, level_count, 0))
        node_link.append(np.where(leaf, level_first, next_base + 2 * interior_index))
        # Children of interior nodes, in the order their parents appear.
        first = level_first[interior]
        counts_left = left_count[interior]
        level_first = np.stack([first, first + counts_left], axis=1).ravel()
        level_count = np.stack([counts_left, level_count[interior] - counts_left], axis=1).ravel()
        level_base = next_base
    if len(order) >= 2 ** 24:
        raise ValueError("BVH indices must stay below 2^24 to be exact in float32 texels")
    return BVH(lo=np.concatenate(node_lo), hi=np.concatenate(node_hi), count=np.concatenate(node_count),
               link=np.concatenate(node_link), order=order,
               build_ms=(time.perf_counter() - start) * 1000.0)
