"""Each benchmark script runs on a tiny input (--tiny, seconds). Benchmarks are not tests: this
only checks that they run and write their outputs; the numbers live in docs/benchmarks.md."""
from __future__ import annotations

import os
import subprocess
import sys

import pytest

ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..")
SCRIPTS = ["primary_rays", "vs_embree", "accuracy_time", "vs_renderers", "scaling"]


@pytest.mark.parametrize("name", SCRIPTS)
def test_benchmark_runs_tiny(name, tmp_path):
    env = dict(os.environ, RAYCAST_BENCH_OUT=str(tmp_path))  # never overwrite out/benchmarks/
    r = subprocess.run([sys.executable, os.path.join(ROOT, "benchmarks", f"{name}.py"), "--tiny"],
                       capture_output=True, text=True, timeout=300, cwd=ROOT, env=env)
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-4000:]
    if name != "primary_rays":
        assert (tmp_path / f"{name}.md").exists()


def test_presets_are_render_settings():
    from raycast_core import RenderSettings
    from raycast_core.presets import PRESETS
    assert set(PRESETS) == {"draft", "final", "reference"}
    for p in PRESETS.values():
        assert isinstance(p.settings, RenderSettings)
        assert p.measured_ms > 0 and p.description


def test_render_pipeline_runs_tiny(tmp_path):
    # Both paths render the tiny Whitted scene; the table has a before and an after row per case
    # and the script's own check found the two pictures identical.
    env = dict(os.environ, RAYCAST_BENCH_OUT=str(tmp_path))
    r = subprocess.run([sys.executable, os.path.join(ROOT, "benchmarks", "render_pipeline.py"), "--tiny"],
                       capture_output=True, text=True, timeout=300, cwd=ROOT, env=env)
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-4000:]
    table = (tmp_path / "render_pipeline.md").read_text()
    rows = [line for line in table.splitlines() if line.startswith("| 40x30")]
    assert len(rows) == 4 and all(line.rstrip().endswith("| True |") for line in rows)
