"""Mitsuba's own sampler tests, adapted to 'trihex'.

Sources: mitsuba-renderer/mitsuba3 at commit b45b0a930, ``src/samplers/tests/utils.py``,
``test_multijitter.py`` (1024 spp), ``test_orthogonal.py`` (1369 spp) and
``test_sampler.py`` (Python samplers). Upstream runs the scalar checks in scalar variants and
the wavefront, JIT-seed, loop and construction tests in vectorised variants only; here the
``scalar`` and ``llvm`` fixtures play those parts.

By design: upstream's 2D check (16x16 histogram within atol=0.5 of spp/256) demands exact
stratification of every cell, which multijitter has and a blue-noise set does not (it is not a
grid). It is replaced by a bound on the variance of the 2D cell counts: below a quarter of
the variance m (1 - 1/C) expected of independent samples (C cells, mean m per cell).
Independent sampling fails it (its variance is about m (1 - 1/C)); trihex sets, whose points
repel, pass (at 1024 spp and 16x16 cells, over 50 seeds: trihex 0.44-0.68, independent
3.1-4.5, against the bound 1.0).
"""
from __future__ import annotations

import numpy as np
import pytest

mi = pytest.importorskip("mitsuba")
import drjit as dr  # noqa: E402

from helpers import llvm_only  # noqa: E402

pytestmark = pytest.mark.filterwarnings("ignore::UserWarning")


def _load(spp: int, dims: str = "trihex"):
    """The trihex sampler; ``dims`` 'trihex' puts trihex sets in every dimension (upstream's
    checks draw next_1d before next_2d, so with 'cmj' the 2D draws would be multijitter's)."""
    return mi.load_dict({"type": "trihex", "sample_count": spp, "dims": dims})


def _histograms_scalar(sampler, res: int) -> tuple[np.ndarray, np.ndarray]:
    """utils.py::check_uniform_scalar_sampler's histograms: seed(0), spp draws of next_1d and
    next_2d with advance() between them."""
    sampler.seed(0)
    spp = sampler.sample_count()
    hist_1d, hist_2d = np.zeros(res), np.zeros((res, res))
    for _ in range(spp):
        hist_1d[int(sampler.next_1d() * res)] += 1
        v = sampler.next_2d()
        hist_2d[int(v.x * res), int(v.y * res)] += 1
        sampler.advance()
    return hist_1d, hist_2d


def _histograms_wavefront(sampler, res: int) -> tuple[np.ndarray, np.ndarray]:
    """utils.py::check_uniform_wavefront_sampler's histograms: one wavefront of spp lanes."""
    spp = sampler.sample_count()
    sampler.set_samples_per_wavefront(spp)
    sampler.seed(0, spp)
    hist_1d = dr.zeros(mi.UInt32, res)
    hist_2d = dr.zeros(mi.UInt32, res * res)
    v_1d = dr.clip(sampler.next_1d() * res, 0, res)
    dr.scatter_reduce(dr.ReduceOp.Add, hist_1d, mi.UInt32(1), mi.UInt32(v_1d))
    v_2d = mi.Vector2u(dr.clip(sampler.next_2d() * res, 0, res))
    dr.scatter_reduce(dr.ReduceOp.Add, hist_2d, mi.UInt32(1), mi.UInt32(v_2d.x * res + v_2d.y))
    return np.array(hist_1d, dtype=float), np.array(hist_2d, dtype=float).reshape(res, res)


def _blue_noise_bound(hist_2d: np.ndarray) -> float:
    """A quarter of the cell-count variance expected of independent samples (module docs)."""
    cells = hist_2d.size
    return 0.25 * hist_2d.sum() / cells * (1 - 1 / cells)


def _check_uniform(hist_1d, hist_2d, atol: float, independent_2d: np.ndarray | None = None):
    """Upstream's 1D check as is; the 2D check by the variance bound (module docs), which
    ``independent_2d`` (Mitsuba's independent sampler, same draws) must fail."""
    spp = hist_1d.sum()
    assert np.allclose(hist_1d, spp / hist_1d.size, atol=atol)
    assert hist_2d.sum() == spp
    assert hist_2d.var() < _blue_noise_bound(hist_2d)
    if independent_2d is not None:
        assert independent_2d.var() > _blue_noise_bound(independent_2d)


