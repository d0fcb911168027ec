"""Bounding-volume hierarchy over spheres, built bottom-up with vectorised numpy.

The spheres are sorted by the Morton codes of their centres and clustered bottom-up by PLOC (Meister &
Bittner 2018, "Parallel Locally-Ordered Clustering for Bounding Volume Hierarchy Construction"): each round
every cluster pairs with the neighbour, within SEARCH_RADIUS places in Morton order, whose union has the
least surface area, all mutual pairs at once; Python runs once per round, numpy over all clusters. A node of at most MAX_LEAF spheres becomes a leaf where testing them all costs
no more than its subtree (the surface-area heuristic, bottom-up). The tree is laid out breadth-first with
every leaf's spheres contiguous. Against binned SAH trees (tests/bench/million.py) these trace the
sphereflakes about as fast and dense random clouds slower: the heuristic prices rays that pass through, and PLOC's
overlapping boxes cull less for rays that stop at the first sphere they meet.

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


def _sphere_boxes(centers: np.ndarray, radii: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """float64 sphere bounds rounded outward to float32, so that float32 boxes still contain the spheres
    (a min or max of rounded bounds is the rounded min or max: unions need no more rounding)."""
    bounds = []
    for sign, outward in ((-1.0, -np.inf), (1.0, np.inf)):
        exact = centers + sign * radii[:, None]
        rounded = exact.astype(np.float32)
        inside = rounded < exact if sign > 0 else rounded > exact
        np.nextafter(rounded, np.float32(outward), out=rounded, where=inside)
        bounds.append(rounded)
    return bounds[0], bounds[1]


def _area(extent: np.ndarray) -> np.ndarray:
    e = np.maximum(extent, 0.0)
    return e[..., 0] * e[..., 1] + e[..., 1] * e[..., 2] + e[..., 2] * e[..., 0]


MORTON_BITS = 10       # per axis: 30-bit Morton codes, which numpy sorts fastest
RUN_SIZE = 4           # spheres a run (PLOC's first clusters) holds at most: runs of 1 cost 3x the nodes and 2x the build
SEARCH_RADIUS = 16     # PLOC: each cluster looks this many places either way in Morton order for its neighbour


def _spread_bits(q: np.ndarray) -> np.ndarray:
    """10-bit integers with two zero bits after each bit, for interleaving three axes."""
    v = q.astype(np.uint32)
    for shift, mask in ((16, 0x030000FF), (8, 0x0300F00F), (4, 0x030C30C3), (2, 0x09249249)):
        v = (v | (v << np.uint32(shift))) & np.uint32(mask)
    return v


def morton_codes(centers: np.ndarray) -> np.ndarray:
    """30-bit Morton codes of the centres on a 1024^3 grid over their bounding cube."""
    lo = centers.min(axis=0)
    extent = max(float((centers.max(axis=0) - lo).max()), 1e-300)
    q = np.minimum((centers - lo) * ((1 << MORTON_BITS) / extent), (1 << MORTON_BITS) - 1)
    q = _spread_bits(q)
    return q[:, 0] << np.uint32(2) | q[:, 1] << np.uint32(1) | q[:, 2]


def _morton_split(codes: np.ndarray, first: np.ndarray, count: np.ndarray) -> np.ndarray:
    """Where each sorted range [first, first + count) splits: at its highest differing code bit, or in the
    middle where all its codes are equal."""
    differing = codes[first] ^ codes[first + count - 1]
    split = first + count // 2
    some = differing != 0
    bit = (np.frexp(differing[some].astype(np.float64))[1] - 1).astype(np.uint32)   # exact below 2^53
    upper = ((codes[first[some]] >> bit) | np.uint32(1)) << bit
    split[some] = np.searchsorted(codes, upper)
    return split


def _linear_tree(codes: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The linear BVH of the sorted codes (Lauterbach et al. 2009): ranges split at their highest
    differing bits down to runs of at most RUN_SIZE. Returns the runs' first indices (in order), the tree
    over them as ``children`` (nodes, 2; runs first, then interior nodes, the root last) and each node's
    sphere count. Its depth is at most the code bits plus log2 of the longest run of equal codes."""
    first, count, node = np.array([0]), np.array([len(codes)]), np.array([0])
    runs, pairs, sizes, next_node = [], [], [], 1   # nodes numbered from the root down while splitting
    while len(first):
        sizes.append(np.stack([node, count], 1))
        small = count <= RUN_SIZE
        runs.append(np.stack([first[small], node[small]], 1))
        first, count, parent = first[~small], count[~small], node[~small]
        split = _morton_split(codes, first, count)
        node = np.arange(next_node, next_node + 2 * len(first))
        next_node += len(node)
        pairs.append(np.stack([parent, node[0::2], node[1::2]], 1))
        first, count = np.stack([first, split], 1).ravel(), np.stack([split - first, first + count - split], 1).ravel()
    runs, pairs, sizes = np.concatenate(runs), np.concatenate(pairs), np.concatenate(sizes)
    runs = runs[np.argsort(runs[:, 0])]
    interior = next_node - len(runs)
    renumber = np.empty(next_node, dtype=np.int64)   # runs 0.. in order, interior nodes after, the root last
    renumber[runs[:, 1]] = np.arange(len(runs))
    interior_nodes = np.setdiff1d(np.arange(next_node), runs[:, 1], assume_unique=True)
    renumber[interior_nodes] = len(runs) + interior - 1 - np.arange(interior)
    children = np.full((next_node, 2), -1)
    children[renumber[pairs[:, 0]]] = renumber[pairs[:, 1:]]
    size = np.empty(next_node, dtype=np.int64)
    size[renumber[sizes[:, 0]]] = sizes[:, 1]
    return runs[:, 0], children, size


