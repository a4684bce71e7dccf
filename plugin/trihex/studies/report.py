"""A study's report page: ``report.html`` in the study's folder, to look at rather than read.

The page holds the table of mean errors (and each sampler's ratio to the baseline), the
study's charts, and per scene the reference beside each shown sampler's image at one spp
(the pixel study shows independent, multijitter and the trihex samplers), the
same zoomed crop of each (the window where the samplers' errors differ most) and per-pixel
error maps on one colour scale. It is one HTML file with inline CSS and no script; its
images are PNGs in ``report/`` beside it, linked by relative paths, so the folder can be
moved or served as it is. Every file is written atomically.

``write_report(out, title, rows, charts, scenes)``:

==========  =====================================================================
``rows``    dicts with ``scene``, ``sampler``, ``spp``, ``mse``, ``seconds`` (per seed)
``charts``  PNG file names in ``out`` (error against spp and against time)
``scenes``  label -> ``Shown``: the reference and the samplers' images at one spp
==========  =====================================================================
"""
from __future__ import annotations

import html
from dataclasses import dataclass, field
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from scipy.ndimage import uniform_filter  # noqa: E402

from trihex.fileio import write_atomic  # noqa: E402
from trihex.studies.renderjob import srgb_preview  # noqa: E402

#: The sampler every ratio in the table is taken against, when it is in the study.
BASELINE = "multijitter"
#: Displayed width of every image and crop, CSS pixels.
TILE_PX = 220


@dataclass
class Shown:
    """One scene's images: the reference and each sampler's render at ``spp``; ``about``:
    what the heading says of the scene besides its label (filter, size)."""
    reference: np.ndarray
    spp: int
    images: dict = field(default_factory=dict)
    about: str = ""
    samples: dict = field(default_factory=dict)    # sampler -> PNG of where samples went


def write_png(path: Path, rgb8: np.ndarray) -> None:
    """An 8-bit RGB image as PNG, atomically."""
    import io
    buf = io.BytesIO()
    plt.imsave(buf, rgb8, format="png")
    write_atomic(path, buf.getvalue())


def _luminance_error(img: np.ndarray, ref: np.ndarray) -> np.ndarray:
    return np.mean((img[..., :3] - ref[..., :3]) ** 2, axis=-1)


def crop_window(errors: list[np.ndarray], size: int) -> tuple[int, int]:
    """(row, column) of the size x size window where the samplers' mean errors differ most
    (the largest spread between the best and the worst sampler's window mean)."""
    means = np.stack([uniform_filter(e, size=size, mode="nearest") for e in errors])
    spread = means.max(axis=0) - means.min(axis=0) if len(errors) > 1 else means[0]
    h, w = spread.shape
    half = size // 2
    inner = spread[half:h - (size - half) + 1, half:w - (size - half) + 1]
    if inner.size == 0:
        return 0, 0
    r, c = np.unravel_index(int(np.argmax(inner)), inner.shape)
    return int(r), int(c)


