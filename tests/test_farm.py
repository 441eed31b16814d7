"""The farm end to end on a real cluster: `dask scheduler` + two `dask worker` processes on
127.0.0.1. A worker killed mid-frame loses no frame (every frame equals a single-process
``-a`` render); a resumed run renders only the missing frame; a scene failure is reported once
per frame, not retried, and the run exits non-zero listing the failed frames.
"""
import os
import re
import time

import pytest

pytest.importorskip("bpy")
pytest.importorskip("distributed")
pytest.importorskip("OpenImageIO")

import numpy as np  # noqa: E402

from farm.testing import (dask_cluster, farm_cli, group_processes, make_scene,  # noqa: E402
                          read_pixels, reference_render)

pytestmark = pytest.mark.blender


@pytest.fixture(scope="module")
def scenes(tmp_path_factory):
    d = tmp_path_factory.mktemp("farm_scenes")
    return {"anim": make_scene(d / "anim.blend", frames=4),
            "nocam": make_scene(d / "nocam.blend", frames=2, camera=False)}


@pytest.fixture(scope="module")
def cluster(tmp_path_factory):
    with dask_cluster(str(tmp_path_factory.mktemp("farm_cluster")), n_workers=2) as cl:
        yield cl


@pytest.fixture(scope="module")
def reference(scenes, tmp_path_factory):
    d = tmp_path_factory.mktemp("farm_ref")
    reference_render(scenes["anim"], str(d / "f_"), 1, 4)
    return d


def _frames(folder):
    return sorted(n for n in os.listdir(folder))


def _assert_same_as_reference(out, reference):
    assert _frames(out) == _frames(reference) == [f"f_{f:04d}.png" for f in range(1, 5)]
    for name in _frames(out):
        a, b = read_pixels(out / name), read_pixels(reference / name)
        assert a.shape == b.shape == (48, 64, 4)
        assert np.array_equal(a, b), name
    assert np.abs(read_pixels(out / "f_0001.png").astype(int)
                  - read_pixels(out / "f_0004.png")).max() > 50      # the sphere moved


def test_worker_killed_mid_frame_loses_nothing(tmp_path, scenes, reference):
    import subprocess
    from farm.testing import PY, ROOT, _env
    out = tmp_path / "frames"
    with dask_cluster(str(tmp_path), n_workers=2) as cl:
        cli = subprocess.Popen([PY, "-m", "farm", "render", scenes["anim"], "--frames", "1-4",
                                "--out", str(out / "f_"), "--scheduler", cl.address],
                               stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                               cwd=ROOT, env=_env())
        try:
            killed = frame = None
            t_end = time.time() + 120
            while killed is None and time.time() < t_end and cli.poll() is None:
                done = out.is_dir() and any(n.startswith("f_") for n in os.listdir(out))
                if done:                 # the first frame is complete: kill a busy worker
                    for name, w in cl.workers.items():
                        busy = [c for _, c in group_processes(w["proc"].pid)
                                if "farm.render_frame" in c and "--frame " in c]
                        if busy:
                            frame = int(re.search(r"--frame (\d+)", busy[0]).group(1))
                            cl.kill(name)
                            killed = name
                            break
                time.sleep(0.02)
            stdout, _ = cli.communicate(timeout=180)
        finally:
            if cli.poll() is None:
                cli.kill()
                cli.wait()
        assert killed is not None, "no worker was busy after the first frame:\n" + stdout
        assert cli.returncode == 0, stdout
        survivor = next(n for n in cl.workers if n != killed)
        attempts = (cl.log(killed) + cl.log(survivor)).count(f"farm: frame {frame} of anim.blend attempt")
        assert attempts == 2, (cl.log(killed), cl.log(survivor))     # killed, then retried
        line = next(ln for ln in stdout.splitlines() if f"] frame {frame}: " in ln)
        assert "rendered" in line and cl.workers[survivor]["address"] in line, stdout
        # a frame the killed worker had finished but the client had not gathered yet is lost
        # with it and rescheduled: the retry finds the complete file and skips it (idempotent)
        lines = [ln for ln in stdout.splitlines() if re.match(r"\[\d/4\] frame \d: ", ln)]
        assert len(lines) == 4 and all("rendered" in ln or "skipped" in ln for ln in lines)
        assert "0 failed" in stdout, stdout
    _assert_same_as_reference(out, reference)


def test_resume_renders_only_missing_frames(tmp_path, scenes, reference, cluster):
    out = tmp_path / "frames"
    p = farm_cli("render", scenes["anim"], "--frames", "1-4", "--out", out / "f_",
                 "--scheduler", cluster.address)
    assert p.returncode == 0, p.stdout + p.stderr
    assert "4 rendered, 0 skipped" in p.stdout
    _assert_same_as_reference(out, reference)
    before = {n: os.stat(out / n).st_mtime_ns for n in _frames(out)}
    os.unlink(out / "f_0003.png")
    p = farm_cli("render", scenes["anim"], "--frames", "1-4", "--out", out / "f_",
                 "--scheduler", cluster.address)
    assert p.returncode == 0, p.stdout + p.stderr
    assert "1 rendered, 3 skipped" in p.stdout, p.stdout
    assert re.search(r"frame 3: rendered", p.stdout) and len(re.findall("rendered in", p.stdout)) == 1
    after = {n: os.stat(out / n).st_mtime_ns for n in _frames(out)}
    assert {n for n in after if after[n] != before.get(n)} == {"f_0003.png"}
    _assert_same_as_reference(out, reference)


def test_scene_failure_reported_once_not_retried(tmp_path, scenes, cluster):
    out = tmp_path / "frames"
    t0 = time.time()
    p = farm_cli("render", scenes["nocam"], "--out", out / "f_", "--scheduler", cluster.address,
                 "--retries", "5")
    assert time.time() - t0 < 60
    logs = "".join(cluster.log(n) for n in cluster.workers)
    assert p.returncode == 1, p.stdout + p.stderr
    for f in (1, 2):
        assert logs.count(f"farm: frame {f} of nocam.blend attempt") == 1, logs      # no retry of bad input
        msg = f"frame {f}: FAILED (scene): scene 'Scene' has no active camera at frame {f}"
        assert p.stdout.count(msg) == 1, p.stdout
    assert "FAILED frames: 1, 2" in p.stdout
    assert not out.exists() or not os.listdir(out)                    # no partial files left
