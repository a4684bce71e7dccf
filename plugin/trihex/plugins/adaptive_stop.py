"""The Mitsuba 3 integrator ``adaptive_stop``: the per-pixel stopping rule, at a fixed budget.

The baseline that ``trihex_adaptive`` is measured against: Cycles' adaptive sampling (and
mitsuba3 PR #1731's ``adaptive_sampling`` integrator, which follows it), with the scene's
own sampler (the studies use ``multijitter``).

.. pluginparameters::

 * - (nested)
   - |integrator|
   - The camera-ray integrator (as ``trihex_adaptive``). (Required)
 * - pilot
   - |float|
   - Share of the budget every pixel gets before any stops (Cycles' min samples), in
     (0, 1). (Default: 0.25, as ``trihex_adaptive``'s pilot)
 * - pass_spp
   - |int|
   - Samples a pass gives each active pixel, grown by (all pixels / active pixels) as in
     PR #1731. (Default: 8)
 * - max_factor
   - |float|
   - No pixel gets more than max_factor x the budget's spp. (Default: 16)

How it renders a budget of S spp over P pixels (S P samples exactly):

* Every pixel gets S0 = round(pilot S) samples. Each pixel keeps the mean I of its own
  samples and the mean A of its even-indexed ones; its error is
  e = sum_RGB |I - A| / (1e-4 + n(I)), n(I) = sqrt(R + G + B) below 1, else R + G + B
  (Cycles' rule).
* The stopping threshold t is the one whose predicted counts spend the budget: a pixel of
  error e after S0 samples stops after S0 (e / t)^2, clipped to [S0, max_factor S].
* Passes: the pixels with e >= t, dilated by one pixel (Cycles), get samples; e is updated;
  a pixel below t stops. The last pass spends what is left on the largest errors; if every
  pixel has stopped, the rest goes to all by error.
* Each pass draws a fresh set from the sampler (``sample_count`` = the pass's spp), and every
  sample is splatted through the film's filter with weight 1 (Mitsuba's own film).

Stopping on the running estimate is data-dependent: the image is not unbiased (a pixel
that stops early on a low estimate keeps it). That is the point of the comparison.
"""
from __future__ import annotations

import numpy as np

from trihex.plugins import camera
from trihex.plugins.adaptive_film import check_film, nested_integrator, read_pilot
from trihex.plugins.registry import PluginError, prop_float, prop_int

PLUGIN = "adaptive_stop"
_PROPS = ("pilot", "pass_spp", "max_factor")
MAX_LANES = 1 << 22


def _error(message: str) -> PluginError:
    return PluginError(f"{PLUGIN}: {message}")


def first_spp(spp: int, share: float) -> int:
    """The samples every pixel gets before any stops (at least 2: an even half); a budget
    that leaves nothing after them is a one-line error."""
    s0 = max(2, int(round(share * spp)))
    if s0 >= spp:
        raise _error(f"a budget of {spp} spp leaves nothing after the {s0} spp every pixel "
                     "gets first; raise spp or lower 'pilot'")
    return s0


def pixel_error(mean: np.ndarray, even: np.ndarray) -> np.ndarray:
    """Cycles' per-pixel error of (P, 3) means of all and of the even-indexed samples."""
    s = mean.sum(axis=1)
    norm = np.where(s < 1, np.sqrt(np.maximum(s, 0)), s)
    return np.abs(mean - even).sum(axis=1) / (1e-4 + norm)


def threshold(e: np.ndarray, s0: int, budget: float, cap: float) -> float:
    """The t at which sum clip(s0 (e / t)^2, s0, cap) equals ``budget`` samples (0 when
    even t -> 0 does not spend it: every pixel stays active)."""
    def spent(t):
        return np.clip(s0 * (e / t) ** 2, s0, cap).sum()
    pos = e[e > 0]
    if len(pos) == 0 or spent(pos.min() * 1e-6) < budget:
        return 0.0
    lo, hi = np.log(pos.min() * 1e-6), np.log(pos.max() * 10)
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if spent(np.exp(mid)) > budget else (lo, mid)
    return float(np.exp(hi))


def dilate(mask: np.ndarray) -> np.ndarray:
    """One-pixel OR dilation (8-neighbourhood) of an (H, W) mask."""
    p = np.pad(mask, 1)
    out = np.zeros_like(mask)
    h, w = mask.shape
    for dy in (0, 1, 2):
        for dx in (0, 1, 2):
            out |= p[dy:dy + h, dx:dx + w]
    return out


