"""One farm task's Blender side: render frames of a .blend with the Whitted Raycaster, in a fresh
process. Runs under bpy 5.0.1 as a module or inside a Blender binary:

    .venv/bin/python -m farm.render_frame scene.blend --frame 7 --tmp /out/.farmtmp-x-f_0007.png
    blender -b scene.blend --factory-startup --python addon/enable_from_repo.py \
            --python farm/render_frame.py -- scene.blend --frame 7 --tmp ...
    .venv/bin/python -m farm.render_frame scene.blend --plan --frames 1-250 [--out PATTERN]

Rendering writes the frame to ``--tmp`` exactly as ``blender -b -a`` writes it (the scene's image
settings, with ``--out`` overriding ``render.filepath`` like ``-o``); the caller verifies it and
renames it to ``scene.render.frame_path(frame=f)``. ``--plan`` prints those final paths (for
``--frames``, default the scene's range), the expected resolution and the file format.

Output: one line ``FARM_RESULT: {json}`` on stdout. Exit codes: 0 done; 3 SCENE failure (bad input:
no camera, the engine reported an error, the file does not open, a movie format): deterministic,
the farm reports it and does not retry; 4 SETUP failure (the add-on did not register or its
marker is missing: our engine did not run); anything else (a crash, a signal) is retried.
Nothing here imports anything but the standard library, bpy and the add-on.
"""
import json
import os
import sys
import time
import traceback

OK, SCENE_FAILURE, SETUP_FAILURE = 0, 3, 4
ENGINE = "WHITTED_RAYCASTER"
ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
MOVIE_FORMATS = {"FFMPEG", "AVI_JPEG", "AVI_RAW"}


class SceneFailure(Exception):
    """Bad input: rendering it again gives the same error."""


class SetupFailure(Exception):
    """The environment is wrong (add-on not registered, marker missing)."""


def _die_with_parent():
    """Linux: get SIGKILL when the worker that started us dies (no orphan renders)."""
    want = os.environ.get("FARM_PARENT_PID")
    if not want or not sys.platform.startswith("linux"):
        return
    try:
        import ctypes
        import signal
        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, int(signal.SIGKILL))  # PR_SET_PDEATHSIG
    except Exception:  # noqa: BLE001 - best effort
        return
    if os.getppid() != int(want):          # the parent died before prctl took effect
        os._exit(137)


def parse_frames(text):
    """'1-250', '7', '1-10x3' (step), '1,4,9-12' -> sorted unique list of ints."""
    out = set()
    for part in str(text).split(","):
        part = part.strip()
        if not part:
            continue
        step = 1
        if "x" in part:
            part, s = part.split("x", 1)
            step = int(s)
            if step < 1:
                raise ValueError(f"bad step in {text!r}")
        if "-" in part[1:]:
            i = part.index("-", 1)
            a, b = int(part[:i]), int(part[i + 1:])
            if b < a:
                raise ValueError(f"empty range {part!r}")
            out.update(range(a, b + 1, step))
        else:
            out.add(int(part))
    if not out:
        raise ValueError(f"no frames in {text!r}")
    return sorted(out)


def _argv():
    argv = sys.argv[1:]
    if "--" in sys.argv:                    # inside blender: our arguments follow "--"
        argv = sys.argv[sys.argv.index("--") + 1:]
    return argv


def _parse(argv):
    import argparse
    ap = argparse.ArgumentParser(prog="farm.render_frame")
    ap.add_argument("blend")
    ap.add_argument("--frame", type=int, help="render this frame into --tmp")
    ap.add_argument("--tmp", help="file to write (renamed by the caller when verified)")
    ap.add_argument("--frames", help="with --plan: the frames to plan (default: the scene's)")
    ap.add_argument("--plan", action="store_true")
    ap.add_argument("--out", help="output pattern overriding render.filepath (like -o)")
    ap.add_argument("--threads", type=int, default=None, help="engine threads (0 = all cores)")
    return ap.parse_args(argv)


def _enable_addon():
    """Registers the add-on from this checkout unless ``--python addon/enable_from_repo.py`` did."""
    if ROOT not in sys.path:
        sys.path.insert(0, ROOT)
    if "addon" not in sys.modules:
        import runpy
        try:
            runpy.run_path(os.path.join(ROOT, "addon", "enable_from_repo.py"))
        except Exception as e:  # noqa: BLE001
            raise SetupFailure(f"the add-on did not register: {type(e).__name__}: {e}")


