"""Self-contained HTML report (images inlined as base64 PNG) plus JSON, from ``SceneRun``s.

``write_report(runs, out_dir, title) -> (html_path, json_path)``. Metrics are computed on linear
float data (compare.py); the PNGs here are for display only: ``display_png(rgb)`` applies a simple
tonemap x/(1+x) after an exposure that maps the 99th percentile to 0.8, then sRGB gamma.
Each scene shows our render, Mitsuba's, Cycles' (if any), their difference heatmaps, the
pass/fail table with limits and reasons, render times, ray counts, the effect plan and stats.
"""
from __future__ import annotations

import base64
import html
import io
import json
import math
from pathlib import Path

import numpy as np

from .compare import KNOWN_DIFFERENCES, heatmap_rgb
from .conventions import REGISTRY

from . import compare as _compare
THRESHOLDS_TEXT = _compare.__doc__[_compare.__doc__.index("Thresholds and why"):].strip()

SCALE_TO = 320      # display width in CSS pixels (images are upscaled with nearest neighbour)


def _png(rgb8: np.ndarray) -> str:
    import matplotlib.image as mimage
    buf = io.BytesIO()
    mimage.imsave(buf, np.ascontiguousarray(rgb8), format="png")
    return base64.b64encode(buf.getvalue()).decode("ascii")


def display_png(rgb: np.ndarray, exposure_ref: np.ndarray | None = None) -> str:
    rgb = np.nan_to_num(np.asarray(rgb, np.float64)[..., :3], nan=0.0, posinf=1e3)
    ref = rgb if exposure_ref is None else np.asarray(exposure_ref, np.float64)
    p99 = float(np.percentile(ref, 99)) if ref.size else 1.0
    k = 4.0 / max(p99, 1e-6)                 # x/(1+x) = 0.8 at x = 4
    x = rgb * k
    y = x / (1.0 + x)
    srgb = np.where(y <= 0.0031308, 12.92 * y, 1.055 * np.power(np.clip(y, 0, 1), 1 / 2.4) - 0.055)
    return _png((np.clip(srgb, 0, 1) * 255 + 0.5).astype(np.uint8))


def _img(b64: str, caption: str) -> str:
    return (f'<figure><img src="data:image/png;base64,{b64}" width="{SCALE_TO}" '
            f'style="image-rendering:pixelated"><figcaption>{html.escape(caption)}</figcaption></figure>')


def _fmt(v: float) -> str:
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "-"
    if v == 0 or (1e-3 <= abs(v) < 1e4):
        return f"{v:.4g}"
    return f"{v:.3e}"


_VMAX = {"radiance error e": 0.01,  # the anti-aliased map saturates: edges differ by design
         "depth relative error": 1e-4, "normal angle (deg)": 0.05,
         "coverage mismatch": 1.0, "masked pixels": 1.0}

CSS = """body{font-family:sans-serif;margin:1.5em;background:#fafafa;color:#222}
figure{display:inline-block;margin:4px;text-align:center;font-size:12px}
table{border-collapse:collapse;margin:6px 0}td,th{border:1px solid #bbb;padding:2px 8px;font-size:13px}
.pass{background:#d6f5d6}.fail{background:#f8d0d0}pre{background:#eee;padding:6px;font-size:12px}
h2 .badge{font-size:14px;padding:2px 8px;border-radius:4px;margin-left:8px}"""


