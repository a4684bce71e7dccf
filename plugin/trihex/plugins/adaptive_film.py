"""The Mitsuba 3 integrator ``trihex_adaptive``: camera samples where the image needs them.

.. pluginparameters::

 * - (nested)
   - |integrator|
   - The integrator that traces the camera rays: ``path``, ``direct``, ``volpath``, ``aov``
     or any other C++ camera-ray integrator. (Required)
 * - pilot
   - |float|
   - Share of the budget spent on the pilot (two uniform halves; at least 4 spp), in
     (0, 1). (Default: 0.25)
 * - metric
   - |string|
   - The error the allocation minimises: ``relmse`` ((x - ref)^2 / (ref^2 + 0.01)) or
     ``mse``. (Default: ``relmse``)
 * - floor
   - |float|
   - The adaptive pass's least density, as a fraction of its mean, in (0, 1]: no region
     goes unsampled. (Default: 0.3)
 * - smoothing
   - |float|
   - Standard deviation (pixels) of the Gaussian that smooths the pilot's error estimate.
     (Default: 1.0)

The budget is Mitsuba's: ``mi.render(scene, spp=S)`` or the sensor's sampler's
``sample_count`` is the mean number of samples per pixel. The sampler must be ``trihex``
(JIT variant, any filter but the box):

1. **Pilot.** Two independent uniform trihex film sets A and B of S0 / 2 samples a pixel
   each, S0 = pilot S (``trihex.plugins.film``); the film's filter splats each channel and
   the squares of RGB: every pixel's sample mean and variance, per half.
2. **Density.** ``trihex.plugins.allocation``: the metric's per-sample error v, smoothed,
   and the intensity lambda = max(S0 + f, c sqrt(v)) that minimises sum v / lambda for the
   budget (f: the floor), from both halves (lambda, the pass's) and from each alone
   (lambda_A, lambda_B: weights only).
3. **Adaptive pass.** The rest of the budget, (S - S0) W H expected samples, as one
   exact-intensity adaptive trihex set (``trihex.runtime.adaptive_exact``) of intensity
   lambda - S0. Its later dimensions are stratified for each pixel's actual count
   (``trihex.plugins.strata``).
4. **Combining.** Multiple importance sampling with a partition of unity fixed by the
   pilots, per pixel p of the film: m_A(p) = (S0/2) / (S0 + lambda1_B(p)) (lambda1 =
   lambda - S0) depends on B only, m_B on A only, m_Y = 1 - m_A - m_B. Each technique is
   splatted on its own with weight 1 / (its intensity) per sample (a constant S0/2 for the
   pilots), in its values and in the film's weight channel; the film is sum_t m_t(p) times
   technique t's block, so numerator and weight are unbiased, the film's ratio is
   consistent as Mitsuba's own is, no weight depends on a sample's own value (reusing one
   pilot's values in its own weights biased the image: docs/results.md), and a constant
   image stays exactly constant. Weights per target pixel (not per sample) let the pilot
   be splatted as it is traced, its squares alongside for the moments.

Outputs: the film's channels of the nested integrator, plus an AOV ``sample_density``
(the expected samples per pixel area, S0 + lambda1); ``str()`` names the last render's
pilot and adaptive sample counts.
"""
from __future__ import annotations

import numpy as np

from trihex.plugins import camera
from trihex.plugins.allocation import METRICS, allocate, error_weight, smooth
from trihex.plugins.registry import PluginError, prop_float, prop_str

PLUGIN = "trihex_adaptive"
_PROPS = ("pilot", "metric", "floor", "smoothing")
#: Lanes traced at once (whole pixels each: a pixel's stratified set stays in one wavefront).
CHUNK_LANES = 1 << 22
#: The default share of the budget spent on the pilot (both integrators).
PILOT = 0.25
#: The least pilot: a variance needs two samples a pixel.
MIN_PILOT = 2
#: The most samples of one render: the host holds every sample's position, pixel, rank and
#: count, and the exact set's construction peaks at about 100 bytes a sample (1920 x 1080 at
#: 16 spp, 33 M samples: 3.4 GB; 2^25 is just above it). ``trihex render --adaptive`` splits
#: larger budgets into passes.
MAX_SAMPLES = 1 << 25
DENSITY_AOV = "sample_density"


def _error(message: str) -> PluginError:
    return PluginError(f"{PLUGIN}: {message}")


