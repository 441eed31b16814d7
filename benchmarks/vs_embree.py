"""Our C++ core vs Embree (embreex, robust mode): BVH build and float32 ray throughput.

Same UV-sphere meshes (1k .. 1M triangles) in both, the same float32 ray batches (common.ray_batches:
primary, shadow to a point light, reflection, incoherent; and "primary 4x4", "shadow 4x4" and
"reflection 4x4", the same rays with the pixels in 4 x 4 blocks, the order in which our renderer
issues a tile's camera rays and their hits' shadow and mirror rays), 1 and 2 threads, best of N. Closest-hit
batches are timed twice on each side: ids (ours `intersect_ids`: t and prim_id; Embree `run()`:
primID) and full record (ours `intersect`; Embree `run(output=1)`: tfar, u, v, Ng, ids). Ours is
timed with coherent packets (the default; the share of rays traced in packets is printed), with
packets but in the caller's order (`tracer.reorder = False`: by default a batch given in image
rows is traced 4 rows at a time, cpp/ray_order.h; the share reordered is printed) and ray by ray
(`tracer.packets = False`); all give the same results bit for bit. Rays ours traces one by one are
first tested 8 at a time against the root box (cpp/root_cull.h; the share answered so is printed),
and on 2 threads a small tracer gives the second worker its own copy (cpp/replicas.h; made by the
first, untimed, 2-thread call of the checks below: 0.45 ms at 10k triangles). Hit counts
are checked to agree (a few grazing rays may differ between two watertight-ish tests; the count of
differing rays is printed). Embree is driven through embreex's single-ray API (rtcIntersect1 /
rtcOccluded1 in a Cython loop); embreex holds the GIL in run() (measured: two Python
threads are slower than one), so Embree on N threads = N worker processes, each with its own scene,
tracing 1/N of the batch at the same moment (rate = rays / slowest worker, IPC excluded). Embree builds with its own TBB pool (all
cores; embreex exposes no device config), ours with the tracer's thread count. Each timed trace,
ours or Embree's, follows an untimed trace of the same batch by the same contender (warm caches
and threads; common.warmed).

    .venv/bin/python benchmarks/vs_embree.py [--tiny] [--sizes 1000 100000] [--res 512]
"""
from __future__ import annotations

import argparse
import sys
import threading

import numpy as np

from common import best_interleaved, best_time, machine, markdown_table, mesh_scene, ray_batches, warmed, write_out


def embree_available() -> bool:
    try:
        import embreex  # noqa: F401
        return True
    except ImportError:
        return False


class EmbreeRunner:
    def __init__(self, verts, faces):
        from embreex import rtcore_scene as rtcs
        from embreex.mesh_construction import TriangleMesh
        self.scene = rtcs.EmbreeScene(robust=True)
        TriangleMesh(self.scene, np.ascontiguousarray(verts, np.float32), np.ascontiguousarray(faces, np.int32))
        self.scene.run(np.zeros((1, 3), np.float32), np.array([[0, 0, 1.0]], np.float32))  # commit (build)

    def run(self, o, d, tmax, occluded: bool, threads: int, output: bool = False):
        """primID per ray (-1: miss); output=True (closest hit only): embreex's full record
        (tfar, u, v, Ng, primID, geomID), the closest match to our `intersect`."""
        query = "OCCLUDED" if occluded else "INTERSECT"
        dists = np.ascontiguousarray(np.where(np.isfinite(tmax), tmax, 1e30), np.float32)
        kw = {"output": 1} if output and not occluded else {}
        if threads <= 1:
            return self.scene.run(o, d, dists=dists.copy(), query=query, **kw)
        parts = np.array_split(np.arange(len(o)), threads)
        out = [None] * threads

        def work(k):
            i = parts[k]
            out[k] = self.scene.run(o[i], d[i], dists=dists[i].copy(), query=query, **kw)
        ts = [threading.Thread(target=work, args=(k,)) for k in range(threads)]
        for t in ts:
            t.start()
        for t in ts:
            t.join()
        return np.concatenate(out)


_WORKER = {}


def _worker_init(verts, faces, barrier):
    _WORKER["emb"] = EmbreeRunner(verts, faces)
    _WORKER["barrier"] = barrier


def _worker_trace(job):
    import time
    o, d, t1, occl, output, reps, barrier_t = job
    while time.time() < barrier_t:  # start both workers together
        pass
    _WORKER["emb"].run(o, d, t1, occl, 1, output)  # untimed, as common.warmed does for the others
    best = np.inf
    for _ in range(reps):
        # Every timed run starts together again: the workers' halves of a batch differ in cost
        # (the shadow batch's two halves: 4 % and 26 % of rays into the sphere), so after the
        # warm-up the slower one would otherwise run partly alone, with the machine to itself.
        _WORKER["barrier"].wait(timeout=120)
        t0 = time.perf_counter()
        _WORKER["emb"].run(o, d, t1, occl, 1, output)
        best = min(best, time.perf_counter() - t0)
    return best


