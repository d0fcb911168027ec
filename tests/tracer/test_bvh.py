"""BVH: same nearest hits as brute force, shadow any-hit visibility, sound layout, sphereflake counts."""

from fractions import Fraction

import numpy as np
import pytest

from tracer import Camera, Material, PointLight, RenderSettings, Renderer, Scene, Spheres, World
from tracer.bvh import refit_bvh, sphere_boxes
from tracer import bvh_build
from tracer.bvh_build import build_bvh
from tracer.sphereflake import sphereflake


def random_scene(seed: int, count: int) -> Scene:
    rng = np.random.default_rng(seed)
    centers = rng.uniform(-4, 4, (count, 3)) * [1, 1, 0.5] + [0, 8, 0]
    radii = rng.uniform(0.05, 0.4, count) * rng.choice([0.1, 1.0, 2.0], count)
    materials = [Material(name="diffuse", color=np.array([0.8, 0.5, 0.3]), ks=0.3),
                 Material(name="mirror", kd=0.2, kr=0.8, fresnel="none"),
                 Material(name="glass", kd=0.0, ks=1.0, kr=1.0, kt=1.0, ior=1.5)]
    return Scene(Camera(position=np.zeros(3), forward=np.array([0.0, 1.0, 0.0]), fov_deg=70.0),
                 Spheres(centers, radii, rng.integers(0, 3, count)), materials,
                 [PointLight(position=np.array([3.0, 2.0, 6.0]), strength=60.0, radius=0.3)],
                 World(background=np.array([0.2, 0.3, 0.5]))).validate()


# 8000 spheres: the records span two rows of the BVH texture.
@pytest.mark.parametrize("seed, count, spp", [(5, 3, 1), (1, 40, 2), (2, 300, 2), (3, 2000, 1), (3, 2000, 2),
                                              (6, 8000, 1)])
def test_bvh_image_equals_brute_force(compute_renderer, seed, count, spp):
    scene = random_scene(seed, count)
    settings = RenderSettings(width=64, height=48, spp=spp, shadow_samples=2, max_depth=4)
    renderer = compute_renderer
    brute = renderer.render(scene, RenderSettings(**{**settings.__dict__, "accel": "none"}))
    bvh = renderer.render(scene, RenderSettings(**{**settings.__dict__, "accel": "bvh"}))
    assert bvh.stats["accel"] == "bvh" and brute.stats["accel"] == "none"
    np.testing.assert_array_equal(bvh.image, brute.image)
    assert bvh.stats["rays"] == brute.stats["rays"]


def test_rays_in_a_box_face_miss_no_box(compute_renderer):
    """The slab test's worst case, 3e4 units from the world origin: an orthographic camera looking down
    the z axis (two direction components exactly 0) whose rays run exactly in the side faces of boxes
    and touch their spheres there. A lattice of spheres of radius 0.5, 1.25 apart, puts every sphere's
    bounds and every grid plane on multiples of 1/16, and a box filter of width 1e-9 puts the rays on
    pixel centres: even columns run along the x = centre + 0.5 planes, even rows through the centres.
    A mirror and a glass material send reflected and refracted rays among the boxes too. The BVH
    misses no sphere that brute force hits."""
    offset = np.array([3e4, -3e4, 3e4])
    lattice = np.stack(np.meshgrid(np.arange(8), -np.arange(8), -np.arange(2), indexing="ij"), -1).reshape(-1, 3)
    centers = offset + 1.25 * lattice
    materials = [Material(name="diffuse", color=np.array([0.8, 0.5, 0.3]), ks=0.3),
                 Material(name="mirror", kd=0.2, kr=0.8, fresnel="none"),
                 Material(name="glass", kd=0.0, ks=1.0, kr=1.0, kt=1.0, ior=1.5)]
    # Pixel (px, py) looks down from (offset.x + 0.5 + 0.625 px, offset.y - 0.625 py).
    camera = Camera(position=offset + [5.1875, -4.6875, 10.0], forward=np.array([0.0, 0.0, -1.0]),
                    up=np.array([0.0, 1.0, 0.0]), projection="orthographic", ortho_scale=10.0)
    scene = Scene(camera, Spheres(centers, np.full(len(centers), 0.5), np.arange(len(centers)) % 3), materials,
                  [PointLight(position=offset + [4.0, -4.0, 8.0], strength=60.0)],
                  World(background=np.array([0.2, 0.3, 0.5]))).validate()
    settings = RenderSettings(width=16, height=16, max_depth=4, pixel_filter="box", filter_width=1e-9)
    brute, bvh = (compute_renderer.render(scene, RenderSettings(**{**settings.__dict__, "accel": accel}))
                  for accel in ("none", "bvh"))
    touching = brute.image[0:16:2, 0:16:2, 3]          # rays in a face plane, through a sphere's centre line
    assert touching.all()                              # ... touch a sphere (brute force)
    np.testing.assert_array_equal(bvh.image, brute.image)