def _clustered_leaves(run_size: np.ndarray, run_area: np.ndarray, rounds: list) -> tuple[np.ndarray, np.ndarray]:
    """Every node of the clustered tree's sphere count, and whether it is a leaf: a node of at most MAX_LEAF
    spheres whose test of them all costs no more (by the surface-area heuristic) than its subtree's."""
    merges = sum(len(pairs) for pairs, _ in rounds)
    sizes = np.concatenate([run_size, np.zeros(merges, dtype=np.int64)])
    area = np.concatenate([run_area, np.zeros(merges)])
    cost = sizes.astype(np.float64)        # per unit of the node's area: a run is a leaf
    leaf = np.concatenate([np.ones(len(run_size), dtype=bool), np.zeros(merges, dtype=bool)])
    merged = len(run_size)
    for pairs, pair_area in rounds:   # each round merges clusters of earlier rounds
        new = slice(merged, merged + len(pairs))
        left, right = pairs[:, 0], pairs[:, 1]
        sizes[new], area[new] = sizes[left] + sizes[right], pair_area
        split = TRAVERSAL_COST + (area[left] * cost[left] + area[right] * cost[right]) / np.maximum(pair_area, 1e-300)
        leaf[new] = (sizes[new] <= MAX_LEAF) & (sizes[new] <= split)
        cost[new] = np.where(leaf[new], sizes[new], split)
        merged += len(pairs)
    return sizes, leaf


def _cluster(boxes: np.ndarray) -> list[np.ndarray]:
    """Parallel locally-ordered clustering (Meister & Bittner 2018) of boxes in Morton order (``boxes``:
    (6, k) float32 rows min x, y, z, max x, y, z; consumed): each round, every cluster finds the neighbour
    within SEARCH_RADIUS whose union with it has the least surface area, and mutual pairs merge. Returns
    each round's merges as (pairs, 2) cluster numbers and the merged boxes' surface areas; the boxes are
    numbered 0.. and each round's new clusters after all earlier ones."""
    ids = np.arange(boxes.shape[1])
    next_id, rounds = len(ids), []
    while len(ids) > 1:
        nearest = _nearest_neighbours(boxes)
        k = len(ids)
        left = np.flatnonzero((nearest[nearest] == np.arange(k)) & (np.arange(k) < nearest))
        right = nearest[left]
        boxes[:3, left] = np.minimum(boxes[:3, left], boxes[:3, right])
        boxes[3:, left] = np.maximum(boxes[3:, left], boxes[3:, right])
        rounds.append((np.stack([ids[left], ids[right]], 1), _area((boxes[3:, left] - boxes[:3, left]).T)))
        ids[left] = np.arange(next_id, next_id + len(left))
        next_id += len(left)
        kept = np.ones(k, dtype=bool)
        kept[right] = False
        ids, boxes = ids[kept], boxes[:, kept]
    return rounds


