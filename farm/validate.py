"""``validate_scenes``: the validation harness over many .blend files on a Dask cluster, ONE report.

Each scene is a task running ``farm.validate_scene`` in a fresh subprocess (bpy, Mitsuba and Cycles
keep their global state in it); the task returns the pickled ``SceneRun`` (images, comparisons),
and the client writes one report with ``validation.report.write_report`` in the order the scenes
were given. Scenes that could not run are listed (exit 3), like ``python -m validation``.
"""
from __future__ import annotations

import os
import pickle
import sys
import tempfile
import time
import uuid
from dataclasses import dataclass, field
from pathlib import Path

from .render_frame import SCENE_FAILURE
from .tasks import FrameCrash, _worker_name, run_command


@dataclass
class ValidationRun:
    runs: list = field(default_factory=list)       # SceneRun, in the order given
    errors: dict = field(default_factory=dict)     # blend -> error text
    report: tuple | None = None

    @property
    def exit_code(self):
        if any(not r.passed for r in self.runs):
            return 1
        return 3 if self.errors else 0


def validate_task(blend, out, res_scale, aa, backend, python=None, timeout_s=3600):
    where = _worker_name()
    with tempfile.TemporaryDirectory(prefix="farm-validate-") as tmp:
        result = os.path.join(tmp, "run.pickle")
        cmd = [python or sys.executable, "-m", "farm.validate_scene", blend, "--out", out,
               "--result", result, "--res-scale", str(res_scale), "--aa", str(aa),
               "--backend", backend]
        code, farm_result, tail = run_command(cmd, timeout_s, blend)
        if code == SCENE_FAILURE:
            return {"status": "failed", "blend": blend, "error": farm_result.get("error", tail),
                    "worker": where}
        if code != 0 or not os.path.exists(result):
            raise FrameCrash(f"{blend}: exit {code} on {where}\n{tail}")
        with open(result, "rb") as fh:
            run = pickle.load(fh)
    return {"status": "ok", "blend": blend, "run": run, "worker": where}


def validate_scenes(client, blends, out, res_scale=1.0, aa=2, backend="cpp", retries=2,
                    timeout_s=3600, echo=print) -> ValidationRun:
    from distributed import as_completed
    from validation.report import write_report
    out = os.path.abspath(out)
    Path(out).mkdir(parents=True, exist_ok=True)
    blends = [os.path.abspath(b) for b in blends]
    token = uuid.uuid4().hex[:8]
    t0 = time.perf_counter()
    futures = {client.submit(validate_task, b, out, res_scale, aa, backend, None, timeout_s,
                             key=f"farm-validate-{k}-{token}", retries=retries, pure=False): b
               for k, b in enumerate(blends)}
    results = {}
    for k, fut in enumerate(as_completed(futures), 1):
        b = futures[fut]
        try:
            r = fut.result()
        except Exception as e:  # noqa: BLE001 - crashed on every attempt
            r = {"status": "failed", "blend": b, "error": f"{type(e).__name__}: {e}"}
        results[b] = r
        name = Path(b).stem
        if r["status"] == "ok":
            echo(f"[{k}/{len(blends)}] {name}: {'PASS' if r['run'].passed else 'FAIL'} "
                 f"on {r['worker']} ({time.perf_counter() - t0:.1f} s)")
        else:
            echo(f"[{k}/{len(blends)}] {name}: ERROR {r['error'].strip().splitlines()[-1]}")
    vr = ValidationRun()
    for b in blends:                              # the report keeps the order given
        r = results[b]
        if r["status"] == "ok":
            vr.runs.append(r["run"])
        else:
            vr.errors[b] = r["error"]
    if vr.runs:
        vr.report = write_report(vr.runs, out)
        echo(f"report: {vr.report[0]}\njson:   {vr.report[1]}")
    failed = [r.name for r in vr.runs if not r.passed]
    if failed:
        echo("FAILED: " + ", ".join(failed))
    if vr.errors:
        echo("could not run: " + ", ".join(Path(b).stem for b in vr.errors))
    return vr