def pilot_split(spp: int, share: float) -> tuple[int, int]:
    """(pilot spp S0, adaptive spp S - S0) of a budget: S0 the even count nearest to
    share S, at least two halves of ``MIN_PILOT``; a budget that leaves the adaptive pass
    under 2 spp is a one-line error."""
    s0 = max(2 * MIN_PILOT, 2 * int(round(share * spp / 2)))
    if spp - s0 < 2:
        raise _error(f"a budget of {spp} spp leaves a pilot of {s0} spp and {spp - s0} for "
                     f"the adaptive pass; the pilot's two halves need >= {MIN_PILOT} spp "
                     f"each and the adaptive pass >= 2: use >= {2 * MIN_PILOT + 2} spp"
                     + (" or a smaller 'pilot' share" if s0 > 2 * MIN_PILOT else ""))
    return s0, spp - s0


def pixel_order(pixel: np.ndarray, n_pixels: int) -> np.ndarray:
    """The stable argsort of pixel ids, as one or two radix passes of 16 bits (numpy sorts
    16-bit keys by radix, wider ones by comparison: ten times slower here)."""
    if n_pixels <= 1 << 16:
        return np.argsort(pixel.astype(np.uint16), kind="stable")
    order = np.argsort((pixel & 0xFFFF).astype(np.uint16), kind="stable")
    return order[np.argsort((pixel[order] >> 16).astype(np.uint16), kind="stable")]


def check_budget(width: int, height: int, spp: int, share: float) -> tuple[int, int]:
    """``pilot_split`` of the budget, after refusing renders of more than ``MAX_SAMPLES``
    samples (one-line errors)."""
    total = width * height * spp
    if total > MAX_SAMPLES:
        raise _error(f"{width}x{height} at {spp} spp is {total} samples, over the "
                     f"{MAX_SAMPLES} one render holds (about 100 bytes each at the host's "
                     "peak): lower spp or the film size, or render in passes (`trihex render "
                     "--adaptive` does)")
    return pilot_split(spp, share)


