"""``render_frames``: a frame range of one .blend over a Dask cluster, resumable, no frame lost.

1. A plan task (one subprocess on a worker) opens the .blend and returns every frame's final path
   (``scene.render.frame_path``, with ``out`` overriding ``render.filepath`` like ``-o``) and the
   expected resolution.
2. One ``frame_task`` per frame, ``retries`` attempts for crashes; a worker lost mid-frame is
   rescheduled by Dask. Frames whose final file is complete are skipped (resume).
3. Each result prints one line as it arrives; the summary lists failed frames with their error.

Returns a ``FarmRun``; ``FarmRun.exit_code`` is 0 when every frame is done (rendered or
skipped), 1 when any failed.
"""
from __future__ import annotations

import os
import time
import uuid
from dataclasses import dataclass, field

from . import tasks


@dataclass
class FarmRun:
    results: dict = field(default_factory=dict)     # frame -> result dict
    plan: dict = field(default_factory=dict)
    error: str | None = None                        # the run could not start (plan failed)
    seconds: float = 0.0

    def frames(self, status):
        return sorted(f for f, r in self.results.items() if r["status"] == status)

    @property
    def failed(self):
        return self.frames("failed")

    @property
    def exit_code(self):
        return 1 if (self.error or self.failed) else 0

    def summary(self):
        if self.error:
            return f"FAILED before rendering: {self.error}"
        lines = [f"{len(self.frames('ok'))} rendered, {len(self.frames('skipped'))} skipped "
                 f"(already complete), {len(self.failed)} failed in {self.seconds:.1f} s"]
        if self.failed:
            lines.append("FAILED frames: " + ", ".join(str(f) for f in self.failed))
            for f in self.failed:
                lines.append(f"  frame {f}: {self.results[f]['error'].strip().splitlines()[-1]}")
        return "\n".join(lines)


def _line(r, k, n):
    where = r.get("worker", "?")
    if r["status"] == "ok":
        return (f"[{k}/{n}] frame {r['frame']}: rendered in {r['seconds']:.2f} s on {where} "
                f"-> {r['path']}")
    if r["status"] == "skipped":
        return f"[{k}/{n}] frame {r['frame']}: skipped (complete: {r['path']})"
    return f"[{k}/{n}] frame {r['frame']}: FAILED ({r.get('kind') or 'error'}): " \
           f"{r['error'].strip().splitlines()[-1] if r['error'].strip() else '?'}"


def _absolute_pattern(out):
    """Like Blender's -o: '//' stays relative to the .blend; a trailing '/' (a folder) is kept."""
    if not out or out.startswith("//"):
        return out
    return os.path.abspath(out) + (os.sep if out.endswith(("/", os.sep)) else "")


def render_frames(client, blend, frames=None, out=None, runner="bpy", python=None,
                  blender=None, threads=None, retries=2, timeout_s=1800, echo=print) -> FarmRun:
    from distributed import as_completed
    t0 = time.perf_counter()
    job = {"blend": os.path.abspath(blend), "frames": frames, "runner": runner,
           "python": python, "blender": blender, "threads": threads, "timeout_s": timeout_s,
           "out": _absolute_pattern(out)}
    run = FarmRun()
    token = uuid.uuid4().hex[:8]
    try:
        plan = client.submit(tasks.plan_task, job, key=f"farm-plan-{token}", retries=retries,
                             pure=False).result()
    except Exception as e:  # noqa: BLE001 - plan crashed on every attempt
        plan = {"status": "failed", "error": f"{type(e).__name__}: {e}"}
    if plan["status"] != "ok":
        run.error = plan["error"]
        run.seconds = time.perf_counter() - t0
        echo(run.summary())
        return run
    run.plan = plan
    w, h = plan["width"], plan["height"]
    finals = {int(f): p for f, p in plan["frames"].items()}
    echo(f"farm: {len(finals)} frames of {blend} ({w}x{h} {plan['file_format']}) on "
         f"{len(client.scheduler_info()['workers'])} workers")
    futures = {}
    for f, path in sorted(finals.items()):
        fut = client.submit(tasks.frame_task, job, f, path, w, h, key=f"farm-frame-{f}-{token}",
                            retries=retries, pure=False)
        futures[fut] = f
    for k, fut in enumerate(as_completed(futures), 1):
        f = futures[fut]
        try:
            r = fut.result()
        except Exception as e:  # noqa: BLE001 - retries exhausted, or the worker died too often
            r = {"frame": f, "status": "failed", "kind": "crash",
                 "error": f"{type(e).__name__}: {e}"}
        run.results[f] = r
        echo(_line(r, k, len(futures)))
    for f in run.frames("ok") + run.frames("skipped"):     # leftovers of killed attempts
        for stale in tasks.stale_temporaries(finals[f]):
            try:
                os.unlink(stale)
            except OSError:
                pass
    run.seconds = time.perf_counter() - t0
    echo(run.summary())
    return run
