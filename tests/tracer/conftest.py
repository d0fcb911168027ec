import pytest

from tracer import Renderer


@pytest.fixture(scope="session", params=["compute", "fragment"])
def renderer(request) -> Renderer:
    """Each GPU entry point; the tests that use this run twice."""
    return Renderer(request.param)


@pytest.fixture(scope="session")
def compute_renderer() -> Renderer:
    return Renderer("compute")