def test_shadow_any_hit_equals_nearest_hit_visibility(fragment_renderer):
    """Depth 1 with lights: each pixel's light is blocked (any-hit) exactly where brute force says."""
    scene = random_scene(4, 500)
    settings = RenderSettings(width=48, height=36, max_depth=1, shadow_samples=4)
    lit = [fragment_renderer.render(scene, RenderSettings(**{**settings.__dict__, "accel": accel})).image
           for accel in ("none", "bvh")]
    np.testing.assert_array_equal(lit[0], lit[1])


def test_layout_covers_every_sphere_once_and_boxes_contain_them():
    rng = np.random.default_rng(5)
    centers = rng.normal(size=(5000, 3)) * 10.0 ** rng.uniform(-2, 2, (5000, 1))
    radii = 10.0 ** rng.uniform(-3, 0, 5000)
    assert_bounds_every_sphere_once(build_bvh(centers, radii), centers, radii)


def test_sphere_boxes_contain_the_exact_spheres_at_every_scale():
    """float32 boxes hold the exact (rational) sphere bounds for centres from 1e-3 to 1e15 and radii from
    1e-9 of the centre up: the widening covers float32 rounding where c - r cancels."""
    rng = np.random.default_rng(11)
    centers = rng.uniform(-1, 1, (3000, 3)) * 10.0 ** rng.uniform(-3, 15, (3000, 1))
    radii = np.abs(centers).max(axis=1) * 10.0 ** rng.uniform(-9, 0, 3000)
    lo, hi = sphere_boxes(centers, radii)
    assert lo.dtype == hi.dtype == np.float32
    for i in range(0, 3000, 7):
        r = Fraction(float(radii[i]))
        for axis in range(3):
            c = Fraction(float(centers[i, axis]))
            assert Fraction(float(lo[i, axis])) <= c - r and Fraction(float(hi[i, axis])) >= c + r


@pytest.mark.parametrize("chunk", [1, 7, 37])
def test_neighbours_found_chunk_by_chunk_build_the_same_tree(monkeypatch, chunk):
    """PLOC's neighbour search, a chunk of boxes at a time (bvh_build.NEIGHBOUR_CHUNK), offers every box its
    candidates in the same order at any chunk size: ties (equal unions, here from a grid of equal spheres)
    fall alike and the tree is the same, bit for bit."""
    rng = np.random.default_rng(12)
    centers = np.concatenate([rng.normal(size=(3000, 3)), np.indices((10, 10, 10)).reshape(3, -1).T * 0.5])
    radii = np.concatenate([10.0 ** rng.uniform(-3, -1, 3000), np.full(1000, 0.1)])
    whole = build_bvh(centers, radii)
    monkeypatch.setattr(bvh_build, "NEIGHBOUR_CHUNK", chunk)
    chunked = build_bvh(centers, radii)
    for field in ("count", "link", "order", "lo", "hi", "level_starts"):
        np.testing.assert_array_equal(getattr(chunked, field), getattr(whole, field))


def test_a_refit_bounds_moved_spheres_and_renders_as_a_rebuilt_tree():
    rng = np.random.default_rng(8)
    centers = rng.normal(size=(3000, 3)) * 4.0
    radii = rng.uniform(0.01, 0.3, 3000)
    bvh = build_bvh(centers, radii)
    moved = centers.copy()
    moved[rng.choice(3000, 40, replace=False)] += rng.normal(size=(40, 3)) * 3.0
    bigger = radii * 1.5
    refitted = refit_bvh(bvh, moved, bigger)
    assert_bounds_every_sphere_once(refitted, moved, bigger)
    assert refitted.cost > bvh.cost   # the same tree over spheres it was not built for
    # Through a renderer that refits: each move refits while the tree stays good, the image is the
    # image of a freshly built tree, and a move that ruins the tree rebuilds it.
    scene = random_scene(4, 2000)
    settings = RenderSettings(width=48, height=36, spp=1, shadow_samples=1, max_depth=3, accel="bvh")
    with Renderer(path="compute", refit_bvh=True) as refitting, Renderer(path="compute") as building:
        refitting.render(scene, settings)
        for shift, rebuilt in ((0.05, False), (30.0, True)):
            scene.spheres.centers = scene.spheres.centers.copy()
            scene.spheres.centers[:500, 0] += shift
            refit_result = refitting.render(scene, settings)
            assert (refitting._bvh_cache.built_cost == refitting._bvh_cache.bvh.cost) == rebuilt
            np.testing.assert_array_equal(refit_result.image, building.render(scene, settings).image)


