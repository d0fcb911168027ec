"""The BVH's construction, vectorised with numpy over whole rounds.

The spheres are sorted by the Morton codes of their centres, cut into runs of at most RUN_SIZE at their
highest differing code bits, and the runs clustered bottom-up by PLOC (Meister & Bittner 2018, "Parallel
Locally-Ordered Clustering for Bounding Volume Hierarchy Construction"): each round every cluster pairs with
the neighbour, within SEARCH_RADIUS places in Morton order, whose union has the least surface area, all
mutual pairs at once; Python runs once per round, numpy over all clusters. A node of at most MAX_LEAF
spheres becomes a leaf where testing them all costs no more than its subtree (the surface-area heuristic,
bottom-up). Where clustering nests deeper than the shader's stack allows, the linear BVH over the same runs
serves instead. Against binned SAH trees (tests/bench/million.py) these trace the sphereflakes about as fast
and dense random clouds slower: the heuristic prices rays that pass through, and PLOC's overlapping boxes
cull less for rays that stop at the first sphere they meet.
"""

from __future__ import annotations

import time
from typing import NamedTuple

import numpy as np

from .bvh import BVH, MAX_DEPTH, MAX_LEAF, TRAVERSAL_COST, fitted_tree, sphere_boxes, surface_area
from .memory import small_pages

MORTON_BITS = 10       # per axis: 30-bit Morton codes, which numpy sorts fastest
RUN_SIZE = 4           # spheres a run (PLOC's first clusters) holds at most: runs of 1 cost 3x the nodes and 2x the build
SEARCH_RADIUS = 16     # PLOC: each cluster looks this many places either way in Morton order for its neighbour
NEIGHBOUR_CHUNK = 32768   # boxes whose neighbours are found together (see _nearest_neighbours)


def _spread_bits(q: np.ndarray) -> np.ndarray:
    """10-bit integers with two zero bits after each bit, for interleaving three axes."""
    v = q.astype(np.uint32)
    for shift, mask in ((16, 0x030000FF), (8, 0x0300F00F), (4, 0x030C30C3), (2, 0x09249249)):
        v = (v | (v << np.uint32(shift))) & np.uint32(mask)
    return v


SPREAD_BITS = _spread_bits(np.arange(1 << MORTON_BITS))   # a table: one gather an axis beats the shifts


def morton_codes(centers: np.ndarray) -> np.ndarray:
    """30-bit Morton codes of the centres on a 1024^3 grid over their bounding cube."""
    lo = centers.min(axis=0)
    extent = max(float((centers.max(axis=0) - lo).max()), 1e-300)
    q = ((centers - lo) * ((1 << MORTON_BITS) / extent)).astype(np.uint32)
    np.minimum(q, (1 << MORTON_BITS) - 1, out=q)
    spread = SPREAD_BITS[q]
    spread[:, 0] <<= np.uint32(2)
    spread[:, 1] <<= np.uint32(1)
    return np.bitwise_or.reduce(spread, axis=1)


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


class _LinearSplits(NamedTuple):
    """The linear BVH of sorted codes as its splits recorded it: nodes numbered from the root down."""
    runs: np.ndarray    # (runs, 2): each run's first index and node, in order
    pairs: np.ndarray   # (interior nodes, 3): a node and its two children
    sizes: np.ndarray   # (nodes, 2): a node and its sphere count
    nodes: int


def _linear_splits(codes: np.ndarray) -> _LinearSplits:
    """Ranges of the sorted codes split at their highest differing bits (Lauterbach et al. 2009) down to runs
    of at most RUN_SIZE: the runs PLOC clusters, and the linear BVH over them (:func:`_linear_tree`)."""
    first, count, node = np.array([0]), np.array([len(codes)]), np.array([0])
    runs, pairs, sizes, next_node = [], [], [], 1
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
    runs = np.concatenate(runs)
    return _LinearSplits(runs[np.argsort(runs[:, 0])], np.concatenate(pairs), np.concatenate(sizes), next_node)


def _linear_tree(splits: _LinearSplits) -> tuple[np.ndarray, np.ndarray]:
    """The linear BVH over the runs as ``children`` (nodes, 2; runs first, then interior nodes, the root last)
    and each node's sphere count. Its depth is at most the code bits plus log2 of the longest run of equal
    codes."""
    runs, interior = splits.runs, splits.nodes - len(splits.runs)
    renumber = np.empty(splits.nodes, dtype=np.int64)   # runs 0.. in order, interior nodes after, the root last
    renumber[runs[:, 1]] = np.arange(len(runs))
    interior_nodes = np.setdiff1d(np.arange(splits.nodes), runs[:, 1], assume_unique=True)
    renumber[interior_nodes] = len(runs) + interior - 1 - np.arange(interior)
    children = np.full((splits.nodes, 2), -1)
    children[renumber[splits.pairs[:, 0]]] = renumber[splits.pairs[:, 1:]]
    size = np.empty(splits.nodes, dtype=np.int64)
    size[renumber[splits.sizes[:, 0]]] = splits.sizes[:, 1]
    return children, size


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
        rounds.append((np.stack([ids[left], ids[right]], 1), surface_area((boxes[3:, left] - boxes[:3, left]).T)))
        ids[left] = np.arange(next_id, next_id + len(left))
        next_id += len(left)
        kept = np.ones(k, dtype=bool)
        kept[right] = False
        ids, boxes = ids[kept], boxes[:, kept]
    return rounds