def lanes_of(pixel: np.ndarray, n_pixels: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(order, rank, count) for points with the given pixel ids: ``order`` sorts them by
    pixel (stably), ``rank``/``count`` are each sorted point's index in its pixel and the
    pixel's count."""
    order = pixel_order(pixel, n_pixels)
    counts = np.bincount(pixel, minlength=n_pixels)
    start = np.concatenate([[0], np.cumsum(counts)])
    ps = pixel[order]
    rank = np.arange(len(ps)) - start[ps]
    return order, rank.astype(np.uint32), counts[ps].astype(np.uint32)


def chunks(pixel_sorted: np.ndarray, limit: int = CHUNK_LANES) -> list[tuple[int, int]]:
    """Lane ranges [a, b) of at most ``limit`` lanes (more only for a single pixel) that
    never split a pixel."""
    n = len(pixel_sorted)
    out, a = [], 0
    while a < n:
        b = min(n, a + limit)
        if b < n:
            cut = np.searchsorted(pixel_sorted, pixel_sorted[b], side="left")
            b = cut if cut > a else np.searchsorted(pixel_sorted, pixel_sorted[b], "right")
        out.append((a, int(b)))
        a = int(b)
    return out


def pilot_moments(sums: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(H, W, 3) sample mean and variance per pixel from (H, W, 7) filter-weighted sums of
    RGB, of their squares and of the weights (pixels without samples: 0, 0)."""
    wgt = np.maximum(sums[..., 6:7].astype(np.float64), 1e-30)
    mean = sums[..., 0:3] / wgt
    return mean, np.maximum(sums[..., 3:6] / wgt - mean * mean, 0)


def nested_integrator(mi, props, valid: tuple[str, ...], error):
    """The one nested C++ camera-ray integrator among ``props``; any other property not in
    ``valid`` is a one-line ``error``."""
    nested = None
    for name in props.keys():
        value = props[name]
        if isinstance(value, mi.Integrator):
            if nested is not None:
                raise error("takes exactly one nested integrator (got two)")
            nested = value
        elif name not in valid:
            raise error(f"unknown property '{name}' (valid: {', '.join(valid)} and one "
                        "nested integrator)")
    if nested is None:
        raise error('needs a nested integrator, e.g. <integrator type="path"/>')
    if not isinstance(nested, mi.SamplingIntegrator) or \
            type(nested).__module__.startswith("mitsuba.python"):
        raise error(f"the nested integrator must be a C++ camera-ray integrator (path, "
                    f"direct, volpath, aov; got {type(nested).__name__})")
    return nested


def read_pilot(props, error) -> float:
    """The ``pilot`` property (default ``PILOT``), a share in (0, 1)."""
    share = prop_float(props, "pilot", PILOT, error)
    if not 0 < share < 1:
        raise error(f"property 'pilot' must be in (0, 1) (got {share})")
    return share


def check_film(mi, sensor, error):
    """The sensor's film, if its filter and type allow film points placed off the lane's
    pixel (a one-line ``error`` otherwise)."""
    film = sensor.film()
    if film.rfilter().is_box_filter():
        raise error("a box filter credits every sample to one pixel, so adaptive film "
                    "positions cannot be weighted; use e.g. <rfilter type=\"gaussian\"/> "
                    "(Mitsuba's default)")
    if mi.has_flag(film.flags(), mi.FilmFlags.Special):
        raise error("needs an RGB film such as hdrfilm (got a spectral film)")
    return film


def make_integrator_class(mi, dr):
    """The integrator class for the active variant of ``mi``."""
    jit = dr.is_jit_v(mi.Float)

    class TrihexAdaptive(mi.SamplingIntegrator):
        """Pilot, density, adaptive trihex film set, one weighted film (module docs)."""

        def __init__(self, props: "mi.Properties"):
            super().__init__(props)
            if not jit:
                raise _error(f"variant '{mi.variant()}' is scalar; the adaptive film set "
                             "needs a JIT variant (llvm_* or cuda_*)")
            self.nested = nested_integrator(mi, props, _PROPS, _error)
            self.pilot = read_pilot(props, _error)
            self.metric = prop_str(props, "metric", "relmse", _error, METRICS)
            self.floor = prop_float(props, "floor", 0.3, _error)
            if not 0 < self.floor <= 1:
                raise _error(f"property 'floor' must be in (0, 1] (got {self.floor})")
            self.smoothing = prop_float(props, "smoothing", 1.0, _error, low=0.0)
            self.last = None                # (pilot samples, adaptive samples) of the last render
            self.density = None             # (H, W) expected samples per pixel, last render
            self.counts = None              # (H, W) realised (pilot, adaptive) samples, last render

        def aov_names(self) -> list[str]:
            return list(self.nested.aov_names()) + [DENSITY_AOV]

        # -- checks ------------------------------------------------------------------
        def _check(self, sensor):
            sampler = sensor.sampler()
            if not hasattr(sampler, "seed_points"):
                raise _error(f"needs the sampler 'trihex' (got {type(sampler).__name__}): "
                             'use <sampler type="trihex"/>')
            if sampler.slots:
                raise _error("the sampler's emitter_slots are not supported; remove them")
            return check_film(mi, sensor, _error), sampler

        # -- rendering ---------------------------------------------------------------
        def render(self, scene, sensor=0, seed=0, spp=0, develop=True, evaluate=True):
            from trihex.runtime.lut import load_lut
            if isinstance(sensor, int):
                sensor = scene.sensors()[sensor]
            film, sampler = self._check(sensor)
            spp = int(spp) if spp else int(sampler.sample_count())
            seed = int(seed) if not hasattr(seed, "numpy") else int(seed.numpy().ravel()[0])
            w, h = (int(v) for v in film.crop_size())
            s0, s1 = check_budget(w, h, spp, self.pilot)
            h0 = s0 // 2
            names = self.aov_names()
            film.prepare(names)
            lut = sampler._table_call(load_lut, sampler.table)
            key = [int(sampler.base_seed), seed, 0xADA]
            # 1. two independent pilot halves A, B: uniform film sets of S0 / 2 each, traced
            #    in one wavefront and splatted unweighted (each half's intensity is constant)
            counts0, img_ab = self._pilot(scene, sensor, sampler, seed, key, lut, w, h, h0,
                                          spp)
            iw = 4 if mi.has_flag(film.flags(), mi.FilmFlags.Alpha) else 3   # weight channel
            sums = [np.concatenate([t[..., :3], t[..., -3:], t[..., iw:iw + 1]], -1)
                    for t in img_ab]

            def density(sums):                 # the adaptive intensity a pilot asks for
                v = smooth(error_weight(*pilot_moments(sums), self.metric), self.smoothing)
                return allocate(v, float(s0), float(s1), self.floor)

            lam = density(sums[0] + sums[1])                    # both halves: the pass
            lam_ab = [density(t) for t in sums]                 # each alone: MIS weights
            # 2. the adaptive pass (intensity lam), each sample splatted with 1 / lam
            lam_px, pos1, pix1, rank1, cnt1 = self._adaptive_points(lam, w, h, s1, lut,
                                                                    key + [2])
            img_y = self._trace(scene, sensor, sampler, seed, pos1, pix1, rank1, cnt1,
                                (s0 + lam_px).take(pix1), 2, (1.0 / lam_px).take(pix1),
                                channels=len(names) + iw)
            # 3. one film: per pixel m_A A / (S0 / 2) + m_B B / (S0 / 2) + m_Y Y, with
            #    m_A = S0/2 / (S0 + lam_B) (B's pilot only), m_B alike, m_Y = 1 - m_A - m_B
            m_a = (h0 / (s0 + lam_ab[1]))[..., None]
            m_b = (h0 / (s0 + lam_ab[0]))[..., None]
            img = (m_a / h0) * img_ab[0][..., :-3] + (m_b / h0) * img_ab[1][..., :-3] + \
                (1.0 - m_a - m_b) * img_y
            dens = (s0 + lam)[..., None] * img[..., iw:iw + 1]   # develops to S0 + lam
            film.put_block(mi.ImageBlock(mi.TensorXf(np.concatenate([img, dens], -1)
                                                     .astype(np.float32)),
                                         film.crop_offset(), film.rfilter()))
            self.last = (int(counts0.sum()), len(pos1))
            self.density = s0 + lam
            self.counts = (counts0.reshape(h, w),
                           np.bincount(pix1, minlength=w * h).reshape(h, w))
            mi.Log(mi.LogLevel.Info, f"{PLUGIN}: pilot {self.last[0]} samples ({s0} spp), "
                                     f"adaptive {self.last[1]} samples ({s1} spp expected)")
            return film.develop() if develop else None

        def _pilot(self, scene, sensor, sampler, seed, key, lut, w, h, spw, spp):
            """Both pilot halves (independent uniform film sets of ``spw`` samples a pixel,
            A's lanes then B's, each sorted by pixel), traced in one wavefront and splatted
            with weight 1: (counts per pixel, [A's, B's (H, W, C + 3) images: the film's
            channels but the density, then the squares of RGB])."""
            from trihex.plugins.film import film_set
            film = sensor.film()
            sets = [film_set(w, h, spw, key + [k], lut) for k in (0, 1)]
            sizes = [fs.count for fs in sets]
            n = sum(sizes)
            # every lane's column, filled in place (32-bit: no concatenated copies)
            pos = np.empty((n, 2), np.float32)
            pix, rank, cnt, half = (np.empty(n, np.uint32) for _ in range(4))
            counts = np.zeros(w * h, np.int64)
            for k, fs in enumerate(sets):
                a = sizes[0] * k
                b = a + fs.count
                n_k = fs.counts()
                counts += n_k
                pix[a:b] = fs.pixels_of_points()
                # the lanes' film points (``FilmSet.lane_points``) in float32, the precision
                # they are traced in: cell (frac) plus a uniform jitter, 1/256 pixel
                p = pos[a:b]
                p[...] = np.random.default_rng(key + [k, 1]).random((fs.count, 2), np.float32)
                p += fs.frac
                p *= np.float32(1 / 256)
                qy, qx = np.divmod(pix[a:b], np.uint32(w))
                p[:, 0] += qx
                p[:, 1] += qy
                first = np.repeat(fs.start[:-1].astype(np.uint32), n_k)
                np.subtract(np.arange(fs.count, dtype=np.uint32), first, out=rank[a:b])
                cnt[a:b] = np.repeat(n_k.astype(np.uint32), n_k)
                half[a:b] = k
            del sets
            # one block: half A in rows 0 .. H - 1, B below it past a gap that the filter's
            # footprint cannot cross (one splat a sample, whichever its half)
            gap = 2 * int(np.ceil(film.rfilter().radius())) + 1
            iw = 4 if mi.has_flag(film.flags(), mi.FilmFlags.Alpha) else 3
            n_ch = iw + len(self.aov_names()) + 3
            t = self._trace(scene, sensor, sampler, seed, pos, pix, rank, cnt, spp, half, 1.0,
                            channels=n_ch, group=half * np.uint32(w * h) + pix,
                            shift=(half, h + gap))
            return counts, [t[:h], t[h + gap:]]

        def _adaptive_points(self, lam1, w, h, s1, lut, key):
            """The adaptive pass's intensity per pixel ((H W,), samples per pixel area: the
            density is constant over a pixel) and its points (pixel units), pixel, rank and
            count, sorted by pixel."""
            from trihex.runtime.adaptive_exact import ExactSampler
            from trihex.runtime.density import from_image
            side = max(w, h)
            img = np.zeros((side, side))
            img[:h, :w] = lam1
            backend = "cuda" if mi.variant().startswith("cuda") else "llvm"
            plan = ExactSampler(float(s1) * w * h, from_image(img, "density"), lut,
                                backend=backend)
            xy = plan.sample_sets(1, seed=np.random.default_rng(key), by_score=False)[0]
            xy *= side
            pixel = np.minimum(xy[:, 1].astype(np.int64), h - 1) * w
            pixel += np.minimum(xy[:, 0].astype(np.int64), w - 1)
            order, rank, count = lanes_of(pixel, w * h)
            # exact, capped as the plan's, read at the pixel centres
            g = np.stack(np.meshgrid(np.arange(w) + 0.5, np.arange(h) + 0.5), -1).reshape(-1, 2)
            lam_px = plan.intensity(g / side) / (side * side)
            return lam_px, xy.take(order, axis=0), pixel.take(order), rank, count

        def _trace(self, scene, sensor, sampler, seed, pos, pixel, rank, count, lam, epoch,
                   weight, channels, group=None, shift=None):
            """``camera.trace`` of film points sorted by pixel, in wavefronts of whole pixels
            (a pixel's stratified set in one wavefront), each sample splatted in the same
            kernel with ``weight`` (``lam``: the local spp) through the film's filter into a
            block of the film's ``channels`` but the density, plus RGB squared if
            ``shift`` = (rows, offset) moves the lanes with rows = 1 down by ``offset``
            (the pilot's half B). Returns the block as an (H', W, C') array."""
            film = sensor.film()
            w, h = (int(v) for v in film.crop_size())
            lam = np.broadcast_to(np.asarray(lam, np.float64), (len(pos),))
            weight = np.broadcast_to(np.asarray(weight, np.float32), (len(pos),))
            rows = h if shift is None else h + shift[1]
            # a power-of-two channel count: Mitsuba's LLVM splat of 5, 6 or 7 channels costs
            # 3-4x that of 4 or 8 (docs/results.md); the padding channels stay zero
            padded = 1 << (channels - 1).bit_length()
            block = mi.ImageBlock([w, rows], film.crop_offset(), padded, film.rfilter())
            zeros = (mi.Float(0.0),) * (padded - channels)
            group = pixel if group is None else group
            for a, b in chunks(group):
                ep = epoch if np.isscalar(epoch) else epoch[a:b]
                sampler.seed_points(seed, pixel[a:b], rank[a:b], count[a:b], ep)
                p = camera.points(mi, pos[a:b])
                cols = camera.trace(mi, dr, scene, sensor, sampler, self.nested, p, lam[a:b],
                                    evaluate=False)
                extra = ()
                if shift is not None:
                    down = camera.jit_array(mi.Float, shift[0][a:b], np.float32)
                    p = p + mi.Vector2f(0.0, down * float(shift[1]))
                    extra = tuple(c * c for c in cols[:3])
                camera.splat(mi, block, film, p, cols, weight[a:b], extra=extra + zeros)
                dr.eval(block.tensor())
            sampler.seed(0, 1)          # drop the per-lane state (as mi.render does)
            return block.tensor().numpy()[..., :channels].astype(np.float64)

        def sample(self, scene, sampler, ray, medium=None, active=True):
            return self.nested.sample(scene, sampler, ray, medium, active)

        def to_string(self) -> str:
            last = (f", last render: pilot {self.last[0]} samples, adaptive {self.last[1]}"
                    if self.last else "")
            return (f"TrihexAdaptive[pilot={self.pilot}, metric='{self.metric}', "
                    f"floor={self.floor}, smoothing={self.smoothing}{last},\n"
                    f"  nested={self.nested}]")

    return TrihexAdaptive


def register(variant: str | None = None) -> None:
    """Register ``trihex_adaptive`` with Mitsuba for ``variant`` (default: the active one)."""
    from trihex.plugins.registry import register_plugin
    register_plugin("integrator", PLUGIN, make_integrator_class, variant)
