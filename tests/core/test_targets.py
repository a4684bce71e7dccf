"""General-noise targets: parsing, realizability, spectrum <-> PCF, and the pair-force engine."""
import numpy as np
import pytest

from trihex.analysis import spectrum as sp
from trihex.analysis.pairforce import PcfEnergy, _torus_pairs, optimize_torus
from trihex.analysis.targets import (STEP_LIMIT, TargetError, parse_target, pcf_from_power,
                            power_from_pcf)


def test_step_closed_form_matches_numerical_hankel():
    t = parse_target("step:nu0=0.45")
    assert t.g[0] == pytest.approx(1 - np.pi * 0.45 ** 2, abs=1e-12)
    g = pcf_from_power(t.nu, t.power)
    sel = t.s <= 8
    assert np.abs(g - t.g)[sel].max() < 0.01
    p = power_from_pcf(t.s, t.g, nu=np.array([0.2, 0.3, 0.7, 1.0, 1.5]))
    assert np.abs(p - [0, 0, 1, 1, 1]).max() < 0.05


def test_packing_limit_and_bad_specs_are_clear_errors(tmp_path):
    assert STEP_LIMIT == pytest.approx(0.5642, abs=1e-4)
    parse_target(f"step:nu0={STEP_LIMIT - 1e-6}")
    cases = {f"step:nu0={STEP_LIMIT + 0.01}": "packing limit",
             "step:nu0=-1": "outside", "step:foo=1": "unknown parameter",
             "step:nu0=abc": "not a number", "noise": "unknown target",
             "peak:nu0=0.45,height=0.5": "height", "aniso:ratio=9": "ratio",
             "radial:": "needs a file", f"radial:{tmp_path}/none.csv": "not found"}
    for spec, words in cases.items():
        with pytest.raises(TargetError, match=words):
            parse_target(spec)


def _csv(path, rows, header="nu,P"):
    path.write_text(header + "\n" + "\n".join(",".join(map(str, r)) for r in rows) + "\n")
    return path


def test_radial_csv_validation(tmp_path):
    good = [(0, 0), (0.3, 0.2), (0.6, 0.9), (1.0, 1.0), (1.5, 1.0)]
    t = parse_target(f"radial:{_csv(tmp_path / 'good.csv', good)}")
    assert t.name == "good" and t.power_at(np.array([0.3]))[0] == pytest.approx(0.2)
    bad = {"neg.csv": ([(0, 0), (0.3, -0.2), (0.6, 1), (1.2, 1)], "negative power"),
           "order.csv": ([(0, 0), (0.6, 0.2), (0.3, 1), (1.2, 1)], "strictly increasing"),
           "short.csv": ([(0, 0), (1.2, 1)], "at least 4 rows"),
           "nan.csv": ([(0, 0), (0.3, "nan"), (0.6, 1), (1.2, 1)], "NaN"),
           "text.csv": ([(0, 0), (0.3, "x"), (0.6, 1), (1.2, 1)], "line 3"),
           "low.csv": ([(0, 0), (0.2, 0.1), (0.4, 0.5), (0.6, 1)], "reach nu >= 1"),
           # zero power far beyond the packing limit: g < 0 near r = 0
           "dense.csv": ([(0, 0), (0.8, 0), (0.81, 1), (1.5, 1)], "not realizable")}
    for name, (rows, words) in bad.items():
        with pytest.raises(TargetError, match=words):
            parse_target(f"radial:{_csv(tmp_path / name, rows)}")


