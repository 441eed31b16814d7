"""Test and benchmark support (tests/test_farm*.py, benchmarks/farm_frames.py): tiny scenes
made with bpy in a subprocess, a real ``dask scheduler`` + ``dask worker`` cluster on 127.0.0.1 (always torn down),
a ``blender -b -a``-equivalent single-process reference render, and image reading.
"""
from __future__ import annotations

import contextlib
import os
import re
import signal
import subprocess
import sys
import time

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))   # the repository
PY = sys.executable
DASK = os.path.join(os.path.dirname(PY), "dask")

MAKE_SCENE = r"""
import sys, bpy
bpy.ops.wm.read_factory_settings(use_empty=True)
sys.path.insert(0, {root!r})
import addon
addon.register()
sc = bpy.context.scene
sc.render.engine = "WHITTED_RAYCASTER"
sc.render.resolution_x, sc.render.resolution_y, sc.render.resolution_percentage = {w}, {h}, 100
sc.frame_start, sc.frame_end = 1, {frames}
sc.render.image_settings.file_format = "PNG"
sc.render.filepath = "//frames/f_"
sc.view_settings.view_transform = "Standard"
sc.render.dither_intensity = 0
sc.world = bpy.data.worlds.new("W")
bpy.ops.mesh.primitive_plane_add(size=12)
bpy.ops.mesh.primitive_uv_sphere_add(radius=1.0, location=(-2, 0, 1))
s = bpy.context.object
s.keyframe_insert("location", frame=1)
s.location = (2, 0, 1)
s.keyframe_insert("location", frame={frames})
bpy.ops.object.light_add(type="POINT", location=(3, -3, 6))
bpy.context.object.data.energy = 2000
if {camera}:
    bpy.ops.object.camera_add(location=(0, -9, 4), rotation=(1.15, 0, 0))
    sc.camera = bpy.context.object
bpy.ops.wm.save_as_mainfile(filepath={path!r})
"""

REFERENCE = r"""
import sys, bpy
sys.path.insert(0, {root!r})
import addon
addon.register()
bpy.ops.wm.open_mainfile(filepath={blend!r})
sc = bpy.context.scene
sc.render.filepath = {out!r}
sc.frame_start, sc.frame_end = {a}, {b}
bpy.ops.render.render(animation=True)      # what `blender -b scene.blend -o OUT -a` does
"""


def _env():
    return dict(os.environ, PYTHONPATH=ROOT)


def make_scene(path, frames=4, w=64, h=48, camera=True):
    code = MAKE_SCENE.format(root=ROOT, w=w, h=h, frames=frames, camera=camera, path=str(path))
    p = subprocess.run([PY, "-c", code], capture_output=True, text=True, timeout=120, cwd=ROOT)
    assert p.returncode == 0 and os.path.exists(path), p.stdout + p.stderr
    return str(path)


def reference_render(blend, out_pattern, a, b):
    """Frames a..b rendered in ONE process with bpy's animation render (Blender's -a)."""
    code = REFERENCE.format(root=ROOT, blend=str(blend), out=str(out_pattern), a=a, b=b)
    p = subprocess.run([PY, "-c", code], capture_output=True, text=True, timeout=300, cwd=ROOT)
    assert p.returncode == 0, p.stdout + p.stderr


def read_pixels(path):
    import OpenImageIO as oiio
    inp = oiio.ImageInput.open(str(path))
    assert inp is not None, oiio.geterror()
    try:
        spec = inp.spec()
        px = np.asarray(inp.read_image(0, spec.nchannels, "uint8"))
        return px.reshape(spec.height, spec.width, spec.nchannels)
    finally:
        inp.close()


def farm_cli(*args, timeout=240):
    return subprocess.run([PY, "-m", "farm", *map(str, args)], capture_output=True, text=True,
                          timeout=timeout, cwd=ROOT, env=_env())


def group_processes(pgid):
    """[(pid, cmdline)] of the live processes in process group ``pgid`` (Linux /proc)."""
    out = []
    for d in os.listdir("/proc"):
        if not d.isdigit():
            continue
        try:
            with open(f"/proc/{d}/stat") as fh:
                stat = fh.read()
            fields = stat[stat.rindex(")") + 2:].split()
            if fields[0] == "Z" or int(fields[2]) != pgid:
                continue
            with open(f"/proc/{d}/cmdline", "rb") as fh:
                out.append((int(d), fh.read().replace(b"\0", b" ").decode(errors="replace")))
        except (OSError, ValueError):
            continue
    return out


class Cluster:
    def __init__(self, address, workers):
        self.address = address
        self.workers = workers          # name -> {"proc", "log", "address"}

    def kill(self, name):
        """SIGKILL the whole worker (nanny, worker process, its render subprocess): a dead box."""
        p = self.workers[name]["proc"]
        with contextlib.suppress(ProcessLookupError):
            os.killpg(p.pid, signal.SIGKILL)
        p.wait(30)

    def log(self, name):
        with open(self.workers[name]["log"]) as fh:
            return fh.read()


def _wait_for(pattern, logpath, proc, timeout):
    t_end = time.time() + timeout
    while time.time() < t_end:
        with open(logpath) as fh:
            m = re.search(pattern, fh.read())
        if m:
            return m
        if proc.poll() is not None:
            break
        time.sleep(0.1)
    with open(logpath) as fh:
        raise RuntimeError(f"{pattern!r} not seen in time:\n{fh.read()[-3000:]}")


@contextlib.contextmanager
def dask_cluster(logdir, n_workers=2, timeout=60):
    """A real `dask scheduler` and ``n_workers`` `dask worker --nworkers 1 --nthreads 1`
    processes on 127.0.0.1 with random free ports; every process group is killed on exit."""
    from distributed import Client
    procs = []

    def start(cmd, log):
        fh = open(log, "w")
        try:
            p = subprocess.Popen(cmd, stdout=fh, stderr=subprocess.STDOUT, cwd=ROOT, env=_env(),
                                 start_new_session=True)
        finally:
            fh.close()
        procs.append(p)
        return p

    try:
        slog = os.path.join(logdir, "scheduler.log")
        sch = start([DASK, "scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
                    "--dashboard-address", "127.0.0.1:0"],
                    slog)
        address = _wait_for(r"Scheduler at:\s+(tcp://127\.0\.0\.1:\d+)", slog, sch,
                            timeout).group(1)
        workers = {}
        for i in range(n_workers):
            name = f"w{i}"
            log = os.path.join(logdir, f"{name}.log")
            p = start([DASK, "worker", address, "--nworkers", "1", "--nthreads", "1",
                       "--host", "127.0.0.1", "--no-dashboard", "--name", name,
                       "--death-timeout", "60"], log)
            workers[name] = {"proc": p, "log": log}
        with Client(address, timeout=timeout) as c:
            c.wait_for_workers(n_workers, timeout=timeout)
            for addr, info in c.scheduler_info(n_workers=-1)["workers"].items():
                workers[info["name"]]["address"] = addr
        yield Cluster(address, workers)
    finally:
        for p in reversed(procs):
            with contextlib.suppress(ProcessLookupError):
                os.killpg(p.pid, signal.SIGKILL)
            with contextlib.suppress(subprocess.TimeoutExpired):
                p.wait(30)
