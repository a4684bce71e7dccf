"""``trihex study pixel``: render error of trihex against Mitsuba's samplers.

Every scene (a project scene, or any Mitsuba 3 scene file: ``trihex.studies.scenefile``) is
rendered with each sampler at each spp over K seeds against a cached high-spp reference
(multijitter, averaged over 1024-spp chunks with distinct seeds; not ldsampler, whose
path-traced mean is biased in Mitsuba 3.9.1: path_box at 1024 spp 0.171868 +- 0.000007
against independent's 0.172373 +- 0.000056). Without ``--ref-spp`` the reference has as many
chunks as make its noise (the chunks' per-pixel variance over their count) below 2 % of the
smallest MSE, predicted by a pilot (``_reference_plan``) and measured afterwards; project
scenes keep at least their historic 8192 (aa_checker 16384) spp. References are cached
under OUT/reference/ by a hash of the scene, its files, the variant and the settings.

A cell (scene, sampler, spp, seed) is one timed render; finished cells are appended to
OUT/pixel_cells.jsonl as they finish (``trihex.studies.cells``), so a rerun renders only the
cells it has not got, and an interrupted run loses only the cells in flight. Cells run in
this process or on Dask (``trihex.studies.parallel``) with the same numbers. The CSV has one
row per render (scene, sampler, spp, seed, mse, seconds, filter, res, ref_spp). Render seeds
are spaced by 2^24 so that the built-in samplers' per-pixel hashes (TEA(key, spp * pixel +
seed)) never repeat across seeds. Samplers are Mitsuba's, ``trihex[:TABLE]`` and
``trihex-film[:TABLE]`` (the trihex sampler in film mode; not rendered under a box filter,
where it would fall back to trihex's per-pixel sets); ``--filter box,gaussian`` studies
every scene under both filters (labels SCENE_box, SCENE_gaussian). Charts: MSE vs spp, MSE
vs wall time, and the radially averaged power spectrum of the error image (trihex, film
mode, multijitter and independent) at one spp; a verdict per scene names the sampler that
reaches a given MSE in the least render time.
"""
from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from tqdm import tqdm  # noqa: E402

from trihex.fileio import save_csv, write_atomic  # noqa: E402
from trihex.resources import scenes_dir  # noqa: E402
from trihex.studies import cells, parallel, scenefile  # noqa: E402
from trihex.studies import render as rd  # noqa: E402
from trihex.studies.cells import SEED_STRIDE  # noqa: E402  (re-exported for the envmap study)

SAMPLERS = rd.BUILTIN_SAMPLERS + ("trihex", rd.FILM_SAMPLER)
REFERENCE_SAMPLER = "multijitter"
REFERENCE_SPP = {"aa_checker": 16384}
REFERENCE_SPP_DEFAULT = 8192
COLORS = {"independent": "0.55", "stratified": "tab:olive", "multijitter": "tab:blue",
          "orthogonal": "tab:purple", "ldsampler": "tab:green", "trihex": "tab:red",
          rd.FILM_SAMPLER: "tab:brown", "trihex_envmap": "tab:orange"}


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
        img, _ = rd.render(scene, 1024, seed=chunk_seed(k))
        acc = acc + img
    ref = acc / chunks
    write_exr(path, ref)
    return ref


REF_CHUNK = 1024               # spp of one reference chunk (chunks have distinct seeds)
NOISE_TARGET = 0.02            # reference noise / smallest MSE, at most
PILOT_MARGIN = 1.5             # the smallest MSE may fall this far below the pilot's estimate
PILOT_SEED = 0xF0800000        # between the cell seeds' strides: no hash repeats them
BIAS_SEED = 1 << 31
MIN_CHUNKS_FILE = 4            # a --scene file's reference: at least 4 chunks


def bias_seed(k: int) -> int:
    """Render seed of the k-th bias render: BIAS_SEED + SEED_STRIDE k for the first 128
    (Mitsuba's seeds are 32-bit), then the same strides shifted by k // 128."""
    return BIAS_SEED + SEED_STRIDE * (k % 128) + k // 128


def chunk_seed(k: int) -> int:
    """Render seed of reference chunk k (the same formula as the historic references)."""
    return 977 * SEED_STRIDE // 1024 + 7919 * k


@dataclass
class Study:
    """What a pixel study measured: the CSV rows, bias checks, references, verdicts and how
    many cells were rendered now, found done, or skipped (a count the sampler rounds, or
    film mode under a box filter: see ``in_study``)."""
    rows: list
    bias: dict
    references: dict
    verdicts: dict
    cells: dict
    backend: str