def test_pcf_and_points_targets(tmp_path):
    step = parse_target("step:nu0=0.4")
    s = np.linspace(0, 8, 400)
    f = _csv(tmp_path / "g.csv", list(zip(s, step.pcf_at(s))), header="r,g")
    t = parse_target(f"pcf:{f}")
    assert np.abs(t.power_at(np.array([0.15, 0.3])) - 0).max() < 0.08
    assert np.abs(t.power_at(np.array([0.8, 1.5])) - 1).max() < 0.08
    n = 32
    gx, gy = np.meshgrid(np.arange(n), np.arange(n))
    jit = (np.stack([gx.ravel(), gy.ravel()], -1) + np.random.default_rng(0).random((n * n, 2))) / n
    np.save(tmp_path / "jit.npy", jit)
    t = parse_target(f"points:{tmp_path / 'jit.npy'}")
    assert t.power_at(np.array([0.1]))[0] < 0.3 and t.power_at(np.array([2.0]))[0] > 0.7
    np.save(tmp_path / "bad.npy", jit * 2)
    with pytest.raises(TargetError, match=r"\[0, 1\)"):
        parse_target(f"points:{tmp_path / 'bad.npy'}")


def test_aniso_matrix_is_area_preserving_and_stretches_the_target():
    t = parse_target("aniso:ratio=2,angle=0,nu0=0.4")
    assert np.linalg.det(t.matrix) == pytest.approx(1.0)
    k = np.array([0.0, 3.0, 5.0, 7.0])
    p = t.power_2d(k, k, 100.0)                 # nu = |B^-T k| / 10, B = diag(sqrt 2, 1/sqrt 2)
    # along x frequencies shrink by sqrt(2), along y they grow: the zero region is an ellipse
    assert p[2, 0] == 0 and p[0, 2] == 1


def test_pair_gradient_matches_finite_differences():
    eng = PcfEnergy(parse_target("step:nu0=0.45"))
    n = 400
    side = np.sqrt(n)
    rng = np.random.default_rng(1)
    w = rng.random((n, 2)) * side

    def energy(x):
        i, j = _torus_pairs(np.mod(x, side), side, 5.0)
        d = x[i] - x[j]
        d -= side * np.round(d / side)
        return eng.pair_gradient(d, i, j, np.full(len(i), 2.0), n, n)

    _, grad = energy(w)
    v = rng.normal(size=w.shape)
    h = 0.003
    fd = (energy(w + h * v)[0] - energy(w - h * v)[0]) / (2 * h)
    assert fd == pytest.approx((grad * v).sum(), rel=0.05)


def test_torus_optimizer_reaches_a_step_target():
    target = parse_target("step:nu0=0.45")
    white = np.random.default_rng(0).random((1024, 2))
    pts, hist = optimize_torus(white, target, iterations=150)
    assert hist[-1] < 0.1 * hist[0]
    spec = sp.periodogram([pts], nu_max=1.5)
    assert sp.band_power(spec, 0.15, 0.4) < 0.25          # white noise: 1
    assert 0.8 < sp.band_power(spec, 0.6, 1.5) < 1.2
    assert pts.min() >= 0 and pts.max() < 1


def test_committed_target_tables_follow_their_targets(tmp_path):
    """The committed step / ramp tables: spectrum closer to their own target than blue noise,
    a figure and CSV from the targets study, and a clear error for a table without target."""
    from trihex.sampling import sample
    from trihex.studies.targets import fidelity_study, rms_deviation, table_target
    from trihex.tablefile import TableError
    for name in ("step", "ramp"):
        target = table_target(name)
        own = sp.periodogram([sample(1024, seed=s, table=name) for s in range(4)], nu_max=2.2)
        blue = sp.periodogram([sample(1024, seed=s, table="blue-type") for s in range(4)],
                              nu_max=2.2)
        assert rms_deviation(own, target) < 0.8 * rms_deviation(blue, target)
    rows = fidelity_study(tmp_path, tables=("step",), n=256, seeds=2, optimizer_seeds=1,
                          iterations=10, progress=False)
    assert np.isfinite(rows[0]["ratio"]) and rows[0]["target"] == "step:nu0=0.45"
    assert (tmp_path / "targets.png").stat().st_size > 0 and (tmp_path / "targets.csv").exists()
    with pytest.raises(TableError, match="no target curve"):
        table_target("blue")