def _nearest_neighbours(boxes: np.ndarray) -> np.ndarray:
    """For each box, the index of the box within SEARCH_RADIUS places whose union with it has the least
    surface area (ties go to the left one, so that mutual pairs stay mutual). Written with out= buffers:
    the loop runs over millions of boxes."""
    k = boxes.shape[1]
    places = np.arange(k)
    best, nearest = np.full(k, np.inf, dtype=np.float32), places.copy()
    extent, low = np.empty((3, k), np.float32), np.empty((3, k), np.float32)
    area, sum_yz, closer = np.empty(k, np.float32), np.empty(k, np.float32), np.empty(k, bool)
    for distance in range(1, min(SEARCH_RADIUS, k - 1) + 1):
        n = k - distance
        e, a, yz, c = extent[:, :n], area[:n], sum_yz[:n], closer[:n]
        np.maximum(boxes[3:, :n], boxes[3:, distance:], out=e)
        e -= np.minimum(boxes[:3, :n], boxes[:3, distance:], out=low[:, :n])
        np.add(e[1], e[2], out=yz)
        np.multiply(e[0], yz, out=a)
        np.multiply(e[1], e[2], out=yz)
        a += yz
        np.less(a, best[:n], out=c)   # box i's right-hand neighbour i + distance
        np.copyto(best[:n], a, where=c)
        np.copyto(nearest[:n], places[distance:], where=c)
        np.less_equal(a, best[distance:], out=c)   # box i + distance's left-hand one
        np.copyto(best[distance:], a, where=c)
        np.copyto(nearest[distance:], places[:n], where=c)
    return nearest


def _breadth_first(children: np.ndarray, sizes: np.ndarray, leaves: np.ndarray,
                   run_first: np.ndarray) -> tuple[np.ndarray, ...]:
    """A tree over the runs (``children``: runs first, the root last; ``leaves``: the nodes that are leaves,
    if reached) laid out breadth-first, each leaf's spheres contiguous: (count, link, level_starts) as BVH
    holds them, and each sphere slot's place in Morton order. Nodes under a leaf are walked only to place
    their spheres. Raises ValueError where the tree is deeper than MAX_DEPTH."""
    slot_places = np.empty(sizes[-1], dtype=np.int64)
    node, first, emitted = np.array([len(children) - 1]), np.array([0]), np.array([True])
    counts, links = [], []
    base = 0
    while len(node):
        leaf = leaves[node]
        shown, shown_leaf = node[emitted], leaf[emitted]
        if len(shown):
            if len(counts) == MAX_DEPTH:
                raise ValueError(f"BVH deeper than {MAX_DEPTH} levels")
            counts.append(np.where(shown_leaf, sizes[shown], 0))
            links.append(np.where(shown_leaf, first[emitted], base + len(shown) + 2 * (np.cumsum(~shown_leaf) - 1)))
            base += len(shown)
        run = node < len(run_first)
        span = sizes[node[run]]
        within = np.arange(span.sum()) - np.repeat(np.cumsum(span) - span, span)
        slot_places[np.repeat(first[run], span) + within] = np.repeat(run_first[node[run]], span) + within
        parent = ~run
        pair = children[node[parent]]
        first = np.stack([first[parent], first[parent] + sizes[pair[:, 0]]], 1).ravel()
        emitted = np.repeat(emitted[parent] & ~leaf[parent], 2)
        node = pair.ravel()
        shown_first = np.argsort(~emitted, kind="stable")   # links count the emitted children first
        node, first, emitted = node[shown_first], first[shown_first], emitted[shown_first]
    return (np.concatenate(counts), np.concatenate(links), np.cumsum([0] + [len(level) for level in counts]),
            slot_places)