def scene_specs(names=(), files=(), sensor: str | None = None, res: tuple | None = None,
                crop: tuple | None = None, filt: str | tuple | None = None,
                variant: str = rd.DEFAULT_VARIANT) -> list[scenefile.SceneSpec]:
    """Project scenes by name and scene files (paths, or project names), parsed, edited and
    test-loaded (errors in one line, before any output). ``filt``: a reconstruction filter
    or several; with several, every scene comes once per filter, labelled SCENE_FILTER."""
    rd.use_variant(variant)
    entries = [((scenes_dir() / f"{n}.xml").resolve(), True) for n in names]
    entries += [scenefile.resolve(f) for f in files]
    filters = [filt] if filt is None or isinstance(filt, str) else list(filt)
    specs = []
    for (path, project), label in zip(entries, scenefile.labels(entries)):
        for f in filters:
            spec = scenefile.prepare(path, project, label if len(filters) == 1 else
                                     f"{label}_{f}", sensor=sensor, res=res, crop=crop,
                                     filt=f, variant=variant, ref_sampler=REFERENCE_SAMPLER)
            spec.min_chunks = (REFERENCE_SPP.get(label, REFERENCE_SPP_DEFAULT) // REF_CHUNK
                               if project else MIN_CHUNKS_FILE)
            specs.append(spec)
    return specs


def sampler_counts(samplers, spps) -> dict:
    """(sampler, spp) -> whether the sampler renders exactly spp (orthogonal: prime squares;
    stratified: squares); a sampler Mitsuba cannot make is refused in one line."""
    import mitsuba as mi
    level = mi.log_level()
    mi.set_log_level(mi.LogLevel.Error)
    out = {}
    try:
        for label in samplers:
            kind, table, extra = rd.sampler_parts(label)
            for spp in spps:
                props = {"type": kind, "sample_count": int(spp), **extra}
                if table:
                    props["table"] = table
                try:
                    out[(label, spp)] = int(mi.load_dict(props).sample_count()) == spp
                except Exception as exc:            # noqa: BLE001 - Mitsuba's own errors
                    raise scenefile.SceneError(f"sampler '{label}': "
                                               f"{scenefile.mitsuba_message(exc)}") from None
    finally:
        mi.set_log_level(level)
    return out


def sampler_fingerprint(label: str) -> str:
    """What a sampler's renders depend on besides the scene: Mitsuba's version (in the scene
    key) for the built-ins; for trihex also its code (plugins, runtime, sampling) and table,
    so cells rendered by an older trihex are not taken for new ones."""
    kind, table, _ = rd.sampler_parts(label)
    if kind != "trihex" and rd.adaptive_wrapper(label) is None:
        return kind
    import hashlib

    from trihex.resources import resolve_table
    root = Path(__file__).resolve().parents[1]          # the trihex package
    h = hashlib.sha256()
    for f in sorted([*root.glob("plugins/*.py"), *root.glob("runtime/*.py"),
                     root / "sampling.py"]):
        h.update(f.name.encode() + f.read_bytes())
    path = resolve_table(table or "blue")
    if path.is_file():
        h.update(path.read_bytes())
    return f"{label}:{h.hexdigest()[:16]}"


def _read_json(path: Path) -> dict:
    try:
        data = json.loads(path.read_text())
        return data if isinstance(data, dict) else {}
    except (OSError, ValueError):
        return {}


def _write_json(path: Path, data: dict) -> None:
    write_atomic(path, json.dumps(data, indent=1).encode())


def _image_task(spec, sampler: str, spp: int, seed: int, variant: str) -> dict:
    return {"spec": spec, "sampler": sampler, "spp": int(spp), "seed": int(seed),
            "variant": variant}


def in_study(spec, sampler: str, spp: int, accepts: dict) -> bool:
    """Whether a cell is rendered: the sampler makes exactly ``spp``, and film mode only
    under a filter other than the box (with a box Mitsuba credits each sample to its lane's
    pixel, and the sampler falls back to its per-pixel sets: the cell would repeat trihex)."""
    return accepts[(sampler, spp)] and not film_under_box(spec, sampler) and \
        adaptive_fits(spec, sampler, spp)


def adaptive_fits(spec, sampler: str, spp: int) -> bool:
    """An adaptive label (``rd.adaptive_wrapper``) renders only under a filter other than
    the box, at a budget its pilot can use (``adaptive_film.pilot_split``; ``adaptive_stop``:
    something left after the pilot)."""
    from trihex.plugins.adaptive_film import PILOT, pilot_split
    from trihex.plugins.adaptive_stop import first_spp
    from trihex.plugins.registry import PluginError
    wrap = rd.adaptive_wrapper(sampler)
    if wrap is None:
        return True
    if spec.filter == "box":
        return False
    share = float(wrap[1].get("pilot", PILOT))
    try:
        (first_spp if wrap[0] == "adaptive_stop" else pilot_split)(spp, share)
    except PluginError:
        return False
    return True


def film_under_box(spec, sampler: str) -> bool:
    """Film mode on a scene with a box filter (where it falls back to per-pixel sets)."""
    return rd.film_mode(sampler) and spec.filter == "box"


