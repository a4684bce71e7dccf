"""One render of a Mitsuba scene file with the trihex sampler: what ``trihex render`` runs.

The scene is the user's, unchanged but for its sensor's sampler: ``trihex`` (or another
Mitsuba sampler, or the file's own with ``sampler = 'keep'``). The render runs in passes
(independent renders of equal spp, averaged) so that a progress bar can follow it and a
large film does not hold every sample at once; the EXR keeps every channel of the film
(AOVs included) and an sRGB PNG preview of its first three channels is written beside it,
both atomically.

================  ==================================================================
``spp``           samples per pixel in all (None: the file's ``sample_count``)
``sampler``       ``trihex``, ``keep`` or a Mitsuba sampler name
``props``         the trihex sampler's string properties (``mode``, ``dims``)
``params``        values of the scene's ``$name`` parameters (``mitsuba -D``)
``passes``        number of passes (None: by the lane budget ``PASS_LANES``)
================  ==================================================================
"""
from __future__ import annotations

import copy
import re
import resource
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from trihex.errors import TrihexError
from trihex.fileio import write_with
from trihex.studies.render import BUILTIN_SAMPLERS, RenderError
from trihex.studies.scenefile import (_absolute_paths, _film, _parse, _resolver, _set_int,
                                      wrap_integrator, choose_sensor, mitsuba_message)

#: Samplers ``trihex render`` takes: trihex, the scene's own, or Mitsuba's.
SAMPLERS = ("trihex", "keep") + BUILTIN_SAMPLERS
#: Lanes (pixels x samples) of one pass when the pass count is automatic: 2^27, 1080p at 64
#: spp (film mode holds 2 bytes a lane; Mitsuba's splat is cheaper per lane with more
#: samples per pixel and pass: 1080p, 4 passes of 4 spp 1.3 s each against 2.6 s for 16 spp).
PASS_LANES = 1 << 27
MAX_SPP = 1 << 20
MAX_PIXELS = 1 << 27                   # 16k x 8k


@dataclass
class Job:
    """A loaded scene ready to render: the scene, its film size, spp and sampler."""
    scene: object
    source: str
    size: tuple[int, int]
    spp: int
    passes: int

    @property
    def spp_per_pass(self) -> int:
        return self.spp // self.passes

    @property
    def sampler(self) -> str:
        """'trihex (mode auto (film))', 'multijitter': the sensor's sampler (after a render:
        the mode it used)."""
        return sampler_name(self.scene.sensors()[0].sampler())


def parse_defines(items: list[str]) -> dict[str, str]:
    """``-D name=value`` items as a dict (one-line errors)."""
    out = {}
    for item in items:
        name, sep, value = item.partition("=")
        if not sep or not name.strip() or not name.strip().isidentifier():
            raise RenderError(f"-D expects name=value, got '{item}'")
        out[name.strip()] = value
    return out


def _spp_of(sampler: ET.Element | None) -> ET.Element | None:
    return None if sampler is None else next(
        (c for c in sampler if c.get("name") == "sample_count"), None)


def set_sampler(sensor: ET.Element, kind: str, spp: int | None, props: dict | None = None
                ) -> None:
    """Give ``sensor`` the sampler ``kind`` (``keep``: its own) with ``spp`` samples per pixel
    (None: the file's ``sample_count``, which may be a ``$`` parameter) and the string
    properties ``props``. The old sampler's other properties stay when its type is kept."""
    props = props or {}
    old = next((c for c in sensor if c.tag == "sampler"), None)
    if kind == "keep":
        if old is None:
            old = ET.SubElement(sensor, "sampler", type="independent")   # Mitsuba's default
        if spp is not None:
            _set_int(old, "sample_count", spp)
        return
    new = ET.Element("sampler", type=kind)
    new.tail = old.tail if old is not None else "\n"
    count = _spp_of(old)
    if spp is not None or count is None:
        ET.SubElement(new, "integer", name="sample_count", value=str(spp or 4))
    else:
        new.append(copy.deepcopy(count))
    if old is not None and old.get("type") == kind:
        new.extend(copy.deepcopy(c) for c in old
                   if c.get("name") not in ("sample_count", *props))
    for name, value in props.items():
        ET.SubElement(new, "string", name=name, value=value)
    index = list(sensor).index(old) if old is not None else 0
    if old is not None:
        sensor.remove(old)
    sensor.insert(index, new)