def test01_uniform_scalar_1024(scalar):
    """test_multijitter.py::test01_multijitter_scalar (b45b0a930) via
    utils.py::check_uniform_scalar_sampler (res=16, atol=0.5): 1D as upstream, 2D by the
    variance bound (by design, module docs)."""
    h1, h2 = _histograms_scalar(_load(1024), 16)
    ind = _histograms_scalar(mi.load_dict({"type": "independent", "sample_count": 1024}), 16)
    _check_uniform(h1, h2, atol=0.5, independent_2d=ind[1])


@llvm_only
def test02_uniform_wavefront_1024(llvm):
    """test_multijitter.py::test02_multijitter_wavefront (b45b0a930) via
    utils.py::check_uniform_wavefront_sampler (res=16, atol=0.5): 1D as upstream, 2D by the
    variance bound (by design, module docs)."""
    h1, h2 = _histograms_wavefront(_load(1024), 16)
    ind = _histograms_wavefront(mi.load_dict({"type": "independent", "sample_count": 1024}),
                                16)
    _check_uniform(h1, h2, atol=0.5, independent_2d=ind[1])


def test01b_cmj_dimensions_as_multijitter_scalar(scalar):
    """dims = 'cmj': the later dimensions pass upstream's multijitter check as it is
    (test_multijitter.py::test01_multijitter_scalar, res=16, atol=0.5 on both histograms)."""
    h1, h2 = _histograms_scalar(_load(1024, "cmj"), 16)
    assert np.allclose(h1, 1024 / 16, atol=0.5) and np.allclose(h2, 1024 / 256, atol=0.5)


@llvm_only
def test02b_cmj_dimensions_as_multijitter_wavefront(llvm):
    """The same for a wavefront (test02_multijitter_wavefront, res=16, atol=0.5)."""
    h1, h2 = _histograms_wavefront(_load(1024, "cmj"), 16)
    assert np.allclose(h1, 1024 / 16, atol=0.5) and np.allclose(h2, 1024 / 256, atol=0.5)


def test03_uniform_scalar_1369(scalar):
    """test_orthogonal.py::test01_orthogonal_scalar (b45b0a930): res=4, atol=4.0 on both
    histograms as upstream. The 2D atol is not guaranteed by design (seed 0 deviates by 3.6;
    over 50 seeds up to 5.6, and multijitter itself up to 5.4), so the variance bound is
    checked as well."""
    h1, h2 = _histograms_scalar(_load(1369), 4)
    assert np.allclose(h2, 1369 / 16, atol=4.0)
    _check_uniform(h1, h2, atol=4.0)


@llvm_only
def test04_uniform_wavefront_1369(llvm):
    """test_orthogonal.py::test02_orthogonal_wavefront (b45b0a930): res=16, atol=4.0 on both
    histograms as upstream (over 50 seeds the 2D deviation stays below 3.4), and the variance
    bound."""
    h1, h2 = _histograms_wavefront(_load(1369), 16)
    assert np.allclose(h2, 1369 / 256, atol=4.0)
    _check_uniform(h1, h2, atol=4.0)


def _check_deep_copy_scalar(sampler1) -> None:
    """utils.py::check_deep_copy_sampler_scalar, as upstream."""
    sampler1.seed(0)
    assert sampler1.wavefront_size() == 1
    for _ in range(5):
        sampler1.next_1d()
        sampler1.next_2d()
    sampler2 = sampler1.clone()
    for _ in range(10):
        assert dr.all(sampler1.next_1d() == sampler2.next_1d())
        assert dr.all(sampler1.next_2d() == sampler2.next_2d())