def _reference_plan(specs, samplers, spps, accepts, ref_spp, be, variant, refdir, progress,
                    counts):
    """Per scene (label): (chunk spp, chunks, pilot). An explicit ``ref_spp`` is split into
    max(2, ceil(ref_spp / 1024)) chunks. Otherwise a pilot measures each sampler's variance
    at its largest spp (half the mean squared difference of two renders) and that of a
    1024-spp reference chunk, and takes the fewest chunks (the scene's minimum times a power
    of two) whose predicted noise is below 2 % of the smallest variance / PILOT_MARGIN.
    Returns the plan and the pilot's two reference chunks (reused as chunks 0 and 1)."""
    import mitsuba as mi
    plans, early = {}, {}
    if ref_spp is not None:
        k = max(2, math.ceil(ref_spp / REF_CHUNK))
        c = math.ceil(ref_spp / k)
        level = mi.log_level()
        mi.set_log_level(mi.LogLevel.Error)
        try:
            c = int(mi.load_dict({"type": REFERENCE_SAMPLER, "sample_count": c}).sample_count())
        finally:
            mi.set_log_level(level)
        return {s.label: {"chunk_spp": c, "chunks": k, "pilot": None} for s in specs}, early
    cache_path = refdir / "pilot.json"
    cache = _read_json(cache_path)
    wanted = {}                                # (label, sampler) -> (key, spp, seeds)
    for spec in specs:
        for s in samplers:
            ok = [p for p in spps if in_study(spec, s, p, accepts)]
            if ok:
                top = max(ok)
                wanted[(spec.label, s)] = (scenefile.digest(spec.key, sampler_fingerprint(s),
                                                            top, PILOT_SEED, "pilot-v1"), top,
                                           [PILOT_SEED + SEED_STRIDE * j for j in (0, 1)])
        wanted[(spec.label, "@reference")] = (
            scenefile.digest(spec.key, REFERENCE_SAMPLER, REF_CHUNK, "ref-pilot-v1"),
            REF_CHUNK, [chunk_seed(0), chunk_seed(1)])
    by_label = {s.label: s for s in specs}
    jobs = [(w, j) for w, (key, _, _) in wanted.items() if key not in cache for j in (0, 1)]
    if jobs:
        images: dict = {}
        items = [(_image_task(by_label[w[0]], REFERENCE_SAMPLER if w[1] == "@reference"
                              else w[1], wanted[w][1], wanted[w][2][j], variant),)
                 for w, j in jobs]
        bar = tqdm(total=len(items), desc="pilot", disable=not progress, leave=False)
        for i, (img, _) in be.run(cells.render_image, items):
            counts["pilot renders"] += 1
            w, j = jobs[i]
            images.setdefault(w, {})[j] = img
            if len(images[w]) == 2:
                a, b = images[w][0], images[w][1]
                cache[wanted[w][0]] = float(np.mean((a - b) ** 2) / 2)
                if w[1] == "@reference":
                    early[w[0]] = images.pop(w)
                else:
                    del images[w]
            bar.update(1)
        bar.close()
        refdir.mkdir(parents=True, exist_ok=True)
        _write_json(cache_path, cache)
    for spec in specs:
        var = {s: cache[wanted[(spec.label, s)][0]] for s in samplers
               if (spec.label, s) in wanted}
        v_ref = cache[wanted[(spec.label, "@reference")][0]]
        positive = [v for v in var.values() if v > 0]
        k = spec.min_chunks
        if positive and v_ref > 0:
            need = v_ref * PILOT_MARGIN / (NOISE_TARGET * min(positive))
            while k < need:
                k *= 2
        plans[spec.label] = {"chunk_spp": REF_CHUNK, "chunks": k,
                             "pilot": {"variance": var, "reference_chunk_variance": v_ref}}
    return plans, early