def scene_html(run) -> str:
    verdict = "PASS" if run.passed else "FAIL"
    cls = "pass" if run.passed else "fail"
    parts = [f'<h2>{html.escape(run.name)}<span class="badge {cls}">{verdict}</span></h2>']
    ref = run.images.get("mitsuba", run.images.get("ours"))
    figs = [_img(display_png(img, ref if not label.endswith("AA") else None), label)
            for label, img in run.images.items()]
    parts.append("<div>" + "".join(figs) + "</div>")
    for label, comp in run.comparisons.items():
        c = "pass" if comp.passed else "fail"
        parts.append(f'<h3 class="{c}">{html.escape(label)}: {"pass" if comp.passed else "FAIL"} '
                     f'<small>({html.escape(comp.thresholds.name)} thresholds)</small></h3>')
        rows = "".join(
            f'<tr class="{"pass" if ch.passed else "fail"}"><td>{html.escape(ch.name)}</td>'
            f'<td>{_fmt(ch.value)}</td><td>{"&le;" if "PSNR" not in ch.name else "&ge;"} '
            f'{_fmt(ch.limit)}</td><td>{"pass" if ch.passed else "FAIL"}</td>'
            f'<td>{html.escape(ch.why)}</td></tr>' for ch in comp.checks)
        parts.append("<table><tr><th>check</th><th>value</th><th>limit</th><th></th><th>what</th>"
                     f"</tr>{rows}</table>")
        parts.append("<table><tr>" + "".join(f"<th>{html.escape(k)}</th>" for k in comp.metrics)
                     + "</tr><tr>" + "".join(f"<td>{_fmt(v)}</td>" for v in comp.metrics.values())
                     + "</tr></table>")
        if comp.masked:
            parts.append("<p><b>Left out of the radiance checks</b> (each share is of all pixels, "
                         f"not counted twice; {comp.metrics.get('checked_share', 0):.1%} checked):"
                         "</p><ul>" + "".join(
                             f"<li><b>{html.escape(n)}</b>: {sh:.2%}. {html.escape(w)}</li>"
                             for n, w, sh in comp.masked) + "</ul>")
        heat = [_img(_png(heatmap_rgb(err, _VMAX.get(key))), f"{key} (0 .. {_VMAX.get(key, 'p99.5')})")
                for key, err in comp.heatmaps.items() if key != "coverage mismatch" or err.any()]
        parts.append("<div>" + "".join(heat) + "</div>")
    times = "".join(f"<tr><td>{html.escape(k)}</td><td>{v:.3f} s</td></tr>" for k, v in run.times.items())
    parts.append(f"<h3>Render times</h3><table>{times}</table>")
    counts = "".join(f"<tr><td>{html.escape(k)}</td><td>{html.escape(str(v))}</td></tr>"
                     for k, v in run.counts.items())
    parts.append(f"<h3>Rays traced</h3><table>{counts}</table>")
    parts.append(f"<h3>Effect plan</h3><pre>{html.escape(run.plan_text)}</pre>")
    parts.append(f"<h3>Ray statistics (ours)</h3><pre>{html.escape(run.stats_text)}</pre>")
    if run.notes:
        parts.append("<h3>Not representable / changed for the references</h3><ul>"
                     + "".join(f"<li>{html.escape(n)}</li>" for n in run.notes) + "</ul>")
    return "\n".join(parts)


def run_json(run) -> dict:
    return {"name": run.name, "passed": run.passed, "times_s": run.times, "counts": run.counts,
            "plan": run.plan_text, "stats": run.stats_text, "notes": run.notes,
            "comparisons": {label: {"passed": c.passed, "thresholds": c.thresholds.name,
                                    "metrics": c.metrics,
                                    "masked": [{"name": n, "why": w, "share": sh}
                                               for n, w, sh in c.masked],
                                    "checks": [vars(ch) for ch in c.checks]}
                            for label, c in run.comparisons.items()}}


def write_report(runs, out_dir, title: str = "Whitted raycaster cross-check") -> tuple[Path, Path]:
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    summary = "".join(f'<tr class="{"pass" if r.passed else "fail"}"><td>{html.escape(r.name)}</td>'
                      f'<td>{"pass" if r.passed else "FAIL"}</td></tr>' for r in runs)
    body = (f"<h1>{html.escape(title)}</h1><table><tr><th>scene</th><th>result</th></tr>{summary}"
            "</table><h3>Known convention differences</h3><p>Masked per pixel where they apply "
            "(conventions.py), with the share in each scene:</p><ul>"
            + "".join(f"<li><b>{html.escape(cd.name)}</b> (vs {', '.join(cd.references)}): "
                      f"{html.escape(cd.why)}</li>" for cd in REGISTRY)
            + "</ul><p>Listed, not masked (below the tolerances on the bundled scenes):</p><ul>"
            + "".join(f"<li>{html.escape(k)}</li>" for k in KNOWN_DIFFERENCES) + "</ul>"
            + f"<h3>How verdicts are reached</h3><pre>{html.escape(THRESHOLDS_TEXT)}</pre>"
            + "".join(scene_html(r) for r in runs))
    page = (f"<!DOCTYPE html><html><head><meta charset='utf-8'><title>{html.escape(title)}</title>"
            f"<style>{CSS}</style></head><body>{body}</body></html>")
    html_path, json_path = out / "report.html", out / "report.json"
    html_path.write_text(page, encoding="utf-8")
    json_path.write_text(json.dumps({"title": title, "passed": all(r.passed for r in runs),
                                     "known_differences": KNOWN_DIFFERENCES,
                                     "convention_masks": [{"name": cd.name, "why": cd.why,
                                                           "references": cd.references}
                                                          for cd in REGISTRY],
                                     "scenes": [run_json(r) for r in runs]}, indent=2,
                                    default=float), encoding="utf-8")
    return html_path, json_path
