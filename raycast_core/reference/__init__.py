"""The NumPy reference backend: the oracle the C++ core is compared with (docs/core-api.md).

Readable, vectorised over rays, brute force over primitives. Entry point: ``ReferenceTracer``.
"""
from .tracer import ReferenceTracer

__all__ = ["ReferenceTracer"]