def _references(specs, plans, early, be, variant, refdir, images, out, progress,
                counts) -> dict:
    """Per scene: the cached (or now rendered) reference, its key, spp and measured noise
    (the chunks' per-pixel variance over the chunk count, averaged over the image)."""
    refs, jobs = {}, []
    for spec in specs:
        plan = plans[spec.label]
        c, k = plan["chunk_spp"], plan["chunks"]
        key = scenefile.digest(spec.key, REFERENCE_SAMPLER, c, k, "reference-v1")
        path = refdir / f"{spec.label}_{spec.res_tag}_{REFERENCE_SAMPLER}_{c * k}spp_{key[:10]}.exr"
        meta = _read_json(path.with_suffix(".json"))
        entry = {"key": key, "path": path, "spp": c * k, "chunks": k, "chunk_spp": c,
                 "pilot": plan["pilot"]}
        if path.is_file() and meta.get("key") == key:
            entry.update(image=read_exr(path), noise=meta.get("noise"), cached=True)
        else:
            entry.update(cached=False, sum=None, sq=None, next=0, pending={})
            pre = early.get(spec.label, {}) if c == REF_CHUNK else {}
            entry["pending"].update({j: img for j, img in pre.items() if j < k})
            jobs += [(spec, j) for j in range(k) if j not in entry["pending"]]
        refs[spec.label] = entry

    def absorb(entry):
        while entry["next"] in entry["pending"]:     # in chunk order: the same sums anywhere
            img = entry["pending"].pop(entry["next"])
            entry["sum"] = img if entry["sum"] is None else entry["sum"] + img
            entry["sq"] = img ** 2 if entry["sq"] is None else entry["sq"] + img ** 2
            entry["next"] += 1

    items = [(_image_task(spec, REFERENCE_SAMPLER, refs[spec.label]["chunk_spp"],
                          chunk_seed(j), variant),) for spec, j in jobs]
    bar = tqdm(total=len(items), desc="references", disable=not progress, leave=False)
    for entry in refs.values():
        if not entry["cached"]:
            absorb(entry)
    for i, (img, _) in be.run(cells.render_image, items):
        counts["reference renders"] += 1
        spec, j = jobs[i]
        refs[spec.label]["pending"][j] = img
        absorb(refs[spec.label])
        bar.update(1)
    bar.close()
    for spec in specs:
        entry = refs[spec.label]
        if entry["cached"]:
            continue
        k = entry["chunks"]
        ref = entry["sum"] / k
        var = np.maximum(entry["sq"] - entry["sum"] ** 2 / k, 0) / (k - 1)
        entry["noise"] = float(np.mean(var) / k)
        refdir.mkdir(parents=True, exist_ok=True)
        write_exr(entry["path"], ref)
        entry["image"] = ref.astype(np.float32).astype(np.float64)   # as read back
        _write_json(entry["path"].with_suffix(".json"), {
            "key": entry["key"], "scene": spec.source, "files": spec.files,
            "params": spec.params, "filter": spec.filter, "size": list(spec.size),
            "crop": list(spec.crop), "variant": variant, "sampler": REFERENCE_SAMPLER,
            "chunks": k, "chunk_spp": entry["chunk_spp"], "spp": entry["spp"],
            "noise": entry["noise"], "pilot": entry["pilot"]})
        for name in ("sum", "sq", "pending"):
            entry.pop(name, None)
    for spec in specs:
        if images:
            save_png(out / "images" / f"{spec.label}_reference.png", refs[spec.label]["image"])
    return refs


def _spectrum_spp(spps) -> int:
    return min(spps, key=lambda s: (abs(math.log(s / 16)), s))


def _designated(sampler: str) -> bool:
    return sampler in ("independent", "multijitter") or sampler.startswith("trihex") or \
        rd.adaptive_wrapper(sampler) is not None


def _bias(specs, refs, samplers, renders, be, variant, out, progress, counts,
          spp=16) -> dict:
    """z-scores of the mean of ``renders`` renders against each reference (see
    ``bias_check``) for trihex (keyed by scene), film and pixel mode (keyed 'SCENE|trihex-film',
    'SCENE|trihex-pixel';
    where the filter lets it run), cached in pixel_bias.json."""
    adaptive = any(rd.adaptive_wrapper(s) is not None for s in samplers)
    jobs = [(spec, s) for s in samplers
            if s in ("trihex", rd.FILM_SAMPLER, rd.PIXEL_SAMPLER)
            or rd.adaptive_wrapper(s) is not None or (adaptive and s == REFERENCE_SAMPLER)
            for spec in specs if not film_under_box(spec, s) and adaptive_fits(spec, s, spp)]
    if renders <= 1 or not jobs:
        return {}
    path = out / "pixel_bias.json"
    cache = _read_json(path)
    keys = [scenefile.digest(spec.key, refs[spec.label]["key"], sampler_fingerprint(s), spp,
                             renders, BIAS_SEED, "bias-v3") for spec, s in jobs]
    todo = [j for j, key in enumerate(keys) if key not in cache]
    items = [(_image_task(jobs[j][0], jobs[j][1], spp, bias_seed(k), variant),)
             for j in todo for k in range(renders)]
    imgs: dict = {}
    bar = tqdm(total=len(items), desc="bias", disable=not progress, leave=False)
    for i, (img, _) in be.run(cells.render_image, items):
        imgs[i] = img
        counts["bias renders"] += 1
        bar.update(1)
    bar.close()
    for n, j in enumerate(todo):
        stack = np.stack([imgs[n * renders + k] for k in range(renders)])
        cache[keys[j]] = bias_stats(stack, refs[jobs[j][0].label]["image"], spp)
    if todo:
        _write_json(path, cache)
    return {(spec.label if s == "trihex" else f"{spec.label}|{s}"): cache[key]
            for (spec, s), key in zip(jobs, keys)}