def _zoom(rgb8: np.ndarray, r: int, c: int, size: int) -> np.ndarray:
    k = max(1, TILE_PX // size)
    return np.repeat(np.repeat(rgb8[r:r + size, c:c + size], k, axis=0), k, axis=1)


def _outline(rgb8: np.ndarray, r: int, c: int, size: int) -> np.ndarray:
    out = rgb8.copy()
    colour = np.array([0, 220, 255], np.uint8)
    r1, c1 = min(r + size, out.shape[0]) - 1, min(c + size, out.shape[1]) - 1
    out[r, c:c1 + 1] = out[r1, c:c1 + 1] = colour
    out[r:r1 + 1, c] = out[r:r1 + 1, c1] = colour
    return out


def _error_image(err: np.ndarray, lo: float, hi: float) -> np.ndarray:
    t = (np.log10(np.maximum(err, lo)) - np.log10(lo)) / max(np.log10(hi / lo), 1e-12)
    rgba = plt.get_cmap("inferno")(np.clip(t, 0, 1))
    return (rgba[..., :3] * 255 + 0.5).astype(np.uint8)


def _colour_bar(path: Path) -> None:
    t = np.tile(np.linspace(0, 1, 256), (12, 1))
    write_png(path, (plt.get_cmap("inferno")(t)[..., :3] * 255 + 0.5).astype(np.uint8))


def _slug(text: str) -> str:
    """``text`` as a file-name part: letters, digits, '-' and '_'."""
    return "".join(ch if ch.isalnum() or ch in "-_" else "_" for ch in text)


def _scene_images(folder: Path, label: str, shown: Shown) -> dict:
    """Write one scene's PNGs; returns the names and the error scale for the page."""
    ref8 = srgb_preview(shown.reference)
    h, w = ref8.shape[:2]
    size = max(4, min(h, w) // 4)
    errors = {s: _luminance_error(img, shown.reference) for s, img in shown.images.items()}
    r, c = crop_window(list(errors.values()), size) if errors else (0, 0)
    pos = np.concatenate([e[e > 0] for e in errors.values()]) if errors else np.zeros(0)
    hi = float(np.percentile(pos, 99.5)) if pos.size else 1.0
    lo = hi * 1e-4
    safe = _slug(label)
    names = {"reference": f"{safe}_reference.png", "reference_crop": f"{safe}_reference_crop.png"}
    write_png(folder / names["reference"], _outline(ref8, r, c, size))
    write_png(folder / names["reference_crop"], _zoom(ref8, r, c, size))
    for s, img in shown.images.items():
        tag = _slug(s)
        im8 = srgb_preview(img)
        names[s] = (f"{safe}_{tag}.png", f"{safe}_{tag}_crop.png", f"{safe}_{tag}_error.png")
        write_png(folder / names[s][0], _outline(im8, r, c, size))
        write_png(folder / names[s][1], _zoom(im8, r, c, size))
        write_png(folder / names[s][2], _error_image(errors[s], lo, hi))
    for s, png in shown.samples.items():
        names[f"{s}:samples"] = f"{safe}_{_slug(s)}_samples.png"
        write_atomic(folder / names[f"{s}:samples"], Path(png).read_bytes())
    return {"names": names, "crop": (r, c, size), "scale": (lo, hi),
            "mse": {s: float(e.mean()) for s, e in errors.items()}}


def _table(rows: list[dict], samplers: list[str]) -> str:
    mean: dict = {}
    for r in rows:
        mean.setdefault((r["scene"], int(r["spp"]), r["sampler"]), []).append(
            (float(r["mse"]), float(r["seconds"]), float(r.get("relmse", np.nan))))
    cells = {k: (np.mean([m for m, _, _ in v]), np.mean([t for _, t, _ in v]), len(v),
                 np.mean([e for _, _, e in v])) for k, v in mean.items()}
    keys = sorted({(s, p) for s, p, _ in cells}, key=lambda k: (k[0], k[1]))
    head = "".join(f"<th>{html.escape(s)}</th>" for s in samplers)
    out = [f"<table><tr><th>scene</th><th>spp</th>{head}</tr>"]
    for scene, spp in keys:
        base = cells.get((scene, spp, BASELINE))
        tds = []
        for s in samplers:
            v = cells.get((scene, spp, s))
            if v is None:
                tds.append("<td>–</td>")
                continue
            ratio = f" <b>×{v[0] / base[0]:.2f}</b>" if base and s != BASELINE else ""
            cls = ' class="win"' if base and s != BASELINE and v[0] < base[0] else ""
            rel = ""
            if np.isfinite(v[3]):
                rel = f"<br><small>relMSE {v[3]:.3g}" + (
                    f" ×{v[3] / base[3]:.2f}" if base and s != BASELINE and base[3] > 0
                    else "") + "</small>"
            tds.append(f"<td{cls}>{v[0]:.3g}{ratio}{rel}<br><small>{v[1]:.3f} s, n={v[2]}"
                       "</small></td>")
        out.append(f"<tr><td>{html.escape(scene)}</td><td>{spp}</td>{''.join(tds)}</tr>")
    out.append("</table>")
    return "\n".join(out)


_CSS = """body{font-family:sans-serif;margin:1.5em;color:#222;max-width:1400px}
table{border-collapse:collapse;margin:1em 0}td,th{border:1px solid #ccc;padding:3px 8px;
text-align:right;vertical-align:top}th{background:#eee}td.win{background:#e4f6e4}
.grid{display:grid;grid-template-columns:repeat(var(--n),%dpx);gap:6px;margin:0.5em 0 2em}
.grid img{width:%dpx;image-rendering:pixelated;display:block}.grid div{font-size:12px}
.charts img{max-width:100%%}""" % (TILE_PX, TILE_PX)


def write_report(out: Path, title: str, rows: list[dict], charts: list[str],
                 scenes: dict, notes: list[str] | None = None) -> Path:
    """Write ``out/report.html`` and its images in ``out/report/``; returns the page's path."""
    folder = out / "report"
    folder.mkdir(parents=True, exist_ok=True)
    samplers = sorted({r["sampler"] for r in rows}, key=lambda s: (s != BASELINE, s))
    _colour_bar(folder / "error_scale.png")
    parts = [f"<!DOCTYPE html><html><head><meta charset='utf-8'><title>{html.escape(title)}"
             f"</title><style>{_CSS}</style></head><body><h1>{html.escape(title)}</h1>"]
    parts += [f"<p>{html.escape(n)}</p>" for n in notes or []]
    parts.append(f"<h2>Mean MSE per render</h2><p>Each cell: the mean MSE against the "
                 f"reference, its ratio to {BASELINE} (green: lower), the relMSE "
                 f"(x - ref)² / (ref² + 0.01) where measured, the mean render time and the "
                 f"number of renders.</p>" + _table(rows, samplers))
    if charts:
        parts.append("<h2>Error against spp and against time</h2><div class='charts'>" +
                     "".join(f"<img src='{html.escape(c)}' alt='{html.escape(c)}'>"
                             for c in charts) + "</div>")
    for label, shown in scenes.items():
        info = _scene_images(folder, label, shown)
        r, c, size = info["crop"]
        lo, hi = info["scale"]
        cols = ["reference"] + list(shown.images)
        about = f" ({html.escape(shown.about)})" if shown.about else ""
        parts.append(f"<h2>{html.escape(label)}{about} at {shown.spp} spp</h2><p>Crop: the "
                     f"{size}×{size} window at row {r}, column {c} (outlined), where the "
                     f"samplers' errors differ most. Error maps: squared error per pixel, "
                     f"log scale {lo:.2g} … {hi:.2g}, one scale for the scene "
                     f"<img src='report/error_scale.png' alt='error scale' "
                     f"style='height:10px;width:160px'>.</p>")
        cells_html = []
        for row in ("image", "crop", "error"):
            for s in cols:
                if s == "reference":
                    if row == "error":
                        cells_html.append("<div></div>")
                        continue
                    name = info["names"]["reference" if row == "image" else "reference_crop"]
                    cap = "reference" if row == "image" else ""
                else:
                    name = info["names"][s][("image", "crop", "error").index(row)]
                    cap = f"{s}: MSE {info['mse'][s]:.3g}" if row == "image" else ""
                cells_html.append(f"<div><img src='report/{html.escape(name)}' "
                                  f"alt='{html.escape(s)} {row}'>{html.escape(cap)}</div>")
        if shown.samples:                    # where the adaptive integrators' samples went
            for s in cols:
                name = info["names"].get(f"{s}:samples")
                cells_html.append(f"<div><img src='report/{html.escape(name)}' alt='"
                                  f"{html.escape(s)} samples'>{html.escape(s)}: samples per "
                                  "pixel</div>" if name else "<div></div>")
        parts.append(f"<div class='grid' style='--n:{len(cols)}'>" + "".join(cells_html) +
                     "</div>")
    parts.append("</body></html>")
    page = out / "report.html"
    write_atomic(page, "\n".join(parts).encode())
    return page
