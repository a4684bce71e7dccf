"""trihex: tile-based sampling with user-specified Fourier spectra (Wachtel et al. 2014).

``trihex.sample`` draws point sets; importing trihex after ``mi.set_variant(...)``
registers the Mitsuba plugins ``trihex`` (sampler), ``trihex_envmap`` (emitter) and
``trihex_adaptive`` and ``adaptive_stop`` (integrators), or call ``trihex.register()`` later.
"""
import sys

__version__ = "0.1.0"

from trihex.sampling import sample  # noqa: E402

__all__ = ["sample", "register", "__version__"]


def register(variant: str | None = None) -> None:
    """Register the sampler ``trihex``, the emitter ``trihex_envmap`` and the integrators
    ``trihex_adaptive`` and ``adaptive_stop`` (the stopping-rule baseline) with Mitsuba for
    ``variant`` (default: the active one)."""
    from trihex.plugins import adaptive_film, adaptive_stop, envmap, sampler
    sampler.register(variant)
    envmap.register()
    adaptive_film.register()
    adaptive_stop.register()


def _register_if_variant_active() -> None:
    mi = sys.modules.get("mitsuba")
    if mi is not None and getattr(mi, "variant", lambda: None)() is not None:
        register()


_register_if_variant_active()