def bias_stats(imgs: np.ndarray, ref: np.ndarray, spp: int) -> dict:
    """z-scores of a stack of renders' mean against a reference (see ``bias_check``)."""
    renders = len(imgs)
    means = imgs.mean(axis=(1, 2, 3))
    z_img = (means.mean() - ref.mean()) / (means.std(ddof=1) / np.sqrt(renders))
    se = imgs.std(axis=0, ddof=1) / np.sqrt(renders)
    ok = se > 0
    zp = np.abs(imgs.mean(axis=0) - ref)[ok] / se[ok]
    # per-pixel squared bias: mean (mean image - ref)^2 over what the renders' own noise
    # gives it (1 when unbiased; a bias b adds b^2 / se^2)
    sq = float(np.mean((imgs.mean(axis=0) - ref) ** 2) / np.mean(se ** 2)) if ok.any() \
        else 1.0
    return {"renders": renders, "spp": spp, "z_image": float(z_img),
            "frac_pixels_3sigma": float(np.mean(zp > 3)), "sq_bias_ratio": sq,
            "mean": float(means.mean()), "reference_mean": float(ref.mean()),
            **oracle_stats(imgs, ref)}


def oracle_stats(imgs: np.ndarray, ref: np.ndarray) -> dict:
    """What an allocation that knew every pixel's variance could gain over these renders'
    uniform one (``allocation.oracle_gain``), for relMSE and MSE: in-sample, from the
    per-pixel variance over the stack (optimistic where rare bright paths make the
    variance's estimate itself noisy: it then knows where the outliers fell), and held
    out, allocating from one half's variance (smoothed by ``HELDOUT_SIGMA`` pixels) and
    scoring on the other's, both ways."""
    from trihex.plugins.allocation import REL_EPS, oracle_gain
    var = imgs.var(axis=0, ddof=1)
    w = 1.0 / (ref * ref + REL_EPS)
    out = {"oracle_relmse": oracle_gain((var * w).mean(axis=-1)),
           "oracle_mse": oracle_gain(var.mean(axis=-1))}
    if len(imgs) >= 4:
        half = len(imgs) // 2
        a, b = imgs[:half].var(axis=0, ddof=1), imgs[half:].var(axis=0, ddof=1)
        out["oracle_heldout_relmse"] = heldout_gain((a * w).mean(-1), (b * w).mean(-1))
        out["oracle_heldout_mse"] = heldout_gain(a.mean(-1), b.mean(-1))
    return out


#: Smoothing (pixels) of the held-out oracle's variance estimate.
HELDOUT_SIGMA = 2.0


def heldout_gain(v_a: np.ndarray, v_b: np.ndarray, sigma: float = HELDOUT_SIGMA) -> float:
    """The error (relative to uniform sampling) of the allocation lambda ∝ sqrt(smoothed
    v_a) scored on v_b, averaged with the same the other way round (1: no gain)."""
    from trihex.plugins.allocation import smooth

    def one(v, u):
        lam = np.sqrt(np.maximum(smooth(v, sigma), 0.0))
        lam = np.maximum(lam, 1e-6 * max(lam.max(), 1e-300))
        lam /= lam.mean()
        return float(np.mean(u / lam) / np.mean(u)) if u.mean() > 0 else 1.0
    return 0.5 * (one(v_a, v_b) + one(v_b, v_a))


