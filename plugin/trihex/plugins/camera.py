"""Camera samples traced by a nested integrator, for the integrators that place their own
film points (``trihex_adaptive``, ``adaptive_stop``).

``trace`` does what Mitsuba's ``SamplingIntegrator::render_sample`` does after the film
position: the aperture sample (``next_2d``, only if the sensor needs one), the time
(``next_1d``, only with an open shutter), the wavelength (``next_1d``, spectral variants),
``sensor.sample_ray_differential``, the differentials scaled by 1 / sqrt(local spp), the
nested integrator's ``sample``, and the spectrum to linear sRGB. It returns host columns
(float32): RGB, alpha (valid), the nested integrator's AOVs.

``splat`` puts such columns into an image block at film positions with a weight per
sample in every channel (the film's channel order: RGB, alpha if the film has one, the
weight, the AOVs, then any extra columns).
"""
from __future__ import annotations

import numpy as np


def trace(mi, dr, scene, sensor, sampler, nested, pos: np.ndarray,
          spp_here: np.ndarray | float) -> np.ndarray:
    """(N, 4 + AOVs) float32 of one camera ray per film point ``pos`` ((N, 2), pixel units
    of the crop window), the sampler seeded for these N lanes; ``spp_here`` the local
    samples per pixel (scales the ray differentials, as Mitsuba's 1 / sqrt(spp))."""
    n = len(pos)
    size = mi.ScalarVector2f(sensor.film().crop_size())
    p = mi.Point2f(mi.Float(pos[:, 0].astype(np.float32)), mi.Float(pos[:, 1].astype(np.float32)))
    aperture = sampler.next_2d() if sensor.needs_aperture_sample() else mi.Point2f(0.5)
    time = mi.Float(sensor.shutter_open())
    if sensor.shutter_open_time() > 0:
        time += sampler.next_1d() * sensor.shutter_open_time()
    wav = sampler.next_1d() if mi.is_spectral else mi.Float(0)
    ray, weight = sensor.sample_ray_differential(time, wav, p / size, aperture)
    spp_here = np.broadcast_to(np.asarray(spp_here, np.float64), (n,))
    ray.scale_differential(dr.rsqrt(mi.Float(np.maximum(spp_here, 1).astype(np.float32))))
    L, valid, aovs = nested.sample(scene, sampler, ray, sensor.get_medium(), True)
    L = L * weight
    if mi.is_polarized:
        L = mi.unpolarized_spectrum(L)
    rgb = mi.spectrum_to_srgb(L, ray.wavelengths) if mi.is_spectral else (
        mi.Color3f(L.x) if mi.is_monochromatic else L)
    cols = [rgb.x, rgb.y, rgb.z, dr.select(valid, 1.0, 0.0)] + list(aovs)
    dr.eval(cols)
    return np.stack([np.broadcast_to(np.asarray(c.numpy(), np.float32), (n,)) for c in cols], 1)


def film_point(mi, film, pos: np.ndarray):
    """Film-space Point2f (the crop offset added) of crop pixel positions (N, 2)."""
    off = film.crop_offset()
    return mi.Point2f(mi.Float((pos[:, 0] + off[0]).astype(np.float32)),
                      mi.Float((pos[:, 1] + off[1]).astype(np.float32)))


def splat(mi, block, film, pos: np.ndarray, val: np.ndarray, weight: np.ndarray | float,
          extra: tuple[np.ndarray, ...] = ()) -> None:
    """Splat ``val`` ((N, 4 + AOVs) from ``trace``) and the ``extra`` columns at ``pos``, every
    channel times ``weight`` (the weight channel holds ``weight`` itself)."""
    n = len(pos)
    wgt = np.broadcast_to(np.asarray(weight, np.float32), (n,))
    alpha = mi.has_flag(film.flags(), mi.FilmFlags.Alpha)
    cols = [val[:, 0], val[:, 1], val[:, 2]] + ([val[:, 3]] if alpha else []) + \
        [np.ones(n, np.float32)] + [val[:, i] for i in range(4, val.shape[1])] + list(extra)
    block.put(film_point(mi, film, pos), [mi.Float((c * wgt).astype(np.float32)) for c in cols])
