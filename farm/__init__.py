"""Render farm: frame ranges and validation suites over a Dask cluster (dask.distributed).

``python -m farm render scene.blend --frames 1-250 [--scheduler tcp://head:8786] [--workers N]``
and ``python -m farm validate scenes... --out DIR``; see docs/farm.md. Each frame runs in a fresh
subprocess (``farm.render_frame``) so a crash or a killed worker costs one frame attempt, which
Dask reschedules; scene errors come back as values and are reported once.
"""
