"""``trihex study envmap``: environment-map importance sampling, methods (a) and (b).

Method (a), sampler ``trihex``: Mitsuba's ``envmap`` emitter warps the sampler's 2D emitter
sample (Hierarchical2D); the trihex sampler feeds it its per-pixel set of that dimension
(CMJ by default, a trihex set with ``dims='trihex'``).
Method (b), ``trihex_envmap``: the ``trihex_envmap`` emitter places the light samples with
the exact-intensity adaptive trihex sampler on the map's equal-area square (``trihex.plugins.envmap``);
its scenes are reloaded per spp (the emitter's sample_count) and the light-pool build time
is reported apart from the render time.
Every map is rendered on a diffuse and a glossy object, with emitter samples only and
with MIS (one emitter + one BSDF sample, ``direct``), for every sampler, spp and seed,
against a cached multijitter reference. Maps are checked before any render: NaN,
infinite or negative texels are an error that counts them.
"""
from __future__ import annotations

import json
import time
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from tqdm import tqdm  # noqa: E402

from trihex.fileio import save_csv  # noqa: E402
from trihex.resources import scenes_dir  # noqa: E402
from trihex.runtime.density import LUMINANCE  # noqa: E402
from trihex.studies import render as rd  # noqa: E402
from trihex.studies.pixel import COLORS, SEED_STRIDE, bias_check, reference, summarize  # noqa: E402

MAPS = ("sunset", "courtyard", "forest", "sunrise", "studio")     # smooth ... peaky
OBJECTS = {"diffuse": "env_diffuse", "glossy": "env_glossy"}
STRATEGIES = {"emitter": {"bsdf_samples": 0}, "mis": {"bsdf_samples": 1}}
SAMPLERS = rd.BUILTIN_SAMPLERS + ("trihex",
            rd.ADAPTIVE_LIGHT)


def map_path(name: str) -> Path:
    """A map name (scenes/envmaps/NAME.exr) or a path to an EXR."""
    p = Path(name)
    if p.suffix.lower() == ".exr" and p.is_file():
        return p.resolve()
    q = scenes_dir() / "envmaps" / f"{name}.exr"
    if not q.is_file():
        raise rd.RenderError(f"unknown environment map '{name}' (no {q}); valid: "
                             f"{', '.join(MAPS)} or a path to an .exr file")
    return q


#: Negative texels down to this fraction of the map's mean are lossy-compression noise (the
#: shipped DWAB maps have 3-826 such texels, at worst -0.0022 against a mean of 0.80).
NOISE_FLOOR = 1e-2


def check_map(path: Path) -> dict:
    """Texel statistics of an RGB map. NaN, infinite, or clearly negative texels (below
    -NOISE_FLOOR x mean) are an error that counts them; tiny negatives are counted only."""
    import mitsuba as mi
    arr = np.array(mi.Bitmap(str(path)), dtype=np.float64)
    finite_mean = float(np.nan_to_num(arr, nan=0, posinf=0, neginf=0).mean())
    bad = {"NaN": int(np.isnan(arr).any(-1).sum()), "infinite": int(np.isinf(arr).any(-1).sum()),
           "negative": int((arr < -NOISE_FLOOR * abs(finite_mean)).any(-1).sum())}
    if any(bad.values()):
        what = ", ".join(f"{n} {k}" for k, n in bad.items() if n)
        raise rd.RenderError(f"environment map {path} has {what} texels; radiance must be "
                             "finite and >= 0 (fix or clamp the map)")
    lum = arr[..., :3] @ LUMINANCE
    h = lum.shape[0]
    w = np.sin((np.arange(h) + 0.5) / h * np.pi)[:, None]
    weighted = lum * w
    return {"width": arr.shape[1], "height": h, "mean": float(lum.mean()),
            "peak_over_mean": float(weighted.max() / max(weighted.mean(), 1e-300)),
            "tiny_negative_texels": int((arr < 0).any(-1).sum())}


