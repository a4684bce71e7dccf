"""Scenes of ``trihex study pixel``: a project scene by name or any Mitsuba 3 scene file.

The study never asks a scene to be written for it. It edits the scene's XML (``xml.etree``):

* it keeps one sensor (the only one, or the one ``--sensor`` names by id or index) and drops
  the others, so the study's sensor is ``scene.sensors()[0]``;
* it replaces that sensor's ``<sampler>`` (or inserts one) with the study's type,
  ``sample_count`` and ``seed`` 0 (renders are seeded by ``mi.render(seed=...)``), keeping
  the user's other sampler properties only when the type is unchanged; a trihex sampler
  also gets the film's sample grid (``film_width``/``film_height``) where it takes them;
* with ``--res`` / ``--crop`` / ``--filter`` it sets the film's size, crop window or
  reconstruction filter (a ``--scene`` file keeps its own filter unless ``--filter`` is
  given; project scenes take their ``filter`` parameter, default box);
* it makes every relative file path that names a file beside the scene absolute, so the
  edited text loads with ``mi.load_string`` from anywhere (a Dask worker included).

Everything else (integrator, film, emitters, shapes, textures) is the user's. A scene is
identified by a hash of the edited text, the contents of every file it references (textures,
meshes, includes, recursively), its parameters, the variant and Mitsuba's version: the key of
the reference and result caches. Mitsuba's load errors are reduced to one line.
"""
from __future__ import annotations

import copy
import hashlib
import json
import re
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path

from trihex.errors import TrihexError
from trihex.plugins.filmsize import sample_grid
from trihex.resources import scenes_dir
from trihex.studies.render import adaptive_wrapper, sampler_parts

FILTERS = ("box", "gaussian")


class SceneError(TrihexError):
    """A scene that cannot be studied (one line)."""


@dataclass
class SceneSpec:
    """One scene of a study, ready to load anywhere (plain data: it pickles to Dask workers).

    ``xml``: the edited scene with its sensor's sampler still to be set (``with_sampler``);
    ``params``: values for the scene's ``$name`` parameters (project scenes); ``key``: the
    content hash; ``size``/``grid``: film size and the sample grid Mitsuba renders;
    ``filter``: the reconstruction filter's type; ``min_chunks``: the fewest 1024-spp chunks
    of its reference (project scenes keep their historic reference spp).
    """
    label: str
    source: str
    project: bool
    xml: str
    params: dict = field(default_factory=dict)
    key: str = ""
    size: tuple = (0, 0)
    crop: tuple = (0, 0, 0, 0)
    grid: tuple = (0, 0)
    filter: str = "box"
    min_chunks: int = 4
    files: dict = field(default_factory=dict)

    @property
    def res_tag(self) -> str:
        """'128' for a square film of a project scene loaded at res 128, else 'WxH' (crop)."""
        w, h = self.crop[2:] if self.crop[2:] != (0, 0) else self.size
        if self.project and w == h and self.crop[:2] == (0, 0) and tuple(self.size) == (w, h):
            return str(w)
        return f"{w}x{h}"


# --------------------------------------------------------------------------- messages
def mitsuba_message(exc: BaseException, source: str | None = None) -> str:
    """Mitsuba's error text as one line: its last meaningful line, without the C++ source
    location, with ``string`` (a scene loaded from text) replaced by ``source``."""
    lines = [ln.strip() for ln in str(exc).splitlines() if ln.strip()]
    head = max((i for i, ln in enumerate(lines) if not ln.startswith("-")), default=None)
    if head is None:
        text = "; ".join(lines) or type(exc).__name__
    else:                                    # the last line, with the list items after it
        text = " ".join([lines[head]] + [ln.lstrip("- ") for ln in lines[head + 1:]])
    text = re.sub(r"^\[[\w.]+:\d+\]\s*", "", text)
    text = re.sub(r"\x1b\[[0-9;]*m", "", text)
    if source:
        text = text.replace("At string", f"in {source}").replace("loading string",
                                                                   f"loading {source}")
    return text


# ------------------------------------------------------------------------------ XML
def _parse(path: Path) -> ET.Element:
    try:
        root = ET.parse(path).getroot()
    except ET.ParseError as exc:
        raise SceneError(f"cannot parse scene {path}: {exc}") from None
    except OSError as exc:
        raise SceneError(f"cannot read scene {path} ({exc.strerror})") from None
    if root.tag != "scene":
        raise SceneError(f"{path} is not a Mitsuba scene (root element <{root.tag}>, "
                         "expected <scene>)")
    return root


