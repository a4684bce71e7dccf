"""The trihex command line: outputs and one-line errors with exit code 2."""

import numpy as np
import pytest

from helpers import one_line_error, run


def test01_centroids_writes_npy(tmp_path):
    out = tmp_path / "c.npy"
    res = run("centroids", "--tiling", "irregular-trihex", "-n", "1000", "--seed", "2", "--out", str(out))
    assert res.returncode == 0, res.stderr
    pts = np.load(out)
    assert pts.dtype == np.float64 and pts.shape[1] == 2 and abs(len(pts) - 1000) < 60


@pytest.mark.parametrize("args", [
    ["--tiling", "penrose", "-n", "100"],
    ["--tiling", "trihex", "-n", "0"],
    ["--tiling", "trihex", "-n", "-3"],
    ["--tiling", "trihex", "-n", "abc"],
])
def test02_bad_arguments(tmp_path, args):
    out = tmp_path / "c.npy"
    one_line_error(run("centroids", *args, "--out", str(out)))
    assert not out.exists()


def test03_unwritable_output(tmp_path):
    res = run("centroids", "--tiling", "trihex", "-n", "100", "--out", str(tmp_path / "no" / "c.npy"))
    one_line_error(res)
    assert "does not exist" in res.stderr


def test04_table_errors(tmp_path):
    out = tmp_path / "c.npy"
    res = run("centroids", "--tiling", "trihex", "-n", "100", "--table", str(tmp_path / "x.npz"),
              "--out", str(out))
    one_line_error(res)
    assert "not found" in res.stderr
    bad = tmp_path / "bad.npz"
    bad.write_bytes(b"PK\x03\x04 this is not a table")
    res = run("centroids", "--tiling", "trihex", "-n", "100", "--table", str(bad), "--out", str(out))
    one_line_error(res)
    assert "corrupt" in res.stderr and not out.exists()


def test05_spectrum_figure_and_csv(tmp_path):
    rng = np.random.default_rng(0)
    for i in range(2):
        np.save(tmp_path / f"p{i}.npy", rng.random((500, 2)))
    res = run("spectrum", str(tmp_path / "p0.npy"), str(tmp_path / "p1.npy"),
              "--out", str(tmp_path / "s.png"), "--csv", str(tmp_path / "s.csv"))
    assert res.returncode == 0, res.stderr
    assert (tmp_path / "s.png").stat().st_size > 10000
    rows = (tmp_path / "s.csv").read_text().splitlines()
    assert rows[0] == "nu,power,anisotropy_db" and len(rows) > 20


def test06_spectrum_bad_inputs(tmp_path):
    np.save(tmp_path / "bad.npy", np.zeros((10, 3)))
    one_line_error(run("spectrum", str(tmp_path / "bad.npy"), "--out", str(tmp_path / "s.png")))
    one_line_error(run("spectrum", str(tmp_path / "none.npy"), "--out", str(tmp_path / "s.png")))
    np.save(tmp_path / "out.npy", np.full((10, 2), 1.5))
    one_line_error(run("spectrum", str(tmp_path / "out.npy"), "--out", str(tmp_path / "s.png")))
    assert not (tmp_path / "s.png").exists()


def test07_help_texts():
    for cmd in ([], ["centroids"], ["spectrum"], ["fig2"], ["build"]):
        res = run(*cmd, "--help")
        assert res.returncode == 0 and "usage" in res.stdout.lower(), cmd


def test08_sample_uniform_and_adaptive(tmp_path):
    out = tmp_path / "s.npy"
    res = run("sample", "-n", "777", "--seed", "3", "--out", str(out))
    assert res.returncode == 0, res.stderr
    assert np.load(out).shape == (777, 2)
    np.save(tmp_path / "d.npy", np.outer(np.ones(8), np.arange(16.0)))
    res = run("sample", "-n", "2000", "--density", str(tmp_path / "d.npy"), "--out", str(out))
    assert res.returncode == 0, res.stderr
    p = np.load(out)
    assert abs(len(p) - 2000) < 100 and p[:, 0].mean() > 0.6


def test09_sample_bad_density(tmp_path):
    np.save(tmp_path / "neg.npy", -np.ones((4, 4)))
    out = tmp_path / "s.npy"
    res = run("sample", "-n", "100", "--density", str(tmp_path / "neg.npy"), "--out", str(out))
    one_line_error(res)
    assert "16 negative" in res.stderr or "negative 16" in res.stderr
    assert not out.exists()
    one_line_error(run("sample", "-n", "100", "--table", str(tmp_path / "no.npz"), "--out", str(out)))
