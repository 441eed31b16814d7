"""Chooses the tracer implementation: the C++ core (fast) or the NumPy reference (oracle)."""
from __future__ import annotations

from .scene import Scene
from .settings import RenderSettings


def make_tracer(scene: Scene, settings: RenderSettings):
    """Returns a Tracer (intersect / occluded / shade, see docs/core-api.md) for ``settings.backend``."""
    if settings.backend == "reference":
        from .reference.tracer import ReferenceTracer
        return ReferenceTracer(scene, settings)
    from .backend_cpp import CppTracer
    return CppTracer(scene, settings)
