import pytest

from tracer import Renderer


@pytest.fixture(scope="session", params=["compute", "fragment"])
def renderer(request) -> Renderer:
    """Each GPU entry point; the tests that use this run twice."""
    with Renderer(request.param) as renderer:
        yield renderer


@pytest.fixture(scope="session")
def compute_renderer() -> Renderer:
    with Renderer("compute") as renderer:
        yield renderer


@pytest.fixture(scope="session")
def fragment_renderer() -> Renderer:
    with Renderer("fragment") as renderer:
        yield renderer
