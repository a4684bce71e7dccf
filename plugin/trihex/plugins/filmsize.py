"""Find the film a sampler renders for, from the Python frames that called it.

Mitsuba's integrator tells a sampler only the wavefront size: ``set_samples_per_wavefront``
is not virtual, so a Python sampler cannot learn how many lanes belong to one pixel. The
callers of ``integrator.render`` in Python (``mi.render`` and user code) do hold the sensor
or the scene in their local variables; the sampler looks for the sensor it belongs to there.
"""
from __future__ import annotations

import sys
from dataclasses import dataclass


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


@dataclass(frozen=True)
class FoundFilm:
    """What the sampler learns from the sensor that owns it (see :func:`find_sensor_film`)."""
    grid: tuple[int, int]        # the sample grid (``sample_grid``)
    adjoint: bool                # an adjoint integrator (``ptracer``) renders it
    box_filter: bool             # the film's reconstruction filter is the box (radius 1/2)
    rfilter: str                 # the filter's class name, e.g. 'GaussianFilter'


def _origins(sampler):
    """``sampler`` and the samplers it was cloned from (a clone keeps a weak reference to
    its original in ``origin``: ``ADIntegrator.prepare`` seeds a clone of the sensor's)."""
    seen = []
    while sampler is not None and len(seen) < 64:
        seen.append(sampler)
        ref = getattr(sampler, "origin", None)
        sampler = ref() if callable(ref) else None
    return seen


def _owner(value, samplers, mi):
    """The sensor among ``value`` (a sensor or a scene) whose sampler is among ``samplers``."""
    if isinstance(value, mi.Sensor):
        own = value.sampler()
        return value if any(own is s for s in samplers) else None
    if isinstance(value, mi.Scene):
        return next((s for s in value.sensors()
                     if any(s.sampler() is x for x in samplers)), None)
    return None


def find_sensor_film(sampler, depth: int = 1) -> FoundFilm | None:
    """The sample grid, integrator kind and filter of the sensor that owns ``sampler`` (or
    the sampler it was cloned from), found among the local variables (an ``mi.Sensor`` or
    an ``mi.Scene``) of the calling Python frames; None if no frame holds it. Ownership is
    object identity (nanobind hands back the same Python object for a Python-derived
    sampler). An ``mi.AdjointIntegrator`` among the same frame's locals selects its grid
    (``sample_grid``)."""
    import mitsuba as mi
    samplers = _origins(sampler)
    frame = sys._getframe(depth)
    while frame is not None:
        values = list(frame.f_locals.values())
        for value in values:
            sensor = _owner(value, samplers, mi)
            if sensor is not None:
                adjoint = any(isinstance(v, mi.AdjointIntegrator) for v in values)
                film = sensor.film()
                rf = film.rfilter()
                return FoundFilm(grid=sample_grid(film, adjoint), adjoint=adjoint,
                                 box_filter=bool(rf.is_box_filter()),
                                 rfilter=str(rf.class_name()))
        frame = frame.f_back
    return None


def find_film(sampler) -> tuple[int, int] | None:
    """The sample grid (width, height) of :func:`find_sensor_film`, or None."""
    found = find_sensor_film(sampler, depth=2)
    return found.grid if found is not None else None