def _check_deep_copy_wavefront(sampler1, factor: int) -> None:
    """utils.py::check_deep_copy_sampler_wavefront, as upstream: a wavefront of spp/factor
    lanes (one pixel, spp/factor samples per pass) with advance() between draws."""
    spp = sampler1.sample_count()
    sampler1.set_samples_per_wavefront(spp // factor)
    sampler1.seed(0, spp // factor)
    assert sampler1.wavefront_size() == spp // factor
    for _ in range(5):
        sampler1.next_1d()
        sampler1.advance()
        sampler1.next_2d()
    sampler2 = sampler1.clone()
    for _ in range(10):
        assert dr.all(sampler1.next_1d() == sampler2.next_1d())
        assert dr.all(sampler1.next_2d() == sampler2.next_2d(), axis=None)


@pytest.mark.parametrize("spp", [1024, 1369])
def test05_copy_sampler_scalar(scalar, spp):
    """test_multijitter.py / test_orthogonal.py::test03_copy_sampler_scalar (b45b0a930)."""
    _check_deep_copy_scalar(_load(spp))


@llvm_only
@pytest.mark.parametrize("spp,factor", [(1024, 16), (1369, 37)])
def test06_copy_sampler_wavefront(llvm, spp, factor):
    """test_multijitter.py / test_orthogonal.py::test04_copy_sampler_wavefront (b45b0a930),
    factor=16 at 1024 spp and factor=37 at 1369 spp."""
    _check_deep_copy_wavefront(_load(spp), factor)


@llvm_only
def test07_jit_seed(llvm):
    """test_multijitter.py / test_orthogonal.py::test05_jit_seed (b45b0a930; upstream loads
    'independent' there) with utils.py::check_sampler_kernel_hash_wavefront: seeding leaves
    the seed variable untouched and re-seeding does not recompile."""
    sampler = mi.load_dict({"type": "trihex"})
    seed = mi.UInt(0)
    state_before = seed.state
    sampler.seed(seed, 64)
    assert seed.state == state_before
    with dr.scoped_set_flag(dr.JitFlag.KernelHistory, True):
        kernel_hash = None
        for i in range(4):
            sampler.seed(mi.UInt(i), 64)
            dr.eval(sampler.next_1d())
            history = dr.kernel_history([dr.KernelType.JIT])
            if kernel_hash is None:
                kernel_hash = history[-1]["hash"]
            else:
                assert kernel_hash == history[-1]["hash"]


@dr.syntax
def _sample_loop(sampler):
    """test_sampler.py::test05_loop's loop (the function needs module scope for dr.syntax)."""
    i = mi.UInt32(0)
    sum_val = mi.Float(0.0)
    while i < 20:
        value = sampler.next_1d()
        sum_val += value
        i += 1
    return sum_val


@llvm_only
def test08_loop(llvm):
    """test_sampler.py::test05_loop (b45b0a930): 20 next_1d calls in a symbolic @dr.syntax
    while loop, seed(0, 1), 25 spp. Upstream's expected sum (9.0) is its increment sampler's;
    here the loop must give the sum of 20 next_1d calls drawn eagerly (the dimension counter
    is loop state, else every iteration would repeat dimension 0)."""
    sampler = mi.load_dict({"type": "trihex", "sample_count": 25})
    sampler.seed(0, 1)
    total = _sample_loop(sampler)
    sampler.seed(0, 1)
    values = [float(sampler.next_1d()[0]) for _ in range(20)]
    assert dr.allclose(total, sum(values))
    assert len(set(values)) == 20


@llvm_only
def test09_construct(llvm):
    """test_sampler.py::test01_construct (b45b0a930), as upstream."""
    sampler = mi.load_dict({"type": "trihex", "sample_count": 10})
    assert sampler is not None
    assert sampler.sample_count() == 10


@llvm_only
def test10_xml_configuration(llvm):
    """test_sampler.py::test12_xml_configuration (b45b0a930), as upstream."""
    sampler = mi.load_string("""
    <sampler type="trihex" version="3.0.0">
        <integer name="sample_count" value="16"/>
    </sampler>
    """)
    assert sampler is not None
    assert sampler.sample_count() == 16
