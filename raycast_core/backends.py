"""Chooses the tracer implementation: the C++ core (fast) or the NumPy reference (oracle).

In:  a backend name ('cpp' | 'reference'), or a ``Scene`` and ``RenderSettings`` (``settings.backend``).
Out: ``tracer_class(name)`` -> the Tracer class; ``make_tracer(scene, settings)`` -> a Tracer
     (intersect / occluded / shade, docs/core-api.md). An unknown name raises ``ValueError``.
"""
from __future__ import annotations

from .scene import Scene
from .settings import RenderSettings


def tracer_class(backend: str):
    """The Tracer class of a backend ('cpp' or 'reference'); importing it may build the extension
    (editable installs rebuild on import), so callers that time the BVH build import first."""
    if backend == "reference":
        from .reference.tracer import ReferenceTracer
        return ReferenceTracer
    if backend == "cpp":
        from .backend_cpp import CppTracer
        return CppTracer
    raise ValueError(f"unknown backend {backend!r}; expected 'cpp' or 'reference'")


def make_tracer(scene: Scene, settings: RenderSettings):
    """Returns a Tracer (intersect / occluded / shade, see docs/core-api.md) for ``settings.backend``."""
    return tracer_class(settings.backend)(scene, settings)