def _prop(elem: ET.Element, name: str) -> ET.Element | None:
    return next((c for c in elem if c.get("name") == name), None)


def _set_int(elem: ET.Element, name: str, value: int) -> None:
    node = _prop(elem, name)
    if node is None:
        node = ET.SubElement(elem, "integer", name=name)
    node.tag = "integer"
    node.attrib = {"name": name, "value": str(int(value))}


def _sensor_ids(sensors: list[ET.Element]) -> str:
    return ", ".join(f"{i}" + (f" (id '{s.get('id')}')" if s.get("id") else "")
                     for i, s in enumerate(sensors))


def choose_sensor(root: ET.Element, path: Path, sensor: str | None) -> ET.Element:
    """Keep one sensor (the only one, or ``sensor`` = its id or index) and drop the others."""
    sensors = [c for c in root if c.tag == "sensor"]
    if not sensors:
        inc = any(c.tag == "include" for c in root)
        raise SceneError(f"scene {path} has no sensor" + (" (sensors in <include> files are "
                         "not searched; move it into the scene file)" if inc else
                         "; add a <sensor> with a <film>"))
    if len(sensors) == 1:
        return sensors[0]
    chosen = None
    if sensor is not None:
        chosen = next((s for s in sensors if s.get("id") == sensor), None)
        if chosen is None and sensor.isdigit() and int(sensor) < len(sensors):
            chosen = sensors[int(sensor)]
    if chosen is None:
        what = f"none is '{sensor}'" if sensor is not None else "choose one with --sensor"
        raise SceneError(f"scene {path} has {len(sensors)} sensors ({_sensor_ids(sensors)}); "
                         f"{what} (id or index)")
    for s in sensors:
        if s is not chosen:
            root.remove(s)
    return chosen


def _film(sensor: ET.Element, path: Path, need: bool) -> ET.Element | None:
    film = next((c for c in sensor if c.tag == "film"), None)
    if film is None and need:
        if any(c.tag == "ref" for c in sensor):
            raise SceneError(f"scene {path}: the sensor's film is a <ref>; --res, --crop and "
                             "--filter need the <film> inside the <sensor>")
        film = ET.SubElement(sensor, "film", type="hdrfilm")
    return film


def _absolute_paths(root: ET.Element, base: Path) -> list[Path]:
    """Make relative file names that exist beside the scene absolute; returns every file the
    scene names (strings naming an existing file, ``<include filename=...>``)."""
    files = []
    for elem in root.iter():
        attr = "filename" if elem.tag == "include" else \
            "value" if elem.tag in ("string", "default") else None
        value = elem.get(attr) if attr else None
        if not value or "$" in value:
            continue
        p = Path(value).expanduser()
        p = p if p.is_absolute() else base / p
        if p.is_file():
            elem.set(attr, str(p.resolve()))
            files.append(p.resolve())
    return files


def _file_hashes(files: list[Path], seen: dict | None = None) -> dict:
    """SHA-256 of each file, and recursively of the files an included XML file names."""
    seen = {} if seen is None else seen
    for f in files:
        key = str(f)
        if key in seen:
            continue
        h = hashlib.sha256()
        with open(f, "rb") as fh:
            for block in iter(lambda: fh.read(1 << 20), b""):
                h.update(block)
        seen[key] = h.hexdigest()
        if f.suffix.lower() == ".xml":
            try:
                inner = ET.parse(f).getroot()
            except (ET.ParseError, OSError):
                continue
            _file_hashes(_absolute_paths(inner, f.parent), seen)
    return seen


def _defaults(root: ET.Element) -> dict:
    return {d.get("name"): d.get("value") for d in root if d.tag == "default" and d.get("name")}