def assert_bounds_every_sphere_once(bvh, centers, radii):
    """Every node's box holds its spheres and its children; the shader's records, decoded exactly
    (float64) and walked from the root, reach every sphere exactly once, inside every box on the way."""
    lo, hi, count, link = bvh.lo, bvh.hi, bvh.count, bvh.link
    n = len(radii)
    assert sorted(bvh.order) == list(range(n))
    leaves = np.flatnonzero(count > 0)
    assert count[leaves].sum() == n
    for node in leaves:
        members = bvh.order[link[node]:link[node] + count[node]]
        assert np.all(lo[node] <= centers[members] - radii[members, None])
        assert np.all(hi[node] >= centers[members] + radii[members, None])
    interior = np.flatnonzero(count == 0)
    for child in (link[interior], link[interior] + 1):
        assert np.all(lo[child] >= lo[interior]) and np.all(hi[child] <= hi[interior])
    records = bvh.records.reshape(-1, 16)
    seen = np.zeros(n, dtype=int)
    pending = [(0, [])]
    while pending:
        record, path = pending.pop()
        for lo_k, hi_k, item in decoded_children(records[record]):
            boxes = path + [(lo_k, hi_k)]
            if item & 31:
                members = bvh.order[(item >> 5):(item >> 5) + (item & 31)]
                seen[members] += 1
                for box_lo, box_hi in boxes:
                    assert np.all(box_lo <= centers[members] - radii[members, None])
                    assert np.all(box_hi >= centers[members] + radii[members, None])
            else:
                pending.append((item >> 5, boxes))
    np.testing.assert_array_equal(seen, 1)


def grid_step(record: np.ndarray) -> np.ndarray:
    """A 16-word record's grid step per axis: powers of two from their float32 exponent bytes."""
    return (((record[3] >> np.array([0, 8, 16], dtype=np.uint32)) & 255) << 23).astype(np.uint32).view(np.float32)


def decoded_children(record: np.ndarray):
    """(min corner, max corner, item) of each present child of a 16-word record, decoded in float64
    (exact here: the tests' nodes are far wider than float32's resolution at their positions)."""
    origin, step = record[:3].view(np.float32).astype(np.float64), grid_step(record).astype(np.float64)
    for k in range(4):
        grid = ((record[4:10] >> np.uint32(8 * k)) & 255).astype(np.float64)
        if record[10 + k]:
            yield origin + grid[:3] * step, origin + grid[3:] * step, int(record[10 + k])


def test_wide_records_stay_tight_and_collapse_the_tree():
    """A record's grid starts at its node's min corner and spans at most twice the node; the 8-bit grid
    loosens a child's box by at most one grid step per plane; a record stands for up to three binary
    nodes."""
    rng = np.random.default_rng(6)
    centers, radii = rng.uniform(-1, 1, (3000, 3)) * [100, 1, 0.01], rng.uniform(1e-4, 1e-2, 3000)
    bvh = build_bvh(centers, radii)
    records = bvh.records.reshape(-1, 16)
    binary_interior = int((bvh.count == 0).sum())
    assert len(records) < 0.6 * binary_interior   # each record opens up to three binary nodes
    nodes = bvh._wide_nodes()[0]
    np.testing.assert_array_equal(records[:, :3].view(np.float32), bvh.lo[nodes])
    for record, node in zip(records, nodes):
        step = grid_step(record)
        assert np.all(step * 255 < 2 * (bvh.hi[node] - bvh.lo[node]) * (1 + 1e-6))
        for lo_k, hi_k, item in decoded_children(record):
            if item & 31:   # a leaf: its spheres' box and sphere_boxes' slack, at most a step inside
                members = bvh.order[(item >> 5):(item >> 5) + (item & 31)]
                slack = 2.0 ** -22 * (np.abs(centers[members]) + radii[members, None]).max(axis=0)
                assert np.all(lo_k >= (centers[members] - radii[members, None]).min(axis=0) - slack - step)
                assert np.all(hi_k <= (centers[members] + radii[members, None]).max(axis=0) + slack + step)
            else:           # a wide node: its own exact min corner
                child_origin = records[item >> 5, :3].view(np.float32)
                assert np.all(lo_k <= child_origin) and np.all(lo_k >= child_origin - step)


@pytest.mark.parametrize("level, count", [(0, 1), (1, 10), (2, 91), (4, 7381)])
def test_sphereflake_counts_and_touching_children(level, count):
    scene, settings = sphereflake(level)
    assert len(scene.spheres) == count
    assert scene.spheres.radii[0] == 0.5 and len(scene.lights) == 3
    if level >= 1:
        gaps = np.linalg.norm(scene.spheres.centers[1:10], axis=1) - (0.5 + 0.5 / 3)
        np.testing.assert_allclose(gaps, 0.0, atol=1e-12)