def run_study(out: Path, specs, samplers=SAMPLERS, spps=(1, 4, 16, 64, 256), seeds: int = 4,
              ref_spp: int | None = None, bias_renders: int = 16, images: bool = False,
              progress: bool = True, workers: int | None = None, scheduler: str | None = None,
              target_mse: float | None = None, variant: str = rd.DEFAULT_VARIANT,
              report: bool = False) -> Study:
    """Render every cell not yet in the ledger, then write the CSV, summary and charts
    (``report``: and ``report.html``, which needs the images: ``images`` is implied).

    Phases (each on the backend, results in any order): the reference pilot (auto
    ``ref_spp``), the references, the cells (each appended to the ledger as it finishes),
    the bias renders. Finished cells, references, pilots and bias checks are found by their
    keys and not rendered again.
    """
    import drjit as dr
    rd.use_variant(variant)
    images = images or report
    spps = [int(s) for s in spps]
    accepts = sampler_counts(samplers, spps)
    prints = {s: sampler_fingerprint(s) for s in samplers}
    refdir = out / "reference"
    ledger = cells.Ledger(out / "pixel_cells.jsonl")
    sspp = _spectrum_spp(spps)
    counts = {"rendered": 0, "done": 0, "skipped": 0, "pilot renders": 0,
              "reference renders": 0, "bias renders": 0, "image renders": 0}
    try:
        with parallel.backend(workers, scheduler) as be:
            threads = be.threads or dr.thread_count()
            plans, early = _reference_plan(specs, samplers, spps, accepts, ref_spp, be,
                                           variant, refdir, progress, counts)
            refs = _references(specs, plans, early, be, variant, refdir, images, out,
                               progress, counts)
            todo, extra = [], []
            for spec in specs:
                ref = refs[spec.label]
                for s in samplers:
                    for spp in spps:
                        for k in range(seeds):
                            if not in_study(spec, s, spp, accepts):
                                counts["skipped"] += 1
                                continue
                            key = scenefile.digest(spec.key, ref["key"], prints[s], spp, k,
                                                   "cell-v2")
                            mark = k == 0 and spp == sspp and _designated(s)
                            png = out / "images" / f"{spec.label}_{s}_{spp}spp.png"
                            if key in ledger.records:
                                counts["done"] += 1
                                if images and mark and not png.with_suffix(".exr").is_file():
                                    extra.append((spec, s, spp, png))
                                continue
                            todo.append((key, spec, s, spp, k, images and mark, png))
            shared = {spec.label: be.share(refs[spec.label]["image"]) for spec in specs
                      if any(t[1] is spec for t in todo)}
            items = [({"spec": spec, "sampler": s, "spp": spp, "k": k, "variant": variant,
                       "spectrum": spp == sspp and k == 0 and _designated(s), "image": im},
                      shared[spec.label]) for _, spec, s, spp, k, im, _ in todo]
            bar = tqdm(total=len(items), desc="pixel study", disable=not progress,
                       unit="cell", smoothing=0.1)
            for i, res in be.run(cells.render_cell, items):
                key, spec, s, spp, k, _, png = todo[i]
                rec = {"key": key, "scene": spec.label, "sampler": s, "spp": spp, "seed": k,
                       "filter": spec.filter, "res": spec.res_tag,
                       "ref_spp": refs[spec.label]["spp"], **{
                           n: res[n] for n in ("skip", "mse", "relmse", "seconds", "spectrum")
                           if n in res}}
                ledger.append(rec)
                counts["rendered"] += 1
                if res.get("image") is not None:
                    save_png(png, res["image"])
                    write_exr(png.with_suffix(".exr"), res["image"])
                if res.get("samples") is not None:
                    save_samples_png(png.with_name(png.stem + "_samples.png"), res["samples"])
                bar.update(1)
            bar.close()
            if extra:
                items = [(_image_task(spec, s, spp, cells.cell_seed(0), variant),)
                         for spec, s, spp, _ in extra]
                for i, (img, _) in be.run(cells.render_image, items):
                    save_png(extra[i][3], img)
                    write_exr(extra[i][3].with_suffix(".exr"), img)
                    counts["image renders"] += 1
            bias = _bias(specs, refs, samplers, bias_renders, be, variant, out, progress,
                         counts)
            backend_name = be.description
    finally:
        ledger.close()
    rows, spectra = [], {}
    for spec in specs:
        ref = refs[spec.label]
        for s in samplers:
            for spp in spps:
                if not in_study(spec, s, spp, accepts):
                    continue
                for k in range(seeds):
                    rec = ledger.records[scenefile.digest(spec.key, ref["key"], prints[s],
                                                          spp, k, "cell-v2")]
                    if rec.get("skip"):
                        continue
                    rows.append({"scene": spec.label, "sampler": s, "spp": spp, "seed": k,
                                 "mse": rec["mse"], "relmse": rec.get("relmse", math.nan),
                                 "seconds": rec["seconds"],
                                 "filter": spec.filter, "res": spec.res_tag,
                                 "ref_spp": ref["spp"]})
                    if rec.get("spectrum"):
                        f, p = rec["spectrum"]
                        spectra[(spec.label, s)] = (np.array(f), np.array(
                            [np.nan if v is None else v for v in p], dtype=float))
    labels = [s.label for s in specs]
    summ = summarize(rows)
    references, verdicts = {}, {}
    for spec in specs:
        ref = refs[spec.label]
        mses = [r["mse"] for r in rows if r["scene"] == spec.label]
        smallest = min(mses) if mses else None
        references[spec.label] = {
            "sampler": REFERENCE_SAMPLER, "spp": ref["spp"], "noise": ref["noise"],
            "smallest_mse": smallest, "path": str(ref["path"]),
            "noise_ratio": (ref["noise"] / smallest if smallest and ref["noise"] is not None
                            else None), "auto": ref_spp is None}
        verdicts[spec.label] = verdict(summ, spec.label, target_mse)
    save_csv(out / "pixel.csv", CSV_COLUMNS,
             [[r["scene"], r["sampler"], r["spp"], r["seed"], f"{r['mse']:.6e}",
               f"{r['relmse']:.6e}", f"{r['seconds']:.4f}", r["filter"], r["res"],
               r["ref_spp"]] for r in rows])
    summary = {"mean": summ, "bias": bias, "references": references,
               "verdicts": {k: v["text"] for k, v in verdicts.items()}, "cells": counts,
               "backend": backend_name, "threads": threads}
    write_atomic(out / "pixel_summary.json", json.dumps(summary, indent=1).encode())
    charts(out, rows, spectra, labels, time_label=f"seconds ({variant}, {backend_name}, "
           f"{threads} threads per render)", spectrum_spp=sspp)
    if report:
        _report(out, specs, samplers, rows, refs, sspp, summary)
    return Study(rows=rows, bias=bias, references=references, verdicts=verdicts,
                 cells=counts, backend=backend_name)


