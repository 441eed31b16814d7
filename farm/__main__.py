"""CLI: ``python -m farm render scene.blend --frames 1-250 [--scheduler tcp://head:8786]
[--workers N] [--out PATTERN]`` and ``python -m farm validate scenes... --out DIR``.

render: exit 0 when every frame is rendered or already complete, 1 when any frame failed (listed
at the end), 2 on a usage error. validate: the exit codes of ``python -m validation`` (0 all
pass, 1 a scene failed its checks, 3 a scene could not run). See docs/farm.md.
"""
from __future__ import annotations

import argparse
import sys


def _cluster_args(ap):
    ap.add_argument("--scheduler", help="tcp://host:8786 of a running `dask scheduler` "
                    "(default: a LocalCluster on this machine)")
    ap.add_argument("--workers", type=int, default=2, help="LocalCluster workers (default 2)")
    ap.add_argument("--retries", type=int, default=2,
                    help="extra attempts for a task that crashed (default 2)")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m farm", description=__doc__.split("\n")[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("render", help="render a frame range with the Whitted Raycaster")
    r.add_argument("blend")
    r.add_argument("--frames", help="e.g. 1-250, 1-250x5, 1,5,9-12 (default: the scene's range)")
    r.add_argument("--out", help="output pattern like blender -o ('#' = frame digits, "
                   "'//' = next to the .blend); default: the scene's render.filepath")
    r.add_argument("--runner", choices=("bpy", "blender"), default="bpy",
                   help="bpy: the worker's Python with bpy 5.0.1 (default); blender: `blender -b`")
    r.add_argument("--python", help="interpreter with bpy for --runner bpy (default: the worker's)")
    r.add_argument("--blender", default="blender", help="binary for --runner blender")
    r.add_argument("--threads", type=int, help="engine threads per frame (default: the scene's)")
    r.add_argument("--timeout", type=float, default=1800, help="seconds per frame attempt")
    _cluster_args(r)
    v = sub.add_parser("validate", help="the Mitsuba/Cycles cross-check over many scenes")
    v.add_argument("blends", nargs="+")
    v.add_argument("--out", required=True, help="directory for report.html/json")
    v.add_argument("--res-scale", type=float, default=1.0)
    v.add_argument("--aa", type=int, default=2)
    v.add_argument("--backend", default="cpp", choices=("cpp", "reference"))
    v.add_argument("--timeout", type=float, default=3600, help="seconds per scene attempt")
    _cluster_args(v)
    args = ap.parse_args(argv)
    if args.workers < 1:
        ap.error("--workers must be >= 1")
    from .cluster import connect
    with connect(args.scheduler, args.workers) as client:
        if args.cmd == "render":
            from .render_frame import parse_frames
            from .render import render_frames
            if args.frames:
                try:
                    parse_frames(args.frames)
                except ValueError as e:
                    ap.error(str(e))
            run = render_frames(client, args.blend, args.frames, args.out, args.runner,
                                args.python, args.blender, args.threads, args.retries,
                                args.timeout)
            return run.exit_code
        from .validate import validate_scenes
        return validate_scenes(client, args.blends, args.out, args.res_scale, args.aa,
                               args.backend, args.retries, args.timeout).exit_code


if __name__ == "__main__":
    sys.exit(main())
