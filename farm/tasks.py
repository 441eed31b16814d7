"""What runs on a Dask worker: one subprocess per task, results returned as plain dicts.

``plan_task(job)`` and ``frame_task(job, frame, final)`` return ``{"status": "ok" | "skipped" |
"failed", ...}``. A SCENE or SETUP failure of the subprocess (exit code 3/4, see render_frame)
comes back as ``status: failed`` (a value: Dask does not retry it). Anything else (a crash, a
signal, a timeout, a file that does not verify) raises ``FrameCrash``, which Dask retries up to
``retries`` times; a worker lost mid-task is rescheduled by the scheduler itself. Tasks are
idempotent: a frame whose final file is complete is skipped, a render writes a private temporary
file in the output folder and ``os.replace``s it onto the final name only once it verifies.

``job`` (dict): blend (absolute path), out (pattern or None), runner ("bpy" | "blender"), python
(the bpy interpreter; default: the worker's own), blender (binary), threads, timeout_s.
"""
from __future__ import annotations

import glob
import json
import os
import socket
import subprocess
import sys
import time
import uuid

from .render_frame import ROOT, SCENE_FAILURE, SETUP_FAILURE

TMP_PREFIX = ".farmtmp-"


class FrameCrash(RuntimeError):
    """A failure that another attempt may not repeat (crash, signal, timeout, bad file)."""


def _worker_name():
    try:
        from distributed import get_worker
        return get_worker().address
    except Exception:  # noqa: BLE001 - not in a worker (direct call)
        return f"local:{socket.gethostname()}:{os.getpid()}"


def command(job, extra):
    """The subprocess command line for ``job`` with farm.render_frame arguments ``extra``."""
    if job.get("runner", "bpy") == "blender":
        return [job.get("blender") or "blender", "-b", job["blend"], "--factory-startup",
                "--python-exit-code", "1", "--python", os.path.join(ROOT, "addon", "enable_from_repo.py"),
                "--python", os.path.join(ROOT, "farm", "render_frame.py"), "--", job["blend"], *extra]
    return [job.get("python") or sys.executable, "-m", "farm.render_frame", job["blend"], *extra]


def run_subprocess(job, extra):
    """-> (exit code, FARM_RESULT dict or {}, output tail)."""
    cmd = command(job, extra)
    return run_command(cmd, job.get("timeout_s"), " ".join(cmd), FARM_PARENT_PID=str(os.getpid()))


def run_command(cmd, timeout_s, label, **env_extra):
    """Runs ``cmd`` in the checkout, with it first on PYTHONPATH and ``env_extra`` in the
    environment -> (exit code, the last ``FARM_RESULT:`` dict or {}, output tail). Past
    ``timeout_s`` (None or 0: no limit) raises ``FrameCrash("<label>: timed out after N s")``."""
    env = dict(os.environ, **env_extra)
    env["PYTHONPATH"] = os.pathsep.join([ROOT] + [p for p in env.get("PYTHONPATH", "").split(
        os.pathsep) if p])
    try:
        p = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True,
                           timeout=timeout_s or None)
    except subprocess.TimeoutExpired as e:
        raise FrameCrash(f"{label}: timed out after {e.timeout} s")
    result = {}
    for line in p.stdout.splitlines():
        if line.startswith("FARM_RESULT: "):
            try:
                result = json.loads(line[len("FARM_RESULT: "):])
            except ValueError:
                pass
    tail = (p.stdout + p.stderr)[-2000:]
    return p.returncode, result, tail


def is_complete(path, width=None, height=None):
    """True when ``path`` is a whole image: it opens, its pixels read, the resolution matches."""
    if not os.path.isfile(path) or os.path.getsize(path) == 0:
        return False
    try:
        import OpenImageIO as oiio
    except ImportError:                      # no OIIO here: trust the atomic rename
        return True
    inp = oiio.ImageInput.open(path)
    if inp is None:
        oiio.geterror()
        return False
    try:
        spec = inp.spec()
        if width is not None and (spec.width, spec.height) != (width, height):
            return False
        px = inp.read_image(0, spec.nchannels, "float")
        return px is not None and not oiio.geterror()
    finally:
        inp.close()


def plan_task(job):
    extra = ["--plan"] + (["--frames", job["frames"]] if job.get("frames") else []) + \
        (["--out", job["out"]] if job.get("out") else [])
    code, result, tail = run_subprocess(job, extra)
    if code == 0 and "frames" in result:
        return dict(result, status="ok")
    if code in (SCENE_FAILURE, SETUP_FAILURE):
        return {"status": "failed", "error": result.get("error", tail), "kind": result.get("kind")}
    raise FrameCrash(f"plan exited {code}: {result.get('error') or tail}")


def frame_task(job, frame, final, width=None, height=None):
    """Renders ``frame`` to ``final`` unless it is already complete. See the module docstring."""
    t0 = time.perf_counter()
    where = _worker_name()
    print(f"farm: frame {frame} of {os.path.basename(job['blend'])} attempt on {where}",
          flush=True)                        # in the worker's log: one line per attempt
    if is_complete(final, width, height):
        return {"frame": frame, "status": "skipped", "path": final, "worker": where}
    folder = os.path.dirname(final)
    os.makedirs(folder, exist_ok=True)
    tmp = os.path.join(folder, f"{TMP_PREFIX}{uuid.uuid4().hex[:12]}-{os.path.basename(final)}")
    extra = ["--frame", str(frame), "--tmp", tmp] + \
        (["--out", job["out"]] if job.get("out") else []) + \
        (["--threads", str(job["threads"])] if job.get("threads") is not None else [])
    try:
        code, result, tail = run_subprocess(job, extra)
        if code in (SCENE_FAILURE, SETUP_FAILURE):
            return {"frame": frame, "status": "failed", "kind": result.get("kind"),
                    "error": result.get("error") or tail, "worker": where}
        if code != 0:
            raise FrameCrash(f"frame {frame}: exit {code} on {where}: "
                             f"{result.get('error') or ''}\n{tail}")
        if result.get("final") and os.path.abspath(result["final"]) != os.path.abspath(final):
            raise FrameCrash(f"frame {frame}: the scene now writes {result['final']}, "
                             f"planned {final}")
        if not is_complete(tmp, width, height):
            raise FrameCrash(f"frame {frame}: {tmp} is not a complete {width}x{height} image")
        os.replace(tmp, final)               # atomic: the final name only ever holds whole files
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    return {"frame": frame, "status": "ok", "path": final, "worker": where,
            "seconds": time.perf_counter() - t0, "engine": result.get("engine", {})}


def stale_temporaries(final):
    """Temporary files a killed attempt at ``final`` left behind."""
    folder, base = os.path.split(final)
    return glob.glob(os.path.join(glob.escape(folder), f"{TMP_PREFIX}*-{glob.escape(base)}"))
