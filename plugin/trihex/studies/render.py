"""Mitsuba helpers of the studies: variant set-up, scene loading, timed renders."""
from __future__ import annotations

import os
import time
import numpy as np

from trihex.errors import TrihexError
from trihex.llvm import find_libllvm
from trihex.resources import scenes_dir

#: Comparison scenes shipped in ``scenes/`` (name -> what it isolates).
SCENES = {
    "aa_checker": "anti-aliasing only (pixel 2D sample; emitting checkerboard)",
    "direct_area": "direct lighting (pixel + light + BSDF samples; area light)",
    "env_diffuse": "environment lighting (pixel + envmap warp sample)",
    "path_box": "path tracing, max_depth 6 (many dimensions)",
    "sky_object": "concentrated noise: a small object under an HDR sky (path)",
    "caustic_glass": "concentrated noise: a caustic under a glass ball (path)",
}
#: Mitsuba's own samplers, in the studies' order.
BUILTIN_SAMPLERS = ("independent", "stratified", "multijitter", "orthogonal", "ldsampler")
DEFAULT_VARIANT = "llvm_ad_rgb"


class RenderError(TrihexError):
    """A user-facing rendering set-up error (one line)."""


def use_variant(variant: str = DEFAULT_VARIANT):
    """Activate a Mitsuba variant and register the trihex plugins; returns ``mi``."""
    try:
        import mitsuba as mi
    except ImportError as exc:
        raise RenderError(f"mitsuba is not installed ({exc}); run 'make setup'") from None
    if variant.startswith("llvm") and not os.environ.get("DRJIT_LIBLLVM_PATH"):
        lib = find_libllvm()
        if lib is None:
            raise RenderError(f"variant {variant} needs LLVM >= 19 (LLVM 14/15 abort): "
                              "apt-get install -y libllvm19 and set DRJIT_LIBLLVM_PATH to its "
                              "libLLVM.so (or use 'make')")
        os.environ["DRJIT_LIBLLVM_PATH"] = lib
    try:
        mi.set_variant(variant)
    except (ImportError, AttributeError, ValueError) as exc:
        raise RenderError(f"Mitsuba variant '{variant}' is unavailable; "
                          f"valid: {', '.join(mi.variants())}") from None
    from trihex.plugins import adaptive_film, adaptive_stop, envmap, sampler
    for plugin in (sampler, envmap, adaptive_film, adaptive_stop):
        plugin.register()
    return mi


#: Method (b) of the envmap study: the trihex sampler handing slots to ``trihex_envmap``.
ADAPTIVE_LIGHT = "trihex_envmap"
#: Study label of the trihex sampler in film mode (``mode="film"``); 'trihex-film:TABLE' too.
FILM_SAMPLER = "trihex-film"
#: Study label of the trihex sampler in per-pixel mode (``mode="pixel"``).
PIXEL_SAMPLER = "trihex-pixel"
#: Study labels of the adaptive film samplers: the scene's integrator wrapped in
#: ``trihex_adaptive`` (trihex sampler) or in ``adaptive_stop`` (multijitter), the
#: '+NAME=VALUE' properties going to the wrapper.
ADAPTIVE_SAMPLERS = {"trihex-adaptive": ("trihex_adaptive", "trihex"),
                     "adaptive-stop": ("adaptive_stop", "multijitter")}


def adaptive_wrapper(label: str) -> tuple[str, dict] | None:
    """(wrapper integrator type, its properties) of an adaptive study label, else None."""
    head, *opts = label.split("+")
    kind = head.partition(":")[0]
    if kind not in ADAPTIVE_SAMPLERS:
        return None
    return ADAPTIVE_SAMPLERS[kind][0], dict(o.partition("=")[::2] for o in opts)