CSV_COLUMNS = ["scene", "sampler", "spp", "seed", "mse", "relmse", "seconds", "filter", "res",
               "ref_spp"]


def _report(out: Path, specs, samplers, rows, refs, spp: int, summary: dict) -> None:
    """report.html: the table, the charts, and per scene the seed-0 images at ``spp``."""
    from trihex.studies.report import Shown, write_report
    scenes = {}
    for spec in specs:
        shown = Shown(reference=refs[spec.label]["image"], spp=spp,
                      about=f"{spec.filter} filter, {spec.res_tag}")
        for s in samplers:
            exr = out / "images" / f"{spec.label}_{s}_{spp}spp.exr"
            if exr.is_file():
                shown.images[s] = read_exr(exr)
            where = exr.with_name(exr.stem + "_samples.png")
            if where.is_file():
                shown.samples[s] = where
        scenes[spec.label] = shown
    notes = list(summary["verdicts"].values()) + [
        f"reference {k}: {v['sampler']} {v['spp']} spp, noise {v['noise']:.3g}"
        for k, v in summary["references"].items() if v.get("noise") is not None]
    charts = ["pixel_study.png"] + (["pixel_study_relmse.png"]
                                    if (out / "pixel_study_relmse.png").is_file() else [])
    write_report(out, "trihex pixel study", rows, charts, scenes, notes)


def time_to_mse(points: list[tuple[float, float]], target: float) -> float | None:
    """Seconds at which (seconds, MSE) points in spp order first reach ``target``: log-log
    interpolation between the measured points around it (the first point's time if it is
    already below); None if never reached."""
    for i, (t, m) in enumerate(points):
        if m <= target:
            if i == 0:
                return t
            t0, m0 = points[i - 1]
            if m0 <= m or t0 <= 0 or t <= 0:
                return t
            frac = (math.log(m0) - math.log(target)) / (math.log(m0) - math.log(m))
            return math.exp(math.log(t0) + frac * (math.log(t) - math.log(t0)))
    return None


def verdict(summ: dict, scene: str, target: float | None = None) -> dict:
    """Which sampler reaches MSE ``target`` (default: the largest of the samplers' smallest
    mean MSEs, a level every sampler reaches) in the least render time."""
    curves: dict = {}
    for key, v in summ.items():
        sc, s, spp = key.split("|")
        if sc == scene:
            curves.setdefault(s, []).append((int(spp), v["seconds"], v["mse"]))
    if not curves:
        return {"text": f"{scene}: no cells", "target": target, "times": {}, "best": None}
    pts = {s: [(t, m) for _, t, m in sorted(c)] for s, c in curves.items()}
    if target is None:
        target = max(min(m for _, m in p) for p in pts.values())
    times = {s: time_to_mse(p, target) for s, p in pts.items()}
    reached = {s: t for s, t in times.items() if t is not None}
    if not reached:
        return {"text": f"{scene}: no sampler reaches MSE {target:.3g}", "target": target,
                "times": times, "best": None}
    best = min(reached, key=reached.get)
    rest = sorted((s for s in times if s != best),
                  key=lambda s: (times[s] is None, times[s] or 0))
    others = ", ".join(f"{s} {times[s]:.3g} s (x{times[s] / reached[best]:.2f})"
                       if times[s] is not None else f"{s} does not reach it" for s in rest)
    text = (f"{scene}: {best} reaches MSE {target:.3g} fastest, {reached[best]:.3g} s per "
            f"render" + (f"; {others}" if others else ""))
    return {"text": text, "target": target, "times": times, "best": best}


def pixel_study(out: Path, scenes=tuple(rd.SCENES), spps=(1, 4, 16, 64, 256), seeds: int = 4,
                res: int = 128, samplers=SAMPLERS, bias_renders: int = 16, images: bool = False,
                progress: bool = True, **kwargs) -> tuple[list[dict], dict]:
    """The study of project scenes at res x res (as before); returns the rows and the bias
    checks. ``kwargs`` go to ``run_study`` (ref_spp, workers, scheduler, target_mse)."""
    specs = scene_specs(names=scenes, res=(res, None))
    st = run_study(out, specs, samplers=samplers, spps=spps, seeds=seeds,
                   bias_renders=bias_renders, images=images, progress=progress, **kwargs)
    return st.rows, st.bias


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
        imgs.append(rd.render(scene, spp, seed=bias_seed(k))[0])
    return bias_stats(np.stack(imgs), ref, spp)


def save_png(path: Path, img: np.ndarray) -> None:
    """sRGB 8-bit PNG of a linear image (clipped at 1), written atomically."""
    from trihex.studies.renderjob import srgb_preview
    from trihex.studies.report import write_png
    path.parent.mkdir(parents=True, exist_ok=True)
    write_png(path, srgb_preview(img))


