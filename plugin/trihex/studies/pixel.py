"""``trihex study pixel``: render error of trihex against Mitsuba's samplers.

Every scene is rendered with each sampler at each spp over K seeds against a cached
high-spp reference (multijitter, averaged over 1024-spp chunks with distinct seeds; not
ldsampler, whose path-traced mean is biased in Mitsuba 3.9.1: path_box at 1024 spp
0.171868 +- 0.000007 against independent's 0.172373 +- 0.000056); the CSV has one row per render
(scene, sampler, spp, seed, mse, seconds). Render seeds are spaced by 2^24 so that the
built-in samplers' per-pixel hashes (TEA(key, spp * pixel + seed)) never repeat across
seeds. Charts: MSE vs spp, MSE vs wall time, and the radially averaged power spectrum of
the error image (trihex vs independent) at one spp.
"""
from __future__ import annotations

import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from tqdm import tqdm  # noqa: E402

from trihex.fileio import save_csv  # noqa: E402
from trihex.runtime.density import LUMINANCE  # noqa: E402
from trihex.studies import render as rd  # noqa: E402

SAMPLERS = rd.BUILTIN_SAMPLERS + ("trihex",)
SEED_STRIDE = 1 << 24
REFERENCE_SAMPLER = "multijitter"
REFERENCE_SPP = {"aa_checker": 16384}
REFERENCE_SPP_DEFAULT = 8192
COLORS = {"independent": "0.55", "stratified": "tab:olive", "multijitter": "tab:blue",
          "orthogonal": "tab:purple", "ldsampler": "tab:green", "trihex": "tab:red",
          "trihex_envmap": "tab:orange"}


def read_exr(path: Path) -> np.ndarray:
    import mitsuba as mi
    return np.array(mi.Bitmap(str(path)), dtype=np.float64)[..., :3]


def write_exr(path: Path, img: np.ndarray) -> None:
    """Write an RGB float32 EXR atomically."""
    import mitsuba as mi
    tmp = path.with_name(f".{path.name}.tmp.exr")
    mi.Bitmap(np.ascontiguousarray(img, dtype=np.float32)).write(str(tmp))
    tmp.replace(path)