def sampler_parts(label: str) -> tuple[str, str, dict]:
    """(Mitsuba sampler type, table or '', extra string properties) of a study sampler
    label: a built-in name, or 'trihex[:TABLE]', 'trihex-film[:TABLE]' (``mode`` 'film'),
    'trihex-pixel[:TABLE]' (``mode`` 'pixel'), each with optional '+NAME=VALUE' properties
    (e.g. 'trihex-film+dims=trihex'); 'trihex-adaptive' and 'adaptive-stop' name the
    sampler under their wrapper integrator (``adaptive_wrapper``)."""
    head, *opts = label.split("+")
    kind, _, table = head.partition(":")
    if kind in ADAPTIVE_SAMPLERS:          # the '+' properties are the wrapper's
        return ADAPTIVE_SAMPLERS[kind][1], table, {}
    props = dict(o.partition("=")[::2] for o in opts)
    mode = {FILM_SAMPLER: "film", PIXEL_SAMPLER: "pixel"}.get(kind)
    if mode is not None:
        return "trihex", table, {"mode": mode, **props}
    return kind, table, props


def film_mode(label: str) -> bool:
    """Whether a study sampler label is the trihex sampler in film mode."""
    return sampler_parts(label)[2].get("mode") == "film"


def load_scene(name: str, sampler: str, spp: int, res: int, light_seed: int = 0, **params):
    """Load ``scenes/NAME.xml`` with the sampler type, spp and resolution substituted.

    ``sampler`` 'trihex:TABLE' is the trihex sampler reading offset table TABLE (e.g.
    'trihex:step'); its ``table`` property is added to the scene's sampler element;
    'trihex-film[:TABLE]' adds ``mode`` 'film' too (see ``sampler_parts``).
    ``sampler`` 'trihex_envmap' (environment scenes with the ``direct`` integrator) swaps
    the scene's ``envmap`` for ``trihex_envmap`` with sample_count = spp x emitter_samples
    and gives the trihex sampler the matching ``emitter_slots`` (2D dimensions 1..K);
    ``light_seed`` seeds its light pool.
    """
    import mitsuba as mi
    path = scenes_dir() / f"{name}.xml"
    if not path.is_file():
        raise RenderError(f"unknown scene '{name}' (no {path}); valid: {', '.join(SCENES)}")
    kind, table, props = sampler_parts(sampler)
    adaptive = kind == ADAPTIVE_LIGHT
    values = dict(sampler="trihex" if adaptive else kind, spp=spp, res=res,
                  **{k: str(v) for k, v in params.items()})
    if not table and not adaptive and not props:
        return mi.load_file(str(path), **values)
    if table and kind not in ("trihex", ADAPTIVE_LIGHT):
        raise RenderError(f"sampler '{sampler}': only trihex takes a table (trihex:TABLE)")
    xml = path.read_text()
    count = '<integer name="sample_count" value="$spp"/>'
    if count not in xml:
        raise RenderError(f"scene {path} has no '{count}' sampler line to attach a table to")
    extra = f'<string name="table" value="{table}"/>' if table else ""
    extra += "".join(f'<string name="{k}" value="{v}"/>' for k, v in props.items())
    if adaptive:
        emitter = '<emitter type="envmap">'
        if emitter not in xml or 'type="direct"' not in xml:
            raise RenderError(f"sampler '{ADAPTIVE_LIGHT}' needs a scene with the direct "
                              f"integrator and an envmap emitter ({path} has not)")
        k = int(params.get("emitter_samples", 1))
        extra += ('<string name="emitter_slots" value="'
                  + ",".join(str(d) for d in range(1, k + 1)) + '"/>')
        xml = xml.replace(emitter, f'<emitter type="{ADAPTIVE_LIGHT}"><integer '
                          f'name="sample_count" value="{spp * k}"/><integer name="seed" '
                          f'value="{int(light_seed)}"/>'
                          + (f'<string name="table" value="{table}"/>' if table else ""))
    xml = xml.replace(count, count + extra)
    resolver = mi.file_resolver()
    if str(path.parent) not in [str(p) for p in resolver]:
        resolver.prepend(str(path.parent))
    return mi.load_string(xml, **values)


def render(scene, spp: int, seed: int) -> tuple[np.ndarray, float]:
    """(image (H, W, 3) float64, wall seconds) of one evaluated render."""
    import drjit as dr
    import mitsuba as mi
    t = time.perf_counter()
    img = mi.render(scene, spp=spp, seed=seed)
    dr.eval(img)
    dr.sync_thread()
    seconds = time.perf_counter() - t
    return np.array(img, dtype=np.float64)[..., :3], seconds


def actual_spp(scene) -> int:
    """Samples per pixel the scene's sampler really uses (after its rounding)."""
    return int(scene.sensors()[0].sampler().sample_count())