# ------------------------------------------------------------------------- the sampler
def with_sampler(xml: str, sampler: str, spp: int, grid: tuple | None = None,
                 film_props: bool = False) -> str:
    """The scene text with its (only) sensor's sampler set to ``sampler`` ('trihex:TABLE' adds
    ``table``; 'trihex-film' is trihex with ``mode`` 'film'), ``sample_count`` = spp and
    ``seed`` 0. The old sampler's other properties stay when its type is unchanged (a trihex
    sampler's ``mode`` is the label's). ``film_props`` (a trihex sampler that takes them): the
    sample grid ``grid`` as ``film_width``/``film_height``."""
    root = ET.fromstring(xml)
    sensor = next(c for c in root if c.tag == "sensor")
    kind, table, props = sampler_parts(sampler)
    old = next((c for c in sensor if c.tag == "sampler"), None)
    index = list(sensor).index(old) if old is not None else 0
    own = ("sample_count", "seed") + (("mode",) if kind == "trihex" else ())   # the label's
    keep = [c for c in old if c.get("name") not in own] \
        if old is not None and old.get("type") == kind else []
    if old is not None:
        sensor.remove(old)
    new = ET.Element("sampler", type=kind)
    new.tail = old.tail if old is not None else "\n"
    ET.SubElement(new, "integer", name="sample_count", value=str(int(spp)))
    ET.SubElement(new, "integer", name="seed", value="0")
    for c in keep:
        if not (table and c.get("name") == "table") and not (
                film_props and c.get("name") in ("film_width", "film_height")):
            new.append(copy.deepcopy(c))
    if table:
        ET.SubElement(new, "string", name="table", value=table)
    for name, value in props.items():
        ET.SubElement(new, "string", name=name, value=value)
    if film_props and grid is not None:
        ET.SubElement(new, "integer", name="film_width", value=str(int(grid[0])))
        ET.SubElement(new, "integer", name="film_height", value=str(int(grid[1])))
    sensor.insert(index, new)
    wrap = adaptive_wrapper(sampler)
    if wrap is not None:
        wrap_integrator(root, *wrap)
    return ET.tostring(root, encoding="unicode")


_FLOAT_PROPS = ("pilot", "floor", "smoothing", "max_factor")


def wrap_integrator(root: ET.Element, kind: str, props: dict) -> None:
    """Put the scene's integrator (Mitsuba's default ``path`` if it has none) inside an
    ``<integrator type=kind>`` with ``props`` (floats, integers or strings by name)."""
    old = next((c for c in root if c.tag == "integrator"), None)
    index = list(root).index(old) if old is not None else 0
    if old is None:
        old = ET.Element("integrator", type="path")
    else:
        root.remove(old)
    new = ET.Element("integrator", type=kind)
    new.tail = old.tail or "\n"
    for name, value in props.items():
        tag = ("float" if name in _FLOAT_PROPS else
               "integer" if re.fullmatch(r"-?\d+", value) else "string")
        ET.SubElement(new, tag, name=name, value=value)
    new.append(old)
    root.insert(index, new)


def trihex_takes_film() -> bool:
    """Whether the installed trihex sampler takes ``film_width``/``film_height``."""
    from trihex.plugins import sampler as trihex_sampler
    return "film_width" in getattr(trihex_sampler, "_PROPS", ())


def sampler_xml(spec: SceneSpec, sampler: str, spp: int) -> str:
    film = sampler_parts(sampler)[0] == "trihex" and trihex_takes_film()
    return with_sampler(spec.xml, sampler, spp, spec.grid, film)


def _resolver(folder: str) -> None:
    """Put the scene's folder on Mitsuba's file resolver (for names the edit left relative)."""
    import mitsuba as mi
    resolver = mi.file_resolver()
    if folder not in [str(p) for p in resolver]:
        resolver.append(folder)


def load(spec: SceneSpec, sampler: str, spp: int):
    """The scene with ``sampler`` at ``spp`` (a fresh Mitsuba load; errors in one line)."""
    import mitsuba as mi
    _resolver(str(Path(spec.source).parent))
    xml = sampler_xml(spec, sampler, spp)
    try:
        return mi.load_string(xml, **spec.params)
    except Exception as exc:        # noqa: BLE001 - Mitsuba raises RuntimeError and others
        raise SceneError(f"{spec.source}: {mitsuba_message(exc, spec.source)}") from None


# ------------------------------------------------------------------------------ specs
def resolve(name_or_path: str) -> tuple[Path, bool]:
    """(scene file, is it a project scene): a path to an .xml file, or a project name."""
    from trihex.studies.render import SCENES
    p = Path(name_or_path).expanduser()
    if p.is_file():
        return p.resolve(), False
    if name_or_path in SCENES and not p.suffix:
        return (scenes_dir() / f"{name_or_path}.xml").resolve(), True
    if p.is_dir():
        raise SceneError(f"scene {p} is a directory; give a Mitsuba .xml file")
    raise SceneError(f"scene file {p} not found" + (
        "" if p.suffix else f" (project scenes: {', '.join(SCENES)})"))