def _open(blend, out, threads):
    import bpy
    blend = os.path.abspath(blend)
    if not os.path.isfile(blend):
        raise SceneFailure(f"no such .blend: {blend}")
    if os.path.abspath(bpy.data.filepath or "") != blend:
        try:
            bpy.ops.wm.open_mainfile(filepath=blend)
        except Exception as e:  # noqa: BLE001 - a corrupt or unreadable file
            raise SceneFailure(f"cannot open {blend}: {e}")
    scene = bpy.context.scene
    try:
        scene.render.engine = ENGINE
    except TypeError as e:                    # enum value unknown: the engine is not registered
        raise SetupFailure(f"the {ENGINE} engine is not registered: {e}")
    if out:
        scene.render.filepath = out
    if threads is not None:
        scene.whitted.threads = threads
    if scene.render.image_settings.file_format in MOVIE_FORMATS:
        raise SceneFailure(f"movie format {scene.render.image_settings.file_format}: a farm "
                           "renders image sequences (set an image format)")
    return scene


def _frame_path(scene, f):
    import bpy
    return os.path.abspath(bpy.path.abspath(scene.render.frame_path(frame=f)))


def _resolution(scene):
    r = scene.render
    if r.use_border and r.use_crop_to_border:
        return None, None                     # cropped: the size is the border's; not checked
    return r.resolution_x * r.resolution_percentage // 100, \
        r.resolution_y * r.resolution_percentage // 100


def plan(args):
    scene = _open(args.blend, args.out, None)
    frames = (parse_frames(args.frames) if args.frames else
              list(range(scene.frame_start, scene.frame_end + 1, scene.frame_step)))
    w, h = _resolution(scene)
    return {"frames": {str(f): _frame_path(scene, f) for f in frames}, "width": w, "height": h,
            "file_format": scene.render.image_settings.file_format, "scene": scene.name,
            "scene_range": [scene.frame_start, scene.frame_end, scene.frame_step]}


def _render(scene, f, path):
    """Renders frame f with our engine to exactly ``path``; returns the engine's marker."""
    import bpy
    scene.frame_set(f)
    if scene.camera is None:                  # checked per frame: markers may bind cameras
        raise SceneFailure(f"scene '{scene.name}' has no active camera at frame {f}")
    old = scene.render.filepath
    t0 = time.time()
    scene.pop("whitted_last_render", None)
    scene.render.filepath = path             # no '#': a still is written to exactly this name
    failed = None
    try:
        bpy.ops.render.render(write_still=True, scene=scene.name)
    except Exception as e:  # noqa: BLE001 - the operator raises on errors the engine reported
        failed = e
    finally:
        scene.render.filepath = old
    raw = scene.get("whitted_last_render")
    info = json.loads(raw) if raw is not None else {}
    if "error" in info:
        raise SceneFailure(info["error"])    # the engine's own verdict on this scene
    if failed is not None:
        raise RuntimeError(f"render failed: {failed}")
    if raw is None:
        raise SetupFailure("no whitted_last_render marker: the Whitted Raycaster did not run")
    if info.get("frame") != f or info.get("time", t0) < t0 - 1:
        raise SetupFailure(f"stale marker {info.get('frame')} for frame {f}")
    if info.get("cancelled"):
        raise RuntimeError("render cancelled")
    if not os.path.isfile(path):
        raise RuntimeError(f"Blender wrote no file at {path}")
    return {k: info.get(k) for k in ("frame", "width", "height", "backend", "seconds", "rays")}


def render(args):
    if args.frame is None or not args.tmp:
        raise SystemExit("render_frame: give --frame N --tmp FILE (or --plan)")
    scene = _open(args.blend, args.out, args.threads)
    final = _frame_path(scene, args.frame)
    marker = _render(scene, args.frame, os.path.abspath(args.tmp))
    return {"frame": args.frame, "tmp": os.path.abspath(args.tmp), "final": final,
            "engine": marker}


def main(argv=None):
    _die_with_parent()
    args = _parse(_argv() if argv is None else argv)
    code, result = OK, {}
    try:
        _enable_addon()
        result = plan(args) if args.plan else render(args)
    except SceneFailure as e:
        code, result = SCENE_FAILURE, {"error": str(e), "kind": "scene"}
    except SetupFailure as e:
        code, result = SETUP_FAILURE, {"error": str(e), "kind": "setup"}
    except Exception as e:  # noqa: BLE001 - a crash: the caller retries
        traceback.print_exc()
        code, result = 1, {"error": f"{type(e).__name__}: {e}", "kind": "crash"}
    print("FARM_RESULT: " + json.dumps(result), flush=True)
    return code


if __name__ == "__main__":
    code = main()
    sys.stdout.flush()
    sys.exit(code)
