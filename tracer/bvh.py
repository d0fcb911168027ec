"""Bounding-volume hierarchy over spheres: binned SAH, built breadth-first with numpy.

All nodes of one tree level are split together with vectorised numpy (segmented reductions over a
permutation in which every node owns a contiguous range), so Python runs once per level, not per node.
Spheres are reordered so that every leaf's spheres are contiguous.

The shader walks a 4-wide tree collapsed from the binary one (each wide node opens its largest interior
children until it holds four): half as many visits per ray, each testing four boxes from the texels it
fetches anyway; on llvmpipe a visit's loads, stack traffic and divergent branching cost more than its box
tests. One record of four RGBA32UI texels (64 bytes) per wide node; the children's boxes are quantised to
8 bits per plane on a grid over the node's own box (after Ylitie, Karras & Laine 2017, "Efficient
incoherent ray traversal on GPUs through compressed wide BVHs"):
  texel 0: xyz = the node's min corner (float32 bits), w = the grid step per axis as three float32
           exponent bytes (the step is a power of two: plane q lies at min + q * step)
  texel 1: x, y, z = min planes on x, y, z; byte k holds child k's; w = max planes on x
  texel 2: x, y = max planes on y, z; z, w = items of children 0 and 1
  texel 3: x, y = items of children 2 and 3; z, w unused
An item is (first sphere << 5) | sphere count for a leaf, (record << 5) for a wide node, 0 for no child.
Planes are rounded outward and checked exactly (min + q * step as a float64 sum and its rounding
error), so every box contains its child's spheres; the shader bounds its own rounding (bvh.glsl,
visit_record). A traversal keeps at most one pending child per binary level of its path (a wide node's
extra children are the siblings of the binary nodes it opened), so MAX_DEPTH bounds the shader's stack.
The shader gets COUNT_BITS, EMPTY_ITEM, RECORD_TEXELS and STACK_SIZE from here through tracer/program.py's
#defines; its vec4s assume WIDTH = 4.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from functools import cached_property

import numpy as np

BINS = 16
MAX_LEAF = 4            # a node this small becomes a leaf
TRAVERSAL_COST = 1.0    # SAH: cost of visiting a node, relative to one ray-sphere test
WIDTH = 4               # children per record
RECORD_TEXELS = 4       # RGBA32UI texels per record
COUNT_BITS = 5          # an item: (first sphere or record) << COUNT_BITS | sphere count (0: a record)
EMPTY_ITEM = 0          # record 0, the root, is nobody's child: item 0 marks an absent child
GRID_STEPS = 255        # 8-bit planes
STACK_SIZE = 64         # entries of the shader's traversal stack
# A path holds at most one pending child per binary level, and a visit writes WIDTH - 1 entries above
# the stack's top before it claims them.
MAX_DEPTH = STACK_SIZE - WIDTH


@dataclass
class BVH:
    """Nodes in breadth-first order, an interior node's children next to each other."""
    lo: np.ndarray       # (nodes, 3) float32 bounds, rounded outward
    hi: np.ndarray
    count: np.ndarray    # spheres in a leaf; 0 for an interior node
    link: np.ndarray     # a leaf's first sphere slot, or an interior node's left child
    order: np.ndarray    # sphere index in the scene for each BVH sphere slot
    level_starts: np.ndarray   # index of each tree level's first node (and the node count last)
    build_ms: float = 0.0

    @property
    def cost(self) -> float:
        """The surface-area cost of a ray through the root box: interior visits plus sphere tests."""
        area = _area(self.hi.astype(np.float64) - self.lo)
        per_node = np.where(self.count > 0, area * self.count, area * TRAVERSAL_COST)
        return float(per_node.sum() / max(area[0], 1e-300))

    @property
    def node_count(self) -> int:
        return len(self.lo)

    def _wide_nodes(self) -> tuple[np.ndarray, np.ndarray]:
        """The 4-wide tree the shader walks: its nodes (binary interior nodes, breadth-first) and each
        one's up to four children (binary nodes; -1: none), found by opening the child with the largest
        surface area until four are held or only leaves are left."""
        area = _area(self.hi.astype(np.float64) - self.lo)
        if self.count[0] > 0:   # a single leaf: one record holding it
            return np.array([0]), np.array([[0, -1, -1, -1]])
        frontier, nodes, children = np.array([0]), [], []
        while len(frontier):
            slots = np.full((len(frontier), WIDTH), -1)
            slots[:, 0], slots[:, 1] = self.link[frontier], self.link[frontier] + 1
            for free in range(2, WIDTH):
                held = np.maximum(slots, 0)
                score = np.where((slots >= 0) & (self.count[held] == 0), area[held], -1.0)
                pick = np.argmax(score, axis=1)
                rows = np.flatnonzero(score[np.arange(len(slots)), pick] >= 0)
                opened = slots[rows, pick[rows]]
                slots[rows, pick[rows]], slots[rows, free] = self.link[opened], self.link[opened] + 1
            nodes.append(frontier)
            children.append(slots)
            frontier = slots[(slots >= 0) & (self.count[np.maximum(slots, 0)] == 0)]
        return np.concatenate(nodes), np.concatenate(children)

    @cached_property
    def records(self) -> np.ndarray:
        """The shader's layout: (4 * records, 4) uint32, one record per 4-wide node (see above)."""
        if self.count.max() >= 1 << COUNT_BITS or len(self.order) >= 1 << (32 - COUNT_BITS):
            raise ValueError(f"BVH leaves must hold < {1 << COUNT_BITS} spheres and the scene < "
                             f"{1 << (32 - COUNT_BITS)} spheres")
        nodes, slots = self._wide_nodes()
        record_of = np.zeros(len(self.lo), dtype=np.uint32)
        record_of[nodes] = np.arange(len(nodes))
        origin, step, exponent = _grid(self.lo[nodes], self.hi[nodes])
        words = np.zeros((len(nodes), 4 * RECORD_TEXELS), dtype=np.uint32)
        words[:, :3] = origin.view(np.uint32)
        words[:, 3] = exponent[:, 0] | exponent[:, 1] << 8 | exponent[:, 2] << 16
        for k in range(WIDTH):
            present = slots[:, k] >= 0
            child = np.where(present, slots[:, k], nodes)   # an absent child: its node's box, unused
            planes = np.concatenate([_quantise(self.lo[child], origin, step, round_up=False),
                                     _quantise(self.hi[child], origin, step, round_up=True)], axis=1)
            words[:, 4:10] |= planes << np.uint32(8 * k)
            target = np.where(self.count[child] > 0, self.link[child], record_of[child]).astype(np.uint32)
            item = target << COUNT_BITS | self.count[child].astype(np.uint32)
            words[:, 10 + k] = np.where(present, item, EMPTY_ITEM)
        return words.reshape(-1, 4)



