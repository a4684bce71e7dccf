"""Find the film a sampler renders for, from the Python frames that called it.

Mitsuba's integrator tells a sampler only the wavefront size: ``set_samples_per_wavefront``
is not virtual, so a Python sampler cannot learn how many lanes belong to one pixel. The
callers of ``integrator.render`` in Python (``mi.render`` and user code) do hold the sensor
or the scene in their local variables; the sampler looks for the sensor it belongs to there.
"""
from __future__ import annotations

import sys


def sample_grid(film, adjoint: bool = False) -> tuple[int, int]:
    """(width, height) of the pixel grid Mitsuba samples for ``film``: its crop size, plus
    twice the reconstruction filter's border on each axis when ``sample_border`` is on (as
    ``SamplingIntegrator::render`` computes ``film_size``); for an ``adjoint`` integrator
    (``ptracer``: ``AdjointIntegrator::render``) the full film size."""
    if adjoint:
        return tuple(int(v) for v in film.size())
    w, h = (int(v) for v in film.crop_size())
    if film.sample_border():
        border = 2 * int(film.rfilter().border_size())
        w, h = w + border, h + border
    return w, h


def _owner(value, sampler, mi):
    """The sensor among ``value`` (a sensor or a scene) whose sampler is ``sampler``."""
    if isinstance(value, mi.Sensor):
        return value if value.sampler() is sampler else None
    if isinstance(value, mi.Scene):
        return next((s for s in value.sensors() if s.sampler() is sampler), None)
    return None


def find_film(sampler) -> tuple[int, int] | None:
    """The sample grid (width, height) of the sensor that owns ``sampler``, found among the
    local variables (an ``mi.Sensor`` or an ``mi.Scene``) of the calling Python frames;
    None if no frame holds it. Ownership is object identity (nanobind hands back the same
    Python object for a Python-derived sampler). An ``mi.AdjointIntegrator`` among the
    same frame's locals selects its grid (``sample_grid``)."""
    import mitsuba as mi
    frame = sys._getframe(1)
    while frame is not None:
        values = list(frame.f_locals.values())
        for value in values:
            sensor = _owner(value, sampler, mi)
            if sensor is not None:
                adjoint = any(isinstance(v, mi.AdjointIntegrator) for v in values)
                return sample_grid(sensor.film(), adjoint)
        frame = frame.f_back
    return None
