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
def test_brute_force_finishes_every_sample(path):
    """2000 spheres x 128 samples: 256,000 sphere tests per pixel, far above 65,535 single iterations."""
    with Renderer(path) as renderer:
        image = renderer.render(last_sphere_fills_the_view(2000),
                                RenderSettings(width=16, height=8, spp=128, max_depth=1, accel="none")).image
    assert image[..., 3].min() == 1.0


@pytest.mark.parametrize("path", ["compute", "fragment"])
def test_work_beyond_the_driver_budget_is_reported(path):
    with Renderer(path) as renderer:
        if "llvmpipe" not in renderer.device:
            pytest.skip("only llvmpipe limits loop iterations")
        with pytest.raises(RenderError, match="loop iterations.*llvmpipe stops after 65,535"):
            renderer.render(last_sphere_fills_the_view(2000),
                            RenderSettings(width=16, height=8, spp=400, max_depth=1, accel="none"))