def prepare(path: Path, project: bool, label: str, sensor: str | None = None,
            res: tuple | None = None, crop: tuple | None = None, filt: str | None = None,
            variant: str = "llvm_ad_rgb", ref_sampler: str = "multijitter") -> SceneSpec:
    """Parse, edit and test-load one scene (Mitsuba's errors in one line); its SceneSpec."""
    import mitsuba as mi
    root = _parse(path)
    chosen = choose_sensor(root, path, sensor)
    params: dict = {}
    if project:
        params = {"res": str(res[0] if res else 128), "filter": filt or "box"}
    need_film = bool((res and (not project or res[1] is not None)) or crop
                     or (filt and not project))
    film = _film(chosen, path, need_film)
    defaults = {**_defaults(root), **params}
    if res and (not project or res[1] is not None):
        w, h = res
        if h is None:                         # --res N on a file: width N, its aspect kept
            w0, h0 = _film_size(film, defaults, path)
            h = max(1, round(w * h0 / w0))
        _set_int(film, "width", w)
        _set_int(film, "height", h)
    if crop:
        for name, v in zip(("crop_offset_x", "crop_offset_y", "crop_width", "crop_height"),
                           crop):
            _set_int(film, name, v)
    if filt and not project:
        for old in [c for c in film if c.tag == "rfilter"]:
            film.remove(old)
        ET.SubElement(film, "rfilter", type=filt)
    files = _absolute_paths(root, path.parent)
    xml = ET.tostring(root, encoding="unicode")
    params = {k: v for k, v in params.items() if f"${k}" in xml}   # Mitsuba refuses unused
    spec = SceneSpec(label=label, source=str(path), project=project, xml=xml, params=params,
                     min_chunks=0)
    # one test load (the reference sampler): errors now, before any output; film facts
    _resolver(str(path.parent))
    try:
        scene = mi.load_string(with_sampler(xml, ref_sampler, 4), **params)
    except Exception as exc:                 # noqa: BLE001
        msg = mitsuba_message(exc, str(path))
        if not project:                      # line numbers of the user's own file
            try:
                mi.load_file(str(path))
            except Exception as exc2:        # noqa: BLE001
                msg = mitsuba_message(exc2, str(path))
        raise SceneError(f"scene {path} does not load: {msg}") from None
    sensors = scene.sensors()
    if not sensors:
        raise SceneError(f"scene {path} has no sensor")
    f = sensors[0].film()
    integrator = scene.integrator()
    spec.size = tuple(int(v) for v in f.size())
    spec.crop = tuple(int(v) for v in f.crop_offset()) + tuple(int(v) for v in f.crop_size())
    spec.grid = sample_grid(f, isinstance(integrator, mi.AdjointIntegrator))
    spec.filter = _filter_name(f.rfilter())
    hashes = _file_hashes(files)
    spec.files = hashes
    spec.key = _digest({"xml": xml, "files": hashes, "params": params, "variant": variant,
                        "mitsuba": mi.__version__})
    return spec


def _filter_name(rfilter) -> str:
    text = str(rfilter)
    m = re.match(r"(\w+?)Filter", text)
    name = (m.group(1) if m else text.split("[")[0]).lower()
    return {"box": "box", "gaussian": "gaussian", "tent": "tent", "lanczossinc": "lanczos",
            "mitchellnetravali": "mitchell", "catmullrom": "catmullrom"}.get(name, name)


def _film_size(film: ET.Element | None, defaults: dict, path: Path) -> tuple[int, int]:
    """The film's own (width, height): loaded alone with the scene's defaults."""
    import mitsuba as mi
    if film is None or len(film) == 0 and not film.attrib:
        return 768, 576                               # hdrfilm's defaults
    elem = copy.deepcopy(film)
    elem.set("version", "3.0.0")
    try:
        f = mi.load_string(ET.tostring(elem, encoding="unicode"), **defaults)
        return tuple(int(v) for v in f.size())
    except Exception as exc:                          # noqa: BLE001
        raise SceneError(f"scene {path}: its film does not load: {mitsuba_message(exc)}") \
            from None


def _digest(obj) -> str:
    return hashlib.sha256(json.dumps(obj, sort_keys=True, default=str).encode()).hexdigest()


def digest(*parts) -> str:
    """SHA-256 of JSON-able parts (cache keys)."""
    return _digest(list(parts))


def labels(paths: list[tuple[Path, bool]]) -> list[str]:
    """Distinct CSV labels: the project name or file stem, '_2', '_3' ... on a clash."""
    out, used = [], set()
    for p, _ in paths:
        base = p.stem
        name, i = base, 1
        while name in used:
            i += 1
            name = f"{base}_{i}"
        used.add(name)
        out.append(name)
    return out