def reference(out: Path, scene_name: str, res: int, progress: bool = True,
              params: dict | None = None) -> np.ndarray:
    """Cached converged image of a scene (multijitter, 1024-spp chunks, distinct seeds);
    ``params`` are extra scene parameters (part of the cache key)."""
    params = params or {}
    spp = REFERENCE_SPP.get(scene_name, REFERENCE_SPP_DEFAULT)
    tag = "".join(f"_{k}-{Path(str(v)).stem}" for k, v in sorted(params.items()))
    path = out / "reference" / f"{scene_name}{tag}_{res}_{REFERENCE_SAMPLER}_{spp}spp.exr"
    if path.is_file():
        return read_exr(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    scene = rd.load_scene(scene_name, REFERENCE_SAMPLER, 1024, res, **params)
    chunks = spp // 1024
    acc = 0.0
    for k in tqdm(range(chunks), desc=f"reference {scene_name}", disable=not progress,
                  leave=False):
        img, _ = rd.render(scene, 1024, seed=977 * SEED_STRIDE // 1024 + 7919 * k)
        acc = acc + img
    ref = acc / chunks
    write_exr(path, ref)
    return ref


def radial_error_spectrum(err: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Radially averaged |FFT|^2 of a luminance error image (frequency in cycles/pixel)."""
    e = err @ LUMINANCE
    e = e - e.mean()
    p = np.abs(np.fft.fft2(e)) ** 2 / e.size
    fy, fx = np.meshgrid(np.fft.fftfreq(e.shape[0]), np.fft.fftfreq(e.shape[1]), indexing="ij")
    f = np.hypot(fx, fy)
    bins = np.linspace(0, 0.5, 26)
    idx = np.digitize(f.ravel(), bins) - 1
    ok = (idx >= 0) & (idx < len(bins) - 1)
    s = np.bincount(idx[ok], weights=p.ravel()[ok], minlength=len(bins) - 1)
    c = np.bincount(idx[ok], minlength=len(bins) - 1)
    with np.errstate(invalid="ignore"):
        return 0.5 * (bins[1:] + bins[:-1]), s / c


def pixel_study(out: Path, scenes=tuple(rd.SCENES), spps=(1, 4, 16, 64, 256), seeds: int = 4,
                res: int = 128, samplers=SAMPLERS, bias_renders: int = 16, images: bool = False,
                progress: bool = True) -> tuple[list[dict], dict]:
    """Render, measure, chart; returns the CSV rows and the bias check (z-scores)."""
    rd.use_variant()
    rows: list[dict] = []
    spectra: dict = {}
    total = len(scenes) * len(samplers) * len(spps) * seeds
    bar = tqdm(total=total, desc="pixel study", disable=not progress)
    for scene_name in scenes:
        ref = reference(out, scene_name, res, progress)
        for label in samplers:
            scene = rd.load_scene(scene_name, label, spps[0], res)
            for spp in spps:
                scene.sensors()[0].sampler().set_sample_count(spp)
                if rd.actual_spp(scene) != spp:       # e.g. orthogonal: prime squares only
                    bar.update(seeds)
                    continue
                rd.render(scene, spp, seed=SEED_STRIDE * 255)     # warm-up: kernel compile
                for k in range(seeds):
                    img, sec = rd.render(scene, spp, seed=1 + SEED_STRIDE * k)
                    err = img - ref
                    rows.append({"scene": scene_name, "sampler": label, "spp": spp, "seed": k,
                                 "mse": float(np.mean(err ** 2)), "seconds": sec})
                    if k == 0 and spp == 16 and (label in ("independent", "multijitter")
                                                    or label.startswith("trihex")):
                        spectra[(scene_name, label)] = radial_error_spectrum(err)
                        if images:
                            save_png(out / "images" / f"{scene_name}_{label}_16spp.png", img)
                    bar.update(1)
        if images:
            save_png(out / "images" / f"{scene_name}_reference.png", ref)
    bar.close()
    bias = {}
    if bias_renders > 1 and "trihex" in samplers:
        bias = {name: bias_check(out, name, res, renders=bias_renders, progress=progress)
                for name in scenes}
    save_csv(out / "pixel.csv", ["scene", "sampler", "spp", "seed", "mse", "seconds"],
             [[r["scene"], r["sampler"], r["spp"], r["seed"], f"{r['mse']:.6e}",
               f"{r['seconds']:.4f}"] for r in rows])
    summary = {"mean": summarize(rows), "bias": bias}
    (out / "pixel_summary.json").write_text(json.dumps(summary, indent=1))
    charts(out, rows, spectra, scenes)
    return rows, bias


def bias_check(out: Path, scene_name: str, res: int, renders: int = 16, spp: int = 16,
               sampler: str = "trihex", progress: bool = True, params: dict | None = None) -> dict:
    """z-scores of the mean of ``renders`` renders against the reference.

    ``z_image``: image-mean difference over its standard error (from the renders' spread);
    ``frac_pixels_3sigma``: share of pixel channels with |z| > 3 (0.27 % when unbiased
    and Gaussian). One scene, as a user loads it (for ``trihex_envmap``: one light pool
    with default properties), rendered with distinct render seeds.
    """
    ref = reference(out, scene_name, res, progress=False, params=params)
    scene = rd.load_scene(scene_name, sampler, spp, res, **(params or {}))
    imgs = []
    for k in tqdm(range(renders), desc=f"bias {scene_name}", disable=not progress, leave=False):
        imgs.append(rd.render(scene, spp, seed=(1 << 31) + SEED_STRIDE * k)[0])
    imgs = np.stack(imgs)
    means = imgs.mean(axis=(1, 2, 3))
    z_img = (means.mean() - ref.mean()) / (means.std(ddof=1) / np.sqrt(renders))
    se = imgs.std(axis=0, ddof=1) / np.sqrt(renders)
    ok = se > 0
    zp = np.abs(imgs.mean(axis=0) - ref)[ok] / se[ok]
    return {"renders": renders, "spp": spp, "z_image": float(z_img),
            "frac_pixels_3sigma": float(np.mean(zp > 3)), "mean": float(means.mean()),
            "reference_mean": float(ref.mean())}


def save_png(path: Path, img: np.ndarray) -> None:
    """sRGB 8-bit PNG of a linear image (clipped at 1)."""
    from trihex.fileio import publish
    path.parent.mkdir(parents=True, exist_ok=True)
    x = np.clip(img, 0, 1)
    x = np.where(x <= 0.0031308, 12.92 * x, 1.055 * x ** (1 / 2.4) - 0.055)
    tmp = path.with_name(f".{path.name}.tmp.png")
    plt.imsave(tmp, (x * 255 + 0.5).astype(np.uint8))
    publish(tmp, path)


def summarize(rows: list[dict]) -> dict:
    """Mean MSE and seconds per (scene, sampler, spp)."""
    out: dict = {}
    for r in rows:
        key = f"{r['scene']}|{r['sampler']}|{r['spp']}"
        out.setdefault(key, []).append((r["mse"], r["seconds"]))
    return {k: {"mse": float(np.mean([m for m, _ in v])), "seconds": float(np.mean([s for _, s in v])),
                "n": len(v)} for k, v in out.items()}


def charts(out: Path, rows: list[dict], spectra: dict, scenes) -> None:
    from trihex.studies.figures import save_figure
    summ = summarize(rows)
    labels = sorted({r["sampler"] for r in rows}, key=lambda s: (list(COLORS).index(s)
                    if s in COLORS else 99, s))
    extra = iter(("tab:orange", "tab:brown", "tab:pink", "tab:cyan", "k"))
    color = {lab: COLORS.get(lab) or next(extra, "k") for lab in labels}
    fig, axes = plt.subplots(3, len(scenes), figsize=(4.2 * len(scenes), 11), squeeze=False)
    for j, scene_name in enumerate(scenes):
        ax_spp, ax_t, ax_s = axes[0, j], axes[1, j], axes[2, j]
        for lab in labels:
            pts = sorted((int(k.split("|")[2]), v) for k, v in summ.items()
                         if k.startswith(f"{scene_name}|{lab}|"))
            if not pts:
                continue
            spp = [p for p, _ in pts]
            mse = [v["mse"] for _, v in pts]
            sec = [v["seconds"] for _, v in pts]
            style = dict(color=color[lab], marker="o", ms=3,
                         lw=2 if lab.startswith("trihex") else 1)
            ax_spp.loglog(spp, mse, label=lab, **style)
            ax_t.loglog(sec, mse, label=lab, **style)
        for lab in labels:
            if (scene_name, lab) in spectra:
                f, p = spectra[(scene_name, lab)]
                ax_s.semilogy(f, p, color=color[lab], label=lab)
        ax_spp.set_title(f"{scene_name}: MSE vs spp")
        ax_spp.set_xlabel("samples per pixel")
        ax_t.set_title("MSE vs render time")
        ax_t.set_xlabel("seconds (llvm_ad_rgb, 2 threads)")
        ax_s.set_title("error image spectrum, 16 spp")
        ax_s.set_xlabel("frequency (cycles / pixel)")
        for ax in (ax_spp, ax_t):
            ax.set_ylabel("MSE")
            ax.grid(True, which="both", alpha=0.3)
            ax.xaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
        ax_s.grid(True, alpha=0.3)
    axes[0, 0].legend(fontsize=8)
    axes[2, 0].legend(fontsize=8)
    fig.tight_layout()
    save_figure(fig, out / "pixel_study.png")
    plt.close(fig)