def _nearest_neighbours(boxes: np.ndarray) -> np.ndarray:
    """For each box, the index of the box within SEARCH_RADIUS places whose union with it has the least
    surface area (ties go to the left one, so that mutual pairs stay mutual). Boxes are taken a chunk of
    NEIGHBOUR_CHUNK at a time, every distance for the chunk before the next, so that its rows stay in the
    CPU's cache (1.6x faster than whole rows at millions of boxes); each box is offered its candidates in the
    same order either way (nearer first, the right-hand one before the left-hand one), so ties fall alike."""
    k = boxes.shape[1]
    places = np.arange(k)
    best, nearest = np.full(k, np.inf, dtype=np.float32), places.copy()
    radius = min(SEARCH_RADIUS, k - 1)
    rows = NEIGHBOUR_CHUNK + radius
    scratch = (np.empty((3, rows), np.float32), np.empty((3, rows), np.float32), np.empty(rows, np.float32),
               np.empty(rows, np.float32), np.empty(rows, bool))
    for start in range(0, k, NEIGHBOUR_CHUNK):
        stop = min(start + NEIGHBOUR_CHUNK, k)
        for distance in range(1, radius + 1):
            _offer_neighbours(boxes, best, nearest, places, start, stop, distance, scratch)
    return nearest


def _offer_neighbours(boxes, best, nearest, places, start: int, stop: int, distance: int, scratch) -> None:
    """Offer each box i in [start, stop) its neighbours i + distance, then i - distance: the unions' surface
    areas of the pairs (i, i + distance) for i from start - distance, written with out= buffers."""
    k = boxes.shape[1]
    first, end = max(start - distance, 0), min(stop, k - distance)   # pairs (i, i + distance), i in [first, end)
    if end <= first:
        return
    n = end - first
    extent, low, area, sum_yz, closer = (buffer[..., :n] for buffer in scratch)
    np.maximum(boxes[3:, first:end], boxes[3:, first + distance:end + distance], out=extent)
    extent -= np.minimum(boxes[:3, first:end], boxes[:3, first + distance:end + distance], out=low)
    np.add(extent[1], extent[2], out=sum_yz)
    np.multiply(extent[0], sum_yz, out=area)
    np.multiply(extent[1], extent[2], out=sum_yz)
    area += sum_yz
    left = slice(start - first, n)   # box i in the chunk, its right-hand neighbour i + distance
    shown = slice(start, end)
    np.less(area[left], best[shown], out=closer[left])
    np.copyto(best[shown], area[left], where=closer[left])
    np.copyto(nearest[shown], places[start + distance:end + distance], where=closer[left])
    right = slice(0, max(min(stop - distance, end) - first, 0))   # box i + distance in the chunk
    targets = slice(first + right.start + distance, first + right.stop + distance)
    np.less_equal(area[right], best[targets], out=closer[right])
    np.copyto(best[targets], area[right], where=closer[right])
    np.copyto(nearest[targets], places[first + right.start:first + right.stop], where=closer[right])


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


@small_pages()
def build_bvh(centers: np.ndarray, radii: np.ndarray) -> BVH:
    """The tree over these spheres: Morton-ordered runs of RUN_SIZE spheres, clustered bottom-up;
    the linear BVH over the runs where clustering nests deeper than the shader's stack allows (spheres
    inside much larger ones chain up one per round)."""
    start = time.perf_counter()
    codes = morton_codes(centers)
    morton_order = np.argsort(codes)
    codes = codes[morton_order]
    splits = _linear_splits(codes)
    run_first = splits.runs[:, 0]
    box_lo, box_hi = sphere_boxes(centers, radii)
    box_lo, box_hi = box_lo[morton_order], box_hi[morton_order]
    runs = np.concatenate([np.minimum.reduceat(box_lo, run_first, axis=0).T,
                           np.maximum.reduceat(box_hi, run_first, axis=0).T])
    run_area = surface_area((runs[3:] - runs[:3]).T.astype(np.float64))
    rounds = _cluster(runs)
    clustered = np.concatenate([np.full((len(run_first), 2), -1)] + [pairs for pairs, _ in rounds])
    try:
        count, link, level_starts, places = _breadth_first(
            clustered, *_clustered_leaves(np.diff(run_first, append=len(codes)), run_area, rounds), run_first)
    except ValueError:   # only then is the linear tree laid out
        linear, linear_sizes = _linear_tree(splits)
        count, link, level_starts, places = _breadth_first(linear, linear_sizes, linear_sizes <= MAX_LEAF,
                                                           run_first)
    tree = fitted_tree(count, link, morton_order[places], level_starts, box_lo[places], box_hi[places])
    tree.build_ms = (time.perf_counter() - start) * 1000.0
    return tree