def load_job(path: Path, *, spp: int | None, sampler: str, props: dict | None = None,
             params: dict | None = None, sensor: str | None = None,
             res: tuple[int, int] | None = None, passes: int | None = None,
             adaptive: bool = False) -> Job:
    """Parse, edit and load the scene (every error one line); a :class:`Job`. ``adaptive``:
    the scene's integrator inside ``trihex_adaptive``, in passes of at most its
    ``MAX_SAMPLES`` samples (each pass its own pilot and adaptive set) unless ``passes``."""
    import mitsuba as mi
    if adaptive and sampler != "trihex":
        raise RenderError(f"--adaptive places the samples with the trihex sampler; it needs "
                          f"--sampler trihex (got '{sampler}')")
    if sampler not in SAMPLERS:
        raise RenderError(f"unknown sampler '{sampler}'; valid: {', '.join(SAMPLERS)}")
    if props and sampler != "trihex":
        raise RenderError(f"--{next(iter(props))} sets a trihex sampler property; it needs "
                          f"--sampler trihex (got '{sampler}')")
    if spp is not None and not 1 <= spp <= MAX_SPP:
        raise RenderError(f"--spp must be in [1, {MAX_SPP}], got {spp}")
    root = _parse(path)
    text = path.read_text(errors="replace")
    params = dict(params or {})
    unknown = [k for k in params if not _uses(text, k)]
    if unknown:
        raise RenderError(f"-D {unknown[0]}: scene {path} has no ${unknown[0]} parameter")
    chosen = choose_sensor(root, path, sensor)
    set_sampler(chosen, sampler, spp, props)
    if res is not None:
        film = _film(chosen, path, True)
        _set_int(film, "width", res[0])
        _set_int(film, "height", res[1])
    if adaptive:
        wrap_integrator(root, "trihex_adaptive", {})
    _absolute_paths(root, path.parent)
    xml = ET.tostring(root, encoding="unicode")
    used = {k: v for k, v in params.items() if _uses(xml, k)}   # the replaced sampler's go
    _resolver(str(path.parent))
    try:
        scene = mi.load_string(xml, **used)
    except Exception as exc:                 # noqa: BLE001 - Mitsuba raises several types
        raise RenderError(f"scene {path} does not load: {mitsuba_message(exc, str(path))}") \
            from None
    sensors = scene.sensors()
    if not sensors:
        raise RenderError(f"scene {path} has no sensor")
    size = tuple(int(v) for v in sensors[0].film().crop_size())
    if size[0] * size[1] > MAX_PIXELS:
        raise RenderError(f"film {size[0]}x{size[1]} is over {MAX_PIXELS} pixels; "
                          "give a smaller --res")
    n = int(sensors[0].sampler().sample_count())
    if passes is None:
        lanes = PASS_LANES
        if adaptive:                          # each pass its own pilot and adaptive set
            from trihex.plugins.adaptive_film import MAX_SAMPLES
            lanes = MAX_SAMPLES
        passes = plan_passes(size[0] * size[1], n, lanes)
    elif n % passes:
        raise RenderError(f"--passes {passes} does not divide the {n} samples per pixel")
    if adaptive:
        from trihex.plugins.adaptive_film import check_budget
        film = sensors[0].film()
        if film.rfilter().is_box_filter():
            raise RenderError(f"--adaptive needs a reconstruction filter other than the box "
                              f"(scene {path} uses box): set <rfilter type=\"gaussian\"/>")
        try:
            check_budget(size[0], size[1], n // passes, scene.integrator().pilot)
        except Exception as exc:                # noqa: BLE001 - a PluginError, one line
            raise RenderError(str(exc)) from None
    return Job(scene, str(path), size, n, passes)


def sampler_name(sampler) -> str:
    """'trihex (mode film)', 'multijitter': the sampler's plugin name (and the trihex
    sampler's mode, and its dims unless the default)."""
    text = str(sampler)
    m = re.match(r"(\w+?)Sampler", text)
    name = m.group(1).lower() if m else text.split("[")[0]
    name = {"lowdiscrepancy": "ldsampler"}.get(name, name)
    mode = re.search(r"mode='([^']*)'", text)
    dims = re.search(r"dims='([^']*)'", text)
    extra = (f"mode {mode.group(1)}" if mode else "") + \
        (f", dims {dims.group(1)}" if dims and dims.group(1) != "cmj" else "")
    return name + (f" ({extra})" if extra else "")


def _uses(text: str, name: str) -> bool:
    """Whether scene text uses the parameter ``$name`` (not a longer name starting so)."""
    return re.search(r"\$" + re.escape(name) + r"(?![A-Za-z0-9_])", text) is not None


def plan_passes(pixels: int, spp: int, lanes: int = PASS_LANES) -> int:
    """The fewest equal passes (a divisor of spp) of at most ``lanes`` lanes each."""
    for k in range(1, spp + 1):
        if spp % k == 0 and pixels * (spp // k) <= lanes:
            return k
    return spp


def pass_seed(seed: int, index: int) -> int:
    """The render seed of pass ``index``: ``seed`` itself for the first (one pass is
    ``mi.render(seed=seed)``), then a hash of (seed, index), 32 bits."""
    if index == 0:
        return int(seed) & 0xFFFFFFFF
    return ((int(seed) * 0x9E3779B1 + index * 0x85EBCA77) ^ 0x5BD1E995) & 0xFFFFFFFF


def render_job(job: Job, seed: int = 0, progress: bool = True) -> tuple[np.ndarray, list[str]]:
    """(the mean image of the job's passes, (H, W, C) float32, but the sample density
    summed; the film's channel names)."""
    import drjit as dr
    import mitsuba as mi
    from tqdm import tqdm
    acc = None
    bar = tqdm(total=job.passes, unit="pass", desc="render", leave=False,
               disable=True if not progress else None)      # None: off when not a terminal
    film = job.scene.sensors()[0].film()
    names: list[str] = []
    with bar:
        for p in range(job.passes):
            try:
                img = mi.render(job.scene, spp=job.spp_per_pass, seed=pass_seed(seed, p))
                dr.eval(img)
            except RuntimeError as exc:        # a plugin's own error, wrapped by Mitsuba
                cause = exc.__cause__ or exc.__context__
                if isinstance(cause, TrihexError):
                    raise RenderError(str(cause)) from None
                raise
            if not names:                      # the film's channels, from its bitmap once
                bmp = film.bitmap()
                names = [bmp.struct_()[i].name for i in range(bmp.channel_count())]
            if img.shape[-1] == len(names):    # the tensor holds every channel
                a = np.asarray(img, dtype=np.float64)
            else:                              # the aov integrator's: only the bitmap has all
                bmp = film.bitmap()
                a = np.array(bmp, dtype=np.float64).reshape(bmp.height(), bmp.width(), -1)
            acc = a if acc is None else acc + a
            bar.update(1)
    out = acc / job.passes
    # trihex_adaptive's sample_density counts samples: the passes' densities add up
    from trihex.plugins.adaptive_film import DENSITY_AOV
    out[..., [i for i, n in enumerate(names) if n == DENSITY_AOV]] *= job.passes
    return out.astype(np.float32), names


def srgb_preview(image: np.ndarray) -> np.ndarray:
    """An 8-bit sRGB image of the first three channels (one channel: grey), clipped to [0, 1]."""
    rgb = image[..., :3] if image.shape[-1] >= 3 else np.repeat(image[..., :1], 3, axis=-1)
    rgb = np.clip(np.nan_to_num(rgb, nan=0.0, posinf=1.0, neginf=0.0), 0.0, 1.0)
    srgb = np.where(rgb <= 0.0031308, 12.92 * rgb, 1.055 * rgb ** (1 / 2.4) - 0.055)
    return np.round(srgb * 255).astype(np.uint8)


def write_outputs(image: np.ndarray, names: list[str], exr: Path) -> Path:
    """The EXR (every channel) and its PNG preview beside it; returns the PNG's path."""
    import mitsuba as mi
    png = exr.with_suffix(".png")
    fmt = {("R", "G", "B"): mi.Bitmap.PixelFormat.RGB, ("R", "G", "B", "A"):
           mi.Bitmap.PixelFormat.RGBA, ("Y",): mi.Bitmap.PixelFormat.Y,
           ("Y", "A"): mi.Bitmap.PixelFormat.YA}.get(tuple(names))
    if fmt is None:                            # AOVs: the film's own channel names
        full = mi.Bitmap(np.ascontiguousarray(image), mi.Bitmap.PixelFormat.MultiChannel,
                         names)
    else:
        full = mi.Bitmap(np.ascontiguousarray(image), fmt)
    write_with(exr, full.write)
    preview = mi.Bitmap(np.ascontiguousarray(srgb_preview(image)), mi.Bitmap.PixelFormat.RGB)
    write_with(png, preview.write)
    return png


def peak_memory_mb() -> float:
    """This process's peak resident memory, MB."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024