def build_bvh(centers: np.ndarray, radii: np.ndarray) -> BVH:
    """The tree over these spheres: Morton-ordered runs of RUN_SIZE spheres, clustered bottom-up;
    the linear BVH over the runs where clustering nests deeper than the shader's stack allows (spheres
    inside much larger ones chain up one per round)."""
    start = time.perf_counter()
    codes = morton_codes(centers)
    morton_order = np.argsort(codes)
    codes = codes[morton_order]
    run_first, linear, linear_sizes = _linear_tree(codes)
    box_lo, box_hi = _sphere_boxes(centers, radii)
    box_lo, box_hi = box_lo[morton_order], box_hi[morton_order]
    runs = np.concatenate([np.minimum.reduceat(box_lo, run_first, axis=0).T,
                           np.maximum.reduceat(box_hi, run_first, axis=0).T])
    run_area = _area((runs[3:] - runs[:3]).T.astype(np.float64))
    rounds = _cluster(runs)
    clustered = np.concatenate([np.full((len(run_first), 2), -1)] + [pairs for pairs, _ in rounds])
    try:
        count, link, level_starts, places = _breadth_first(
            clustered, *_clustered_leaves(linear_sizes[:len(run_first)], run_area, rounds), run_first)
    except ValueError:
        count, link, level_starts, places = _breadth_first(linear, linear_sizes, linear_sizes <= MAX_LEAF,
                                                           run_first)
    tree = _fitted(count, link, morton_order[places], level_starts, box_lo[places], box_hi[places])
    tree.build_ms = (time.perf_counter() - start) * 1000.0
    return tree


def refit_bvh(bvh: BVH, centers: np.ndarray, radii: np.ndarray) -> BVH:
    """``bvh``'s tree over spheres that moved or changed size (the same spheres, in number and
    order): the same leaves, their boxes recomputed bottom-up. Much cheaper than a build; the tree
    gets worse as spheres move away from where it was built (compare :attr:`BVH.cost`)."""
    start = time.perf_counter()
    box_lo, box_hi = _sphere_boxes(centers[bvh.order], radii[bvh.order])
    tree = _fitted(bvh.count, bvh.link, bvh.order, bvh.level_starts, box_lo, box_hi)
    tree.build_ms = (time.perf_counter() - start) * 1000.0
    return tree


def _fitted(count: np.ndarray, link: np.ndarray, order: np.ndarray, level_starts: np.ndarray,
            box_lo: np.ndarray, box_hi: np.ndarray) -> BVH:
    """The tree with its boxes: leaves bound their spheres (``box_lo``, ``box_hi``: float32, in slot
    order), interior nodes their children, deepest level first."""
    lo, hi = np.empty((len(count), 3), dtype=np.float32), np.empty((len(count), 3), dtype=np.float32)
    leaves = np.flatnonzero(count > 0)
    leaves = leaves[np.argsort(link[leaves])]   # the leaves' slot ranges tile the sphere order
    lo[leaves] = np.minimum.reduceat(box_lo, link[leaves], axis=0)
    hi[leaves] = np.maximum.reduceat(box_hi, link[leaves], axis=0)
    for first, end in zip(level_starts[-2::-1], level_starts[:0:-1]):
        nodes = first + np.flatnonzero(count[first:end] == 0)
        left = link[nodes]
        lo[nodes] = np.minimum(lo[left], lo[left + 1])
        hi[nodes] = np.maximum(hi[left], hi[left + 1])
    return BVH(lo=lo, hi=hi, count=count, link=link, order=order, level_starts=level_starts)
