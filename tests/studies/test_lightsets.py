"""``trihex study lightsets``: light-sample sets scored against closed forms."""
import csv

import numpy as np
import pytest

from trihex.studies.lightsets import fibonacci_normals, irradiance, lightset_study


def test01_normals_are_unit_and_balanced():
    n = fibonacci_normals(32)
    assert np.allclose(np.linalg.norm(n, axis=1), 1)
    assert np.abs(n.mean(axis=0)).max() < 0.05


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    out = tmp_path_factory.mktemp("lightsets")
    rows = lightset_study(out, maps=("constant",), spps=(16,), sets=256,
                          methods=("independent", "multijitter", "trihex", "trihex_envmap"),
                          progress=False)
    return out, {r["method"]: r["rel_mse"] for r in rows}


def test02_constant_map_irradiance_is_pi(study):
    """E(n) = pi for unit radiance: the quadrature behind every error."""
    import mitsuba as mi
    out, _ = study
    env = mi.load_dict({"type": "envmap", "filename": str(out / "constant.exr")})
    assert np.allclose(irradiance(mi, env, fibonacci_normals(8), k=256), np.pi, rtol=1e-3)


def test03_independent_matches_closed_form(study):
    """iid uniform directions: Var cos+ = 1/6 - 1/16, so relative MSE = 5 / (3 S)."""
    _, mse = study
    assert mse["independent"] == pytest.approx(5 / (3 * 16), rel=0.2)


def test04_structured_sets_beat_iid_and_files_are_written(study):
    out, mse = study
    for m in ("multijitter", "trihex", "trihex_envmap"):
        assert mse[m] < 0.5 * mse["independent"], m
    with open(out / "lightsets.csv") as f:
        assert len(list(csv.DictReader(f))) == 4
    assert (out / "lightsets.png").stat().st_size > 10_000