class EmbreePool:
    """Embree on N processes (embreex holds the GIL): each builds the scene once and traces 1/N of
    the batch; the rate is N_rays / (slowest worker's best time), IPC excluded."""

    def __init__(self, verts, faces, n):
        import multiprocessing as mp
        self.n = n
        ctx = mp.get_context("fork")
        # One task per worker (pool.map's chunks of 1): each waits for the others at the barrier.
        self.pool = ctx.Pool(n, _worker_init, (verts, faces, ctx.Barrier(n)))

    def seconds(self, o, d, t1, occl, output=False):
        """One timed run: seconds of the slowest worker (each traces its 1/N at the same moment)."""
        return len(o) / self.rate(o, d, t1, occl, 1, output) / 1e6

    def rate(self, o, d, t1, occl, reps, output=False):
        import time
        parts = np.array_split(np.arange(len(o)), self.n)
        start = time.time() + 0.2
        ts = self.pool.map(_worker_trace, [(o[i], d[i], t1[i], occl, output, reps, start) for i in parts], chunksize=1)
        return len(o) / max(ts) / 1e6

    def close(self):
        self.pool.close()
        self.pool.join()


def embree_build_time(verts, faces, repeats):
    return best_time(lambda: EmbreeRunner(verts, faces), repeats)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tiny", action="store_true", help="seconds: 1k and 10k triangles, 64^2 rays, best of 1")
    ap.add_argument("--sizes", type=int, nargs="*")
    ap.add_argument("--res", type=int)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--threads", type=int, nargs="*", default=[1, 2])
    args = ap.parse_args(argv)
    from raycast_core import RenderSettings
    from raycast_core.backend_cpp import CppTracer
    sizes = args.sizes or ([1000, 10000] if args.tiny else [1000, 10000, 100000, 1000000])
    res = args.res or (64 if args.tiny else 512)
    reps = 1 if args.tiny else args.repeats
    have_embree = embree_available()
    print(f"machine: {machine()}")
    if not have_embree:
        print("embreex not installed: only our numbers are printed (pip install embreex)")
    batches = ray_batches(res, blocks=True)
    build_rows, trace_rows = [], []
    for size in sizes:
        scene, v, f = mesh_scene(size)
        T = scene.num_triangles
        for th in args.threads:
            ours_b = best_time(lambda: CppTracer(scene, RenderSettings(threads=th)), reps)
            emb_b = embree_build_time(v, f, reps) if have_embree else float("nan")
            build_rows.append((T, th, f"{ours_b * 1e3:.1f}", f"{emb_b * 1e3:.1f}", f"{emb_b / ours_b:.2f}"))
            print(f"build T={T} threads={th}: ours {ours_b * 1e3:.1f} ms, embree {emb_b * 1e3:.1f} ms", flush=True)
        tracer = CppTracer(scene, RenderSettings(threads=1))
        emb = EmbreeRunner(v, f) if have_embree else None
        pools = {th: EmbreePool(v, f, th) for th in args.threads if th > 1} if have_embree else {}
        for name, (o, d, t0, t1) in batches.items():
            occl = name.startswith("shadow")
            n = len(o)
            for th in args.threads:
                tracer.threads = th
                # Check the results first (ours with and without packets, Embree), then time every
                # contender in turn (best_interleaved): ours with packets (the default) and ray by
                # ray (tracer.packets = False; bit-identical results, tests/test_cpp_packets.py).
                if occl:
                    ours_hit = tracer.occluded(o, d, t0, t1)
                    again = lambda: tracer.occluded(o, d, t0, t1)  # noqa: E731
                    expect = ours_hit
                else:
                    full = tracer.intersect(o, d, t0, t1)
                    ours_hit = full.prim_id >= 0
                    t_ids, p_ids = tracer.intersect_ids(o, d, t0, t1)
                    assert np.array_equal(p_ids, full.prim_id) and np.array_equal(t_ids, full.t)
                    again = lambda: tracer.intersect_ids(o, d, t0, t1)[1]  # noqa: E731
                    expect = p_ids
                share = tracer.last_packet_rays / n
                reordered = tracer.last_reordered_rays / n
                root_missed = tracer.last_root_miss_rays / n
                for flag in ("packets", "reorder", "root_cull", "replicas"):  # any off: the same results
                    setattr(tracer, flag, False)
                    assert np.array_equal(again(), expect), flag
                    setattr(tracer, flag, True)

                def ours(kind, packets, reorder=True):
                    def fn():
                        tracer.packets = packets
                        tracer.reorder = reorder
                        if occl:
                            tracer.occluded(o, d, t0, t1)
                        elif kind == "ids":
                            tracer.intersect_ids(o, d, t0, t1)
                        else:
                            tracer.intersect(o, d, t0, t1)
                        tracer.packets = tracer.reorder = True
                    return warmed(fn)
                # Every timed call follows an untimed one of the same contender (common.warmed;
                # the Embree workers do the same in _worker_trace).
                # "ids in order": the caller's order kept (tracer.reorder = False; cpp/ray_order.h).
                fns = {"ids": ours("ids", True), "ids in order": ours("ids", True, False), "ids 1by1": ours("ids", False)}
                if not occl:
                    fns["full"] = ours("full", True)
                if emb is not None:
                    # embreex returns primID (intersect) or 0 / -1 (occluded): -1 = no hit.
                    e_hit = emb.run(o, d, t1, occl, 1) != -1
                    diff = int(np.sum(e_hit != ours_hit))
                    if th == 1:
                        fns["e ids"] = warmed(lambda: emb.run(o, d, t1, occl, 1))
                        if not occl:
                            fns["e full"] = warmed(lambda: emb.run(o, d, t1, occl, 1, True))
                    else:  # embreex holds the GIL in run(): th processes
                        fns["e ids"] = lambda: pools[th].seconds(o, d, t1, occl)  # noqa: E731
                        if not occl:
                            fns["e full"] = lambda: pools[th].seconds(o, d, t1, occl, True)  # noqa: E731
                else:
                    diff = -1
                best = best_interleaved(fns, reps)
                row = {k: n / v / 1e6 for k, v in best.items()}
                row["share"] = share
                row.setdefault("full", row["ids"])
                e_ids = row.get("e ids", float("nan"))
                e_full = row.get("e full", e_ids)
                f2 = lambda x: f"{x:.2f}"  # noqa: E731
                trace_rows.append((T, name, th, n, f"{row['share'] * 100:.0f}%", f"{reordered * 100:.0f}%",
                                   f"{root_missed * 100:.0f}%", f2(row["ids"]), f2(row["ids in order"]), f2(row["ids 1by1"]), f2(e_ids),
                                   f2(row["ids"] / e_ids), f2(row["ids in order"] / e_ids),
                                   f2(row["ids 1by1"] / e_ids),
                                   "-" if occl else f2(row["full"]), "-" if occl else f2(e_full),
                                   "-" if occl else f2(row["full"] / e_full),
                                   int(ours_hit.sum()), diff))
                print(f"T={T} {name:>10} threads={th}: ours {row['ids']:.2f} Mrays/s "
                      f"({row['share'] * 100:.0f}% in packets, {reordered * 100:.0f}% reordered, "
                      f"{root_missed * 100:.0f}% root-box misses; caller's order "
                      f"{row['ids in order']:.2f}; ray by ray {row['ids 1by1']:.2f}), embree {e_ids:.2f}: "
                      f"ratio {row['ids'] / e_ids:.2f} (ray by ray {row['ids 1by1'] / e_ids:.2f})"
                      + ("" if occl else f"; full record ours {row['full']:.2f} vs embree output=1 {e_full:.2f}: "
                                         f"{row['full'] / e_full:.2f}")
                      + f"; hits {int(ours_hit.sum())}, differing {diff}", flush=True)
        for p in pools.values():
            p.close()
    md = ["# Our core vs Embree (embreex, robust)", "", f"machine: {machine()}", "",
          "## BVH build (ours: CppTracer construction incl. conversion; Embree: scene + mesh + commit)", "",
          markdown_table(["triangles", "threads (ours)", "ours ms", "embree ms", "embree/ours (>1: we are faster)"],
                         build_rows), "",
          "## Trace throughput (float32, best of %d, Mrays/s)" % reps, "",
          "Same results compared two ways. **ids**: ours `intersect_ids` (t and prim_id, bit-identical "
          "to `intersect`'s) or `occluded`, vs Embree's `run()` (primID, or 0/-1 for occlusion): the "
          "same output. **full**: ours `intersect` (t, ids, barycentrics, position with error bound, "
          "geometric and shading normals, object, material) vs Embree `run(output=1)` (tfar, u, v, "
          "unnormalised Ng, primID, geomID). Ours runs coherent packets of 32 or 16 rays where they apply "
          "(`packets`: share of rays; cpp/frustum.h) and ray by ray elsewhere; 'ray by ray' is the "
          "same call with `tracer.packets = False`. Rays given in image rows are traced 4 rows at a "
          "time (`reordered`: share of rays; cpp/ray_order.h); 'caller's order' is the same call with "
          "`tracer.reorder = False`. Rays traced one by one are first tested against the root box, "
          "8 at a time, and those that miss it answered as misses (`root-box misses`: share of rays; "
          "cpp/root_cull.h). On 2 threads a tracer whose traversal data fits the L2 cache gives the "
          "second worker its own copy (cpp/replicas.h). Embree on N > 1 threads: N processes.", "",
          markdown_table(["triangles", "rays", "threads", "N", "in packets", "reordered", "root-box misses", "ours ids",
                          "ours ids caller's order", "ours ids ray by ray", "embree ids", "ours/embree",
                          "caller's order/embree", "ray by ray/embree", "ours full", "embree full",
                          "full ours/embree", "hits (ours)", "hit/miss differing"], trace_rows), ""]
    path = write_out("vs_embree.md", "\n".join(md))
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