def envmap_study(out: Path, maps=MAPS, spps=(1, 4, 16, 64, 256), seeds: int = 3, res: int = 96,
                 samplers=SAMPLERS, objects=tuple(OBJECTS), strategies=tuple(STRATEGIES),
                 bias_renders: int = 16, chi2_sets: int = 4096, progress: bool = True,
                 bias_spps=(16,), report: bool = False) -> tuple[list[dict], dict, dict]:
    """Render, measure, chart; returns the CSV rows, the bias check of trihex (a) and (b)
    per map, configuration and spp of ``bias_spps`` (z of the mean of ``bias_renders``
    renders with distinct render seeds) and the chi^2 test of (b)'s light pool per map
    (64 samples x ``chi2_sets`` sets; 0 = none). ``report``: also ``report.html`` (the
    seed-0 images at the spp nearest 16 beside the reference)."""
    import mitsuba as mi
    paths = {m: map_path(m) for m in maps}
    if mi.variant() is None:
        mi.set_variant("scalar_rgb")                              # enough to read bitmaps
    stats = {m: check_map(p) for m, p in paths.items()}           # before any render
    rd.use_variant()
    rows: list[dict] = []
    load_seconds: dict[str, float] = {}                 # scene load (light pool) per map/spp
    total = len(maps) * len(objects) * len(strategies) * len(samplers) * len(spps) * seeds
    shown_spp = min(spps, key=lambda v: abs(np.log2(v / 16)))
    shown: dict = {}
    bar = tqdm(total=total, desc="envmap study", disable=not progress)
    for m in maps:
        for obj in objects:
            for strat in strategies:
                params = {"envmap": str(paths[m]), **STRATEGIES[strat]}
                ref = reference(out, OBJECTS[obj], res, progress, params=params)
                if report:
                    from trihex.studies.report import Shown
                    shown[f"{m}/{obj}/{strat}"] = Shown(reference=ref, spp=shown_spp)
                for sampler in samplers:
                    scene = None
                    for spp in spps:
                        if scene is None or sampler == rd.ADAPTIVE_LIGHT:
                            t0 = time.perf_counter()
                            scene = rd.load_scene(OBJECTS[obj], sampler, spp, res, **params)
                            load_seconds[f"{m}|{sampler}|{spp}"] = max(
                                load_seconds.get(f"{m}|{sampler}|{spp}", 0.0),
                                time.perf_counter() - t0)
                        scene.sensors()[0].sampler().set_sample_count(spp)
                        if rd.actual_spp(scene) != spp:
                            bar.update(seeds)
                            continue
                        rd.render(scene, spp, seed=SEED_STRIDE * 255)        # compile
                        for k in range(seeds):
                            img, sec = rd.render(scene, spp, seed=1 + SEED_STRIDE * k)
                            if not np.isfinite(img).all():
                                raise rd.RenderError(f"{sampler} produced non-finite pixels on "
                                                     f"{m} ({obj}, {strat}, {spp} spp)")
                            if report and k == 0 and spp == shown_spp:
                                shown[f"{m}/{obj}/{strat}"].images[sampler] = img
                            rows.append({"map": m, "object": obj, "strategy": strat,
                                         "sampler": sampler, "spp": spp, "seed": k,
                                         "mse": float(np.mean((img - ref) ** 2)),
                                         "seconds": sec})
                            bar.update(1)
    bar.close()
    bias = {}
    checked = [s for s in ("trihex", rd.ADAPTIVE_LIGHT) if s in samplers]
    if bias_renders > 1:
        for sampler in checked:
            for m in maps:
                for obj in objects:
                    for strat in strategies:
                        params = {"envmap": str(paths[m]), **STRATEGIES[strat]}
                        for spp in bias_spps:
                            bias[f"{sampler}|{m}/{obj}/{strat}|{spp}"] = bias_check(
                                out, OBJECTS[obj], res, renders=bias_renders, spp=spp,
                                sampler=sampler, progress=False, params=params)
    chi2 = {}
    if rd.ADAPTIVE_LIGHT in samplers and chi2_sets > 0:
        for m in maps:
            chi2[m] = chi2_pool(paths[m], sets=chi2_sets)
    save_csv(out / "envmap.csv", ["map", "object", "strategy", "sampler", "spp", "seed", "mse",
                                  "seconds"],
             [[r["map"], r["object"], r["strategy"], r["sampler"], r["spp"], r["seed"],
               f"{r['mse']:.6e}", f"{r['seconds']:.4f}"] for r in rows])
    (out / "envmap_summary.json").write_text(json.dumps({
        "maps": stats, "bias": bias, "chi2": chi2, "load_seconds": load_seconds, "mean": summarize(
        [dict(r, scene=f"{r['map']}/{r['object']}/{r['strategy']}") for r in rows])}, indent=1))
    chart(out, rows, maps, objects, strategies)
    if report:
        from trihex.studies.report import write_report
        write_report(out, "trihex envmap study",
                     [dict(r, scene=f"{r['map']}/{r['object']}/{r['strategy']}") for r in rows],
                     ["envmap_study.png"], shown)
    return rows, bias, chi2


