"""llvmpipe stops a shader's loops after 65,535 iterations per invocation; the tracer must neither lose
work silently below that budget nor hide it when a render exceeds it."""

import numpy as np
import pytest

from tracer import Camera, Material, RenderError, RenderSettings, Renderer, Scene, Spheres, World


def last_sphere_fills_the_view(count: int) -> Scene:
    """Every sphere but the last is behind the camera: a camera sample covers its pixel only if the
    loop over spheres reached the end."""
    centers = np.zeros((count, 3))
    centers[:, 0] = np.arange(count) * 10.0 + 1000.0
    centers[:, 1] = -50.0
    radii = np.full(count, 0.1)
    centers[-1], radii[-1] = [0.0, 10.0, 0.0], 50.0
    return Scene(Camera(position=np.zeros(3), forward=np.array([0.0, 1.0, 0.0]), fov_deg=40.0),
                 Spheres(centers, radii, np.zeros(count, dtype=np.int64)), [Material()], [], World()).validate()


@pytest.mark.parametrize("path", ["compute", "fragment"])
@pytest.mark.parametrize("spp", [128, 400])
def test_brute_force_finishes_every_sample(path, spp):
    """2000 spheres x 128 samples: 256,000 sphere tests per pixel, far above 65,535 single iterations. 400
    samples in one call overran llvmpipe's budget; in calls of bounded cost they all finish."""
    with Renderer(path) as renderer:
        image = renderer.render(last_sphere_fills_the_view(2000),
                                RenderSettings(width=16, height=8, spp=spp, max_depth=1, accel="none")).image
    assert image[..., 3].min() == 1.0


@pytest.mark.parametrize("path", ["compute", "fragment"])
def test_work_beyond_the_driver_budget_is_reported_at_its_first_call(path, monkeypatch):
    import tracer.planner
    monkeypatch.setattr(tracer.planner, "CALL_BUDGET_MS", 1e9)   # let the batches grow past the budget
    monkeypatch.setattr(tracer.planner, "MAX_BATCH", 4096)
    scene, settings = last_sphere_fills_the_view(2000), RenderSettings(width=16, height=8, spp=4000, max_depth=1,
                                                                      accel="none", tile_size=8)
    with Renderer(path) as renderer, renderer.session() as session:
        if "llvmpipe" not in renderer.device:
            pytest.skip("only llvmpipe limits loop iterations")
        session.update(scene, settings)
        with pytest.raises(RenderError, match="loop iterations.*llvmpipe stops after 65,535"):
            session.render()
        # It stopped at the call that overran, in the first of the two tiles.
        assert [tile for tile, _, _ in session.calls] == [(0, 0, 8, 8)] * len(session.calls)
        assert sum(samples for _, samples, _ in session.calls) < settings.spp


@pytest.mark.parametrize("accel", ["bvh", "none"])
def test_the_loop_limit_error_suggests_the_bvh_only_where_it_is_not_in_use(accel):
    from tracer import LoopLimitError
    error = LoopLimitError(3, 100, "llvmpipe (LLVM 19)", accel)
    assert isinstance(error, RenderError) and str(error).startswith("3 of 100 pixels needed more loop iterations")
    assert ("--accel bvh" in str(error)) == (accel == "none")