def make_integrator_class(mi, dr):
    jit = dr.is_jit_v(mi.Float)

    class AdaptiveStop(mi.SamplingIntegrator):
        """Per-pixel stopping rule at an exact budget (module docs)."""

        def __init__(self, props: "mi.Properties"):
            super().__init__(props)
            if not jit:
                raise _error(f"variant '{mi.variant()}' is scalar; use a JIT variant")
            self.nested = nested_integrator(mi, props, _PROPS, _error)
            self.pilot = read_pilot(props, _error)
            self.pass_spp = prop_int(props, "pass_spp", 8, _error, low=1, high=1 << 16)
            self.max_factor = prop_float(props, "max_factor", 16.0, _error, low=1.0)
            self.counts = None          # (H, W) samples per pixel of the last render
            self.passes = 0

        def aov_names(self) -> list[str]:
            return list(self.nested.aov_names())

        def render(self, scene, sensor=0, seed=0, spp=0, develop=True, evaluate=True):
            if isinstance(sensor, int):
                sensor = scene.sensors()[sensor]
            film = check_film(mi, sensor, _error)
            spp = int(spp) if spp else int(sensor.sampler().sample_count())
            seed = int(seed) if not hasattr(seed, "numpy") else int(seed.numpy().ravel()[0])
            s0 = first_spp(spp, self.pilot)
            w, h = (int(v) for v in film.crop_size())
            npx = w * h
            film.prepare(self.aov_names())
            block = film.create_block()
            stats = np.zeros((npx, 6))                 # sums of all and of even samples
            n = np.zeros(npx, np.int64)
            left = spp * npx
            passes = 0

            def run(pixels: np.ndarray, k: int) -> None:
                nonlocal left, passes
                for a in range(0, len(pixels), max(1, MAX_LANES // k)):
                    part = pixels[a:a + max(1, MAX_LANES // k)]
                    self._pass(scene, sensor, film, block, part, k, seed, passes, stats, n)
                    passes += 1
                left -= len(pixels) * k

            s0 = self._honoured(sensor, s0)
            run(np.arange(npx), s0)
            t = threshold(self._errors(stats, n), s0, float(left + s0 * npx),
                          self.max_factor * spp)
            while left > 0:
                e = self._errors(stats, n)
                active = dilate((e >= t).reshape(h, w)).ravel() & \
                    (n < self.max_factor * spp)
                if not active.any():
                    active = n < self.max_factor * spp
                if not active.any():
                    active = np.ones(npx, bool)
                pix = np.flatnonzero(active)
                k = self.pass_spp * max(1, npx // len(pix))
                k = self._honoured(sensor, min(k, left // len(pix)))
                if k == 0:                              # the rest: one each, largest errors
                    pix = pix[np.argsort(-e[pix], kind="stable")[:left]]
                    k = 1
                run(pix, k)
            film.put_block(block)
            self.counts = n.reshape(h, w)
            self.passes = passes
            return film.develop() if develop else None

        @staticmethod
        def _honoured(sensor, k: int) -> int:
            """The largest count <= k that the scene's sampler makes exactly (multijitter
            rounds most counts up: a pass never spends more than it is given)."""
            probe = sensor.sampler().clone()
            level = mi.log_level()
            mi.set_log_level(mi.LogLevel.Error)          # its "rounded up" warnings
            try:
                while k > 1:
                    probe.set_sample_count(k)
                    if int(probe.sample_count()) == k:
                        return k
                    k -= 1
                return k
            finally:
                mi.set_log_level(level)

        @staticmethod
        def _errors(stats, n):
            mean = stats[:, :3] / np.maximum(n, 1)[:, None]
            even = stats[:, 3:] / np.maximum((n + 1) // 2, 1)[:, None]
            return pixel_error(mean, even)

        def _pass(self, scene, sensor, film, block, pixels, k, seed, index, stats, n):
            """k samples for each of ``pixels`` from a fresh set of the scene's sampler."""
            w = int(film.crop_size()[0])
            sampler = sensor.sampler().clone()
            sampler.set_sample_count(k)
            sampler.set_samples_per_wavefront(k)
            lanes = len(pixels) * k
            sampler.seed((seed * 0x9E3779B1 + 7919 * index + 1) & 0xFFFFFFFF, lanes)
            owner = np.repeat(pixels, k)
            u = sampler.next_2d()
            pos = np.stack([owner % w + u.x.numpy(), owner // w + u.y.numpy()], 1)
            spp_here = (n[pixels] + k).repeat(k)
            p = camera.points(mi, pos)
            cols = camera.trace(mi, dr, scene, sensor, sampler, self.nested, p, spp_here)
            if film.rfilter().is_box_filter():
                p = camera.points(mi, np.floor(pos) + 0.5)
            camera.splat(mi, block, film, p, cols, 1.0)
            val = np.stack([c.numpy() for c in cols[:3]], 1)
            rank = np.tile(np.arange(k), len(pixels)) + np.repeat(n[pixels], k)
            even = rank % 2 == 0
            for c in range(3):
                stats[:, c] += np.bincount(owner, weights=val[:, c], minlength=len(n))
                stats[:, 3 + c] += np.bincount(owner[even], weights=val[even, c],
                                               minlength=len(n))
            n[pixels] += k

        def sample(self, scene, sampler, ray, medium=None, active=True):
            return self.nested.sample(scene, sampler, ray, medium, active)

        def to_string(self) -> str:
            return (f"AdaptiveStop[pilot={self.pilot}, pass_spp={self.pass_spp}, "
                    f"max_factor={self.max_factor}, last render: {self.passes} passes,\n"
                    f"  nested={self.nested}]")

    return AdaptiveStop


def register(variant: str | None = None) -> None:
    """Register ``adaptive_stop`` with Mitsuba for ``variant`` (default: the active one)."""
    from trihex.plugins.registry import register_plugin
    register_plugin("integrator", PLUGIN, make_integrator_class, variant)