def chart(out: Path, rows: list[dict], maps, objects, strategies) -> None:
    from trihex.studies.figures import save_figure
    configs = [(o, s) for o in objects for s in strategies]
    fig, axes = plt.subplots(len(configs) + 1, len(maps), figsize=(3.6 * len(maps),
                                                                    3.0 * (len(configs) + 1)),
                             squeeze=False)
    summ = summarize([dict(r, scene=f"{r['map']}/{r['object']}/{r['strategy']}") for r in rows])
    labels = [s for s in SAMPLERS if any(r["sampler"] == s for r in rows)]
    for j, m in enumerate(maps):
        for i, (o, s) in enumerate(configs + [configs[0]]):
            ax = axes[i, j]
            timed = i == len(configs)
            for lab in labels:
                pts = sorted((int(k.split("|")[2]), v) for k, v in summ.items()
                             if k.startswith(f"{m}/{o}/{s}|{lab}|"))
                if not pts:
                    continue
                x = [v["seconds"] for _, v in pts] if timed else [p for p, _ in pts]
                ax.loglog(x, [v["mse"] for _, v in pts], marker="o", ms=3, label=lab,
                          color=COLORS.get(lab, "k"), lw=2 if lab.startswith("trihex") else 1)
            ax.set_title(f"{m}: {o}, {s}" + (" (vs time)" if timed else ""), fontsize=9)
            ax.set_xlabel("seconds" if timed else "spp", fontsize=8)
            ax.grid(True, which="both", alpha=0.3)
    axes[0, 0].legend(fontsize=7)
    fig.tight_layout()
    save_figure(fig, out / "envmap_study.png")
    plt.close(fig)


def chi2_pool(path: Path, sample_count: int = 64, sets: int = 4096, res: int = 48,
              ires: int = 64) -> dict:
    """mitsuba.chi2 test of trihex_envmap's light pool against its ``pdf_direction``.

    The pool is a finite set: every filled slot of its sets x sample_count is fed to the
    histogram exactly once (the sample function ignores chi2's own uniform inputs),
    so the test compares the placed points with the density the emitter reports.
    Blue-noise sets give a chi^2 below its degrees of freedom by construction: only a
    rejection is informative. ``ires`` 64 sub-cells per cell side: at chi2's default 4 the
    pdf integration misses the maps' detail and Mitsuba's own envmap fails as well.
    """
    import drjit as dr
    import mitsuba as mi
    from mitsuba import chi2
    em = mi.load_dict({"type": rd.ADAPTIVE_LIGHT, "filename": str(path),
                       "sample_count": sample_count, "sets": sets})
    q = np.repeat(np.arange(em.Q), em.S)
    j = np.tile(np.arange(em.S), em.Q)
    codes = mi.Point2f(((j + 0.5) / em.S).astype(np.float32),
                       ((q + 0.5) / em.Q).astype(np.float32))
    ds = em.sample_direction(dr.zeros(mi.Interaction3f, len(q)), codes)[0]
    filled = np.nonzero(np.array(ds.pdf) > 0)[0]            # empty slots place no point
    dirs = dr.gather(mi.Vector3f, ds.d, mi.UInt32(filled))
    total = len(filled)

    def sample(_):
        return dirs

    def pdf(d):
        ds = dr.zeros(mi.DirectionSample3f, dr.width(d))
        ds.d = d
        return em.pdf_direction(dr.zeros(mi.Interaction3f, dr.width(d)), ds)

    test = chi2.ChiSquareTest(domain=chi2.SphericalDomain(), sample_func=sample, pdf_func=pdf,
                              sample_dim=2, sample_count=total, res=res, ires=ires)
    ok = test.run(significance_level=0.01, quiet=True)
    return {"map": path.stem, "sample_count": em.S, "sets": em.Q, "points": total,
            "slots": len(q),
            "p_value": float(test.p_value) if test.p_value is not None else None,
            "passed": bool(ok)}
