"""One scene of the validation harness in a fresh process (bpy, Mitsuba and Cycles state stay in it).

``python -m farm.validate_scene scene.blend --out DIR --result RUN.pickle [--res-scale F]
[--aa K] [--backend cpp|reference]`` runs exactly what ``python -m validation`` runs for one
.blend (export with the add-on, Cycles into DIR/<name>_cycles.exr, ``run_scene``) and pickles the ``validation.pipeline.SceneRun`` to RUN.pickle for the caller to put in one report.
Exit 0 when the scene ran (passed or not), 3 when it could not run (bad input; the error is in a
``FARM_RESULT:`` line), anything else is a crash.
"""
import argparse
import json
import os
import pickle
import sys
import traceback

from .render_frame import SCENE_FAILURE


def main(argv=None):
    ap = argparse.ArgumentParser(prog="farm.validate_scene")
    ap.add_argument("blend")
    ap.add_argument("--out", required=True)
    ap.add_argument("--result", required=True)
    ap.add_argument("--res-scale", type=float, default=1.0)
    ap.add_argument("--aa", type=int, default=2)
    ap.add_argument("--backend", default="cpp")
    a = ap.parse_args(argv)
    os.environ.setdefault("DRJIT_LIBLLVM_PATH", "/usr/lib/x86_64-linux-gnu/libLLVM-19.so")
    os.makedirs(a.out, exist_ok=True)
    try:
        if not os.path.isfile(a.blend):
            raise FileNotFoundError(f"no such .blend: {a.blend}")
        import validation               # the harness's own per-scene code -> SceneRun
        run = validation.run_blend(os.path.abspath(a.blend), a.out, res_scale=a.res_scale, aa=a.aa,
                                   backend=a.backend)
    except Exception as e:  # noqa: BLE001 - like validation's "could not run" (exit 3)
        traceback.print_exc()
        print("FARM_RESULT: " + json.dumps({"error": f"{type(e).__name__}: {e}", "kind": "scene"}),
              flush=True)
        return SCENE_FAILURE
    tmp = a.result + ".part"
    with open(tmp, "wb") as fh:
        pickle.dump(run, fh)
    os.replace(tmp, a.result)
    print("FARM_RESULT: " + json.dumps({"name": run.name, "passed": run.passed}), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