def summarize(rows: list[dict]) -> dict:
    """Mean MSE, relMSE and seconds per (scene, sampler, spp)."""
    out: dict = {}
    for r in rows:
        key = f"{r['scene']}|{r['sampler']}|{r['spp']}"
        out.setdefault(key, []).append((r["mse"], r.get("relmse", math.nan), r["seconds"]))
    return {k: {"mse": float(np.mean([m for m, _, _ in v])),
                "relmse": float(np.mean([e for _, e, _ in v])),
                "seconds": float(np.mean([s for _, _, s in v])), "n": len(v)}
            for k, v in out.items()}


def save_samples_png(path: Path, counts: np.ndarray) -> None:
    """Where an adaptive integrator put its samples: samples per pixel, a colour map with
    its scale (atomically written)."""
    from trihex.studies.figures import save_figure
    h, w = counts.shape
    fig, ax = plt.subplots(figsize=(4.0 * w / max(w, h) + 1.0, 4.0 * h / max(w, h)))
    im = ax.imshow(counts, cmap="magma", interpolation="nearest")
    ax.set_axis_off()
    ax.set_title(f"samples per pixel (mean {counts.mean():.1f})", fontsize=9)
    fig.colorbar(im, ax=ax, fraction=0.046, pad=0.04)
    fig.tight_layout()
    save_figure(fig, path)
    plt.close(fig)


def charts(out: Path, rows: list[dict], spectra: dict, scenes,
           time_label: str = "seconds (llvm_ad_rgb, 2 threads)", spectrum_spp: int = 16) -> None:
    """pixel_study.png (MSE vs spp, vs time, error spectra) and, with relMSE in the rows,
    pixel_study_relmse.png (relMSE vs spp and vs time)."""
    _charts(out / "pixel_study.png", rows, spectra, scenes, time_label, spectrum_spp, "mse")
    if any(np.isfinite(r.get("relmse", math.nan)) for r in rows):
        _charts(out / "pixel_study_relmse.png", rows, {}, scenes, time_label, spectrum_spp,
                "relmse")


def _charts(path: Path, rows, spectra, scenes, time_label, spectrum_spp, metric) -> None:
    from trihex.studies.figures import save_figure
    name = {"mse": "MSE", "relmse": "relMSE"}[metric]
    nrows = 3 if metric == "mse" else 2
    summ = summarize(rows)
    labels = sorted({r["sampler"] for r in rows}, key=lambda s: (list(COLORS).index(s)
                    if s in COLORS else 99, s))
    extra = iter(("tab:orange", "tab:brown", "tab:pink", "tab:cyan", "k"))
    color = {lab: COLORS.get(lab) or next(extra, "k") for lab in labels}
    fig, axes = plt.subplots(nrows, len(scenes), figsize=(4.2 * len(scenes), 3.7 * nrows),
                             squeeze=False)
    for j, scene_name in enumerate(scenes):
        ax_spp, ax_t = axes[0, j], axes[1, j]
        ax_s = axes[2, j] if nrows == 3 else None
        for lab in labels:
            pts = sorted((int(k.split("|")[2]), v) for k, v in summ.items()
                         if k.startswith(f"{scene_name}|{lab}|"))
            if not pts:
                continue
            spp = [p for p, _ in pts]
            mse = [v[metric] for _, v in pts]
            sec = [v["seconds"] for _, v in pts]
            style = dict(color=color[lab], marker="o", ms=3,
                         lw=2 if lab.startswith("trihex") else 1)
            ax_spp.loglog(spp, mse, label=lab, **style)
            ax_t.loglog(sec, mse, label=lab, **style)
        ax_spp.set_title(f"{scene_name}: {name} vs spp")
        ax_spp.set_xlabel("samples per pixel")
        ax_t.set_title(f"{name} vs render time")
        ax_t.set_xlabel(time_label, fontsize=8)
        for ax in (ax_spp, ax_t):
            ax.set_ylabel(name)
            ax.grid(True, which="both", alpha=0.3)
            ax.xaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
        if ax_s is not None:
            for lab in labels:
                if (scene_name, lab) in spectra:
                    f, p = spectra[(scene_name, lab)]
                    ax_s.semilogy(f, p, color=color[lab], label=lab)
            ax_s.set_title(f"error image spectrum, {spectrum_spp} spp")
            ax_s.set_xlabel("frequency (cycles / pixel)")
            ax_s.grid(True, alpha=0.3)
    handles = [matplotlib.lines.Line2D([], [], color=color[lab], marker="o", ms=3,
                                       lw=2 if lab.startswith("trihex") else 1, label=lab)
               for lab in labels]
    fig.legend(handles=handles, loc="upper center", ncol=len(labels), fontsize=9,
               frameon=False)
    fig.tight_layout(rect=(0, 0, 1, 0.97))
    save_figure(fig, path)
    plt.close(fig)
