"""Find the tracer: inside the packaged extension it is the sub-package ``tracer`` next to this file
(with ``shaders/`` beside it); in a checkout it is the top-level package ``tracer``."""

import importlib
from pathlib import Path

if (Path(__file__).resolve().parent / "tracer" / "__init__.py").is_file():
    tracer = importlib.import_module(f"{__package__}.tracer")
else:
    tracer = importlib.import_module("tracer")
