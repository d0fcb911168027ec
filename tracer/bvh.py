"""Bounding-volume hierarchy over spheres: the tree (built by tracer/bvh_build.py), its refit, and the
records the shader walks.

Nodes are laid out breadth-first, an interior node's children next to each other and every leaf's spheres
contiguous.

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

from .memory import small_pages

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
        area = surface_area(self.hi.astype(np.float64) - self.lo)
        per_node = np.where(self.count > 0, area * self.count, area * TRAVERSAL_COST)
        return float(per_node.sum() / max(area[0], 1e-300))

    @property
    def node_count(self) -> int:
        return len(self.lo)

    def _wide_nodes(self) -> tuple[np.ndarray, np.ndarray]:
        """The 4-wide tree the shader walks: its nodes (binary interior nodes, breadth-first) and each
        one's up to four children (binary nodes; -1: none), found by opening the child with the largest
        surface area until four are held or only leaves are left."""
        area = surface_area(self.hi.astype(np.float64) - self.lo)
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
    @small_pages()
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


def sphere_boxes(centers: np.ndarray, radii: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """float32 sphere bounds widened so that they contain the exact spheres: rounding centre and radius to
    float32 and taking c -+ r errs by at most 2^-24 (|c| + r + |c -+ r|), the widening's own subtraction by
    2^-24 (|c -+ r| + slack), and the slack 2^-22 (|c| + r) covers both. Boxes grow by about 2.4e-7 of
    |c| + r; float32 throughout is 6x faster than rounding exact float64 bounds outward at 5 million spheres.
    A min or max of widened bounds is itself widened: unions need no more care."""
    c, r = centers.astype(np.float32), radii.astype(np.float32)[:, None]
    slack = np.abs(c)
    slack += r
    slack *= np.float32(2.0 ** -22)
    lo, hi = c - r, c + r
    lo -= slack
    hi += slack
    return lo, hi


def surface_area(extent: np.ndarray) -> np.ndarray:
    e = np.maximum(extent, 0.0)
    return e[..., 0] * e[..., 1] + e[..., 1] * e[..., 2] + e[..., 2] * e[..., 0]


@small_pages()
def refit_bvh(bvh: BVH, centers: np.ndarray, radii: np.ndarray) -> BVH:
    """``bvh``'s tree over spheres that moved or changed size (the same spheres, in number and
    order): the same leaves, their boxes recomputed bottom-up. Much cheaper than a build; the tree
    gets worse as spheres move away from where it was built (compare :attr:`BVH.cost`)."""
    start = time.perf_counter()
    box_lo, box_hi = sphere_boxes(centers[bvh.order], radii[bvh.order])
    tree = fitted_tree(bvh.count, bvh.link, bvh.order, bvh.level_starts, box_lo, box_hi)
    tree.build_ms = (time.perf_counter() - start) * 1000.0
    return tree


def fitted_tree(count: np.ndarray, link: np.ndarray, order: np.ndarray, level_starts: np.ndarray,
                box_lo: np.ndarray, box_hi: np.ndarray) -> BVH:
    """The tree with its boxes: leaves bound their spheres (``box_lo``, ``box_hi``: float32, in slot
    order), interior nodes their children, deepest level first. Breadth-first, a level's nodes are its upper
    level's interior nodes' children pair by pair, in order: each level is bounded from strided slices of
    the next, without gathers (4x faster at millions of nodes)."""
    lo, hi = np.empty((len(count), 3), dtype=np.float32), np.empty((len(count), 3), dtype=np.float32)
    leaves = np.flatnonzero(count > 0)
    leaves = leaves[np.argsort(link[leaves])]   # the leaves' slot ranges tile the sphere order
    lo[leaves] = np.minimum.reduceat(box_lo, link[leaves], axis=0)
    hi[leaves] = np.maximum.reduceat(box_hi, link[leaves], axis=0)
    for first, end, below_end in zip(level_starts[-3::-1], level_starts[-2:0:-1], level_starts[:1:-1]):
        nodes = first + np.flatnonzero(count[first:end] == 0)
        lo[nodes] = np.minimum(lo[end:below_end:2], lo[end + 1:below_end:2])
        hi[nodes] = np.maximum(hi[end:below_end:2], hi[end + 1:below_end:2])
    return BVH(lo=lo, hi=hi, count=count, link=link, order=order, level_starts=level_starts)