def _grid(lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per node: float32 origin (its min corner), a power-of-two step per axis whose 255 steps reach
    its max corner, and that step's biased float32 exponent."""
    lo, hi = lo.astype(np.float64), hi.astype(np.float64)
    extent = np.maximum(hi - lo, np.finfo(np.float32).tiny)
    exponent = np.ceil(np.log2(extent / GRID_STEPS)).astype(np.int64)
    exponent += ~_reaches(lo, GRID_STEPS * np.ldexp(1.0, exponent), hi, upward=True)  # log2 rounds
    exponent = np.clip(exponent, -126, 127)
    step = np.ldexp(1.0, exponent)
    assert np.all(_reaches(lo, GRID_STEPS * step, hi, upward=True))
    return lo.astype(np.float32), step.astype(np.float32), (exponent + 127).astype(np.uint32)


def _quantise(plane: np.ndarray, origin: np.ndarray, step: np.ndarray, round_up: bool) -> np.ndarray:
    """Grid index of each plane, rounded outward: origin + q * step lies on the outer side of the plane."""
    origin, step, plane = origin.astype(np.float64), step.astype(np.float64), plane.astype(np.float64)
    q = (plane - origin) / step
    q = np.clip(np.ceil(q) if round_up else np.floor(q), 0, GRID_STEPS)
    q = np.clip(q + np.where(_reaches(origin, q * step, plane, round_up), 0, 1 if round_up else -1), 0, GRID_STEPS)
    assert np.all(_reaches(origin, q * step, plane, round_up))
    return q.astype(np.uint32)


def _reaches(origin: np.ndarray, offset: np.ndarray, plane: np.ndarray, upward: bool) -> np.ndarray:
    """Whether the exact origin + offset lies at or beyond `plane` (above it if `upward`, else below):
    the float64 sum and its exact rounding error (Knuth's TwoSum) decide, so no rounding can flip it."""
    total = origin + offset
    virtual = total - origin
    error = (origin - (total - virtual)) + (offset - virtual)
    if upward:
        return (total > plane) | ((total == plane) & (error >= 0))
    return (total < plane) | ((total == plane) & (error <= 0))


def _outward(lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """float64 bounds rounded outward to float32, so that the float32 boxes still contain the spheres."""
    lo32, hi32 = lo.astype(np.float32), hi.astype(np.float32)
    lo32 = np.where(lo32 > lo, np.nextafter(lo32, np.float32(-np.inf)), lo32)
    hi32 = np.where(hi32 < hi, np.nextafter(hi32, np.float32(np.inf)), hi32)
    return lo32, hi32


def _area(extent: np.ndarray) -> np.ndarray:
    e = np.maximum(extent, 0.0)
    return e[..., 0] * e[..., 1] + e[..., 1] * e[..., 2] + e[..., 2] * e[..., 0]


def _best_splits(owner: np.ndarray, k: int, c: np.ndarray, c_lo: np.ndarray, extent: np.ndarray,
                 elem_lo: np.ndarray, elem_hi: np.ndarray):
    """Binned SAH for the k nodes of a level at once: each element's bin on every axis, and per node the
    cheapest split's cost (inf: none), axis and bin."""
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
    return bins, best_cost, best_axis, best_split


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
        bins, best_cost, best_axis, best_split = _best_splits(owner, k, c, c_lo, c_hi - c_lo, elem_lo, elem_hi)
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
    level_starts = np.cumsum([0] + [len(level) for level in node_lo])
    return BVH(lo=np.concatenate(node_lo), hi=np.concatenate(node_hi), count=np.concatenate(node_count),
               link=np.concatenate(node_link), order=order, level_starts=level_starts,
               build_ms=(time.perf_counter() - start) * 1000.0)


def refit_bvh(bvh: BVH, centers: np.ndarray, radii: np.ndarray) -> BVH:
    """``bvh``'s tree over spheres that moved or changed size (the same spheres, in number and
    order): the same leaves, their boxes recomputed bottom-up. Much cheaper than a build; the tree
    gets worse as spheres move away from where it was built (compare :attr:`BVH.cost`)."""
    start = time.perf_counter()
    box_lo, box_hi = (centers - radii[:, None])[bvh.order], (centers + radii[:, None])[bvh.order]
    lo, hi = np.empty((bvh.node_count, 3)), np.empty((bvh.node_count, 3))
    leaves = np.flatnonzero(bvh.count > 0)
    leaves = leaves[np.argsort(bvh.link[leaves])]   # the leaves' slot ranges tile the sphere order
    lo[leaves] = np.minimum.reduceat(box_lo, bvh.link[leaves], axis=0)
    hi[leaves] = np.maximum.reduceat(box_hi, bvh.link[leaves], axis=0)
    for first, end in zip(bvh.level_starts[-2::-1], bvh.level_starts[:0:-1]):   # deepest level first
        nodes = np.arange(first, end)
        nodes = nodes[bvh.count[nodes] == 0]
        left = bvh.link[nodes]
        lo[nodes] = np.minimum(lo[left], lo[left + 1])
        hi[nodes] = np.maximum(hi[left], hi[left + 1])
    lo32, hi32 = _outward(lo, hi)
    return BVH(lo=lo32, hi=hi32, count=bvh.count, link=bvh.link, order=bvh.order, level_starts=bvh.level_starts,
               build_ms=(time.perf_counter() - start) * 1000.0)
