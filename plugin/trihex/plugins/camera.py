"""Camera samples traced by a nested integrator, for the integrators that place their own
film points (``trihex_adaptive``, ``adaptive_stop``).

``trace`` does what Mitsuba's ``SamplingIntegrator::render_sample`` does after the film
position: the aperture sample (``next_2d``, only if the sensor needs one), the time
(``next_1d``, only with an open shutter), the wavelength (``next_1d``, spectral variants),
``sensor.sample_ray_differential``, the differentials scaled by 1 / sqrt(local spp), the
nested integrator's ``sample``, and the spectrum to linear sRGB. It returns the evaluated
JIT columns RGB, alpha (valid), the nested integrator's AOVs (kept on the JIT side: the
host never copies them).

``splat`` puts such columns into an image block at film positions with a weight per
sample in every channel (the film's channel order: RGB, alpha if the film has one, the
weight, the AOVs, then any extra columns).
"""
from __future__ import annotations

import numpy as np


def aligned(a: np.ndarray, dtype) -> np.ndarray:
    """A C-contiguous copy of ``a`` as ``dtype`` at a 64-byte aligned address. Dr.Jit's LLVM
    backend reads a numpy array in place, and the alignment it finds is part of its kernel:
    unaligned inputs would compile the whole render kernel again on every render."""
    a = np.asarray(a)
    n = a.size * np.dtype(dtype).itemsize
    raw = np.empty(n + 64, np.uint8)
    skip = (-raw.ctypes.data) % 64
    out = raw[skip:skip + n].view(dtype).reshape(a.shape)
    out[...] = a
    return out


def jit_array(cls, a: np.ndarray, dtype):
    """``cls`` (e.g. ``mi.Float``) of an aligned copy of ``a`` (see ``aligned``)."""
    return cls(aligned(a, dtype))


def points(mi, pos: np.ndarray):
    """A JIT ``Point2f`` of (N, 2) host film points (pixel units of the crop window), for
    ``trace`` and ``splat`` (one copy to the JIT side for both)."""
    return mi.Point2f(jit_array(mi.Float, pos[:, 0], np.float32),
                      jit_array(mi.Float, pos[:, 1], np.float32))


def trace(mi, dr, scene, sensor, sampler, nested, p, spp_here: np.ndarray | float,
          evaluate: bool = True) -> list:
    """The columns (evaluated unless ``evaluate`` is False: the caller adds its own work to
    the kernel) (JIT Floats of N lanes) RGB, alpha (valid), the nested
    integrator's AOVs, of one camera ray per film point ``p`` (``points``: N lanes, pixel
    units of the crop window), the sampler seeded for these N lanes; ``spp_here`` the local
    samples per pixel (scales the ray differentials, as Mitsuba's 1 / sqrt(spp))."""
    n = dr.width(p)
    size = mi.ScalarVector2f(sensor.film().crop_size())
    aperture = sampler.next_2d() if sensor.needs_aperture_sample() else mi.Point2f(0.5)
    time = mi.Float(sensor.shutter_open())
    if sensor.shutter_open_time() > 0:
        time += sampler.next_1d() * sensor.shutter_open_time()
    wav = sampler.next_1d() if mi.is_spectral else mi.Float(0)
    ray, weight = sensor.sample_ray_differential(time, wav, p / size, aperture)
    spp_here = np.broadcast_to(np.asarray(spp_here, np.float64), (n,))
    ray.scale_differential(dr.rsqrt(jit_array(mi.Float, np.maximum(spp_here, 1), np.float32)))
    L, valid, aovs = nested.sample(scene, sampler, ray, sensor.get_medium(), True)
    L = L * weight
    if mi.is_polarized:
        L = mi.unpolarized_spectrum(L)
    rgb = mi.spectrum_to_srgb(L, ray.wavelengths) if mi.is_spectral else (
        mi.Color3f(L.x) if mi.is_monochromatic else L)
    zero = dr.zeros(mi.Float, n)                 # literal columns (an AOV of 0) as N lanes
    cols = [mi.Float(c) + zero for c in [rgb.x, rgb.y, rgb.z, dr.select(valid, 1.0, 0.0)]
            + list(aovs)]
    if evaluate:
        dr.eval(cols)
    return cols


def splat(mi, block, film, p, cols: list, weight: np.ndarray | float,
          extra: tuple = ()) -> None:
    """Splat the columns ``cols`` (from ``trace``) and the ``extra`` columns (host arrays or
    JIT Floats) at the crop-window points ``p`` (``points``), every channel times ``weight``
    (the weight channel holds ``weight`` itself)."""
    import drjit as dr
    n = dr.width(p)
    w = jit_array(mi.Float, np.broadcast_to(np.asarray(weight, np.float32), (n,)), np.float32)
    alpha = mi.has_flag(film.flags(), mi.FilmFlags.Alpha)
    out = cols[:3] + (cols[3:4] if alpha else []) + [mi.Float(1.0)] + cols[4:] + \
        [jit_array(mi.Float, e, np.float32) if isinstance(e, np.ndarray) else e for e in extra]
    block.put(p + mi.ScalarVector2f(film.crop_offset()), [c * w for c in out])
