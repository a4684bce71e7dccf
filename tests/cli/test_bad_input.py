"""Bad input to every CLI command: one stderr line naming the problem, exit code 2, no output.

Each case is (argv, fragment of the message); ``{d}`` is a folder of bad inputs, ``{o}`` the
case's own (empty) working and output folder. The cases run once per module in a few
parallel batches (``workmeter.py``: one process imports the command line, each case runs in
a fork of it). Each must fail before any real work: no render, point set, bank or table
build, and a bounded peak resident memory (a bound on work, not on time, so a loaded
machine cannot fail it). A bug (any other exception) must keep its traceback.
"""
from __future__ import annotations

import argparse
import os
import json
import subprocess
import sys
import tempfile
from concurrent.futures import ThreadPoolExecutor
from types import SimpleNamespace
from pathlib import Path

import numpy as np
import pytest

import trihex
import trihex.runtime.tiling as tiling
import trihex.sampling as sampling
from helpers import one_line_error, run
from trihex.cli import args, commands, study
from trihex.cli.main import main
from trihex.errors import TrihexError
from trihex.resources import resolve_table, scenes_dir, table_names
from trihex.tablefile import load_table, save_table

OVER = str(2 ** 28 + 1)
NAMES = "available tables: " + ", ".join(table_names())
MAX_BYTES = 1 << 30             # peak resident memory of a failing case (Mitsuba: ~200 MB)
METER = Path(__file__).with_name("workmeter.py")

CASES = [
    # render
    (["render", "{d}/none.xml"], "scene file {d}/none.xml not found"),
    (["render", "{d}/adir"], "is a directory; give a Mitsuba .xml file"),
    (["render", "{d}/broken.xml"], "cannot parse scene"),
    (["render", "{d}/notscene.xml"], "is not a Mitsuba scene"),
    (["render", "{d}/ok.xml", "--spp", "0"], "must be a positive integer, got 0"),
    (["render", "{d}/ok.xml", "--spp", "2000000"], "--spp must be in [1, 1048576]"),
    (["render", "{d}/nosensor.xml"], "has no sensor"),
    (["render", "{d}/two.xml"], "has 2 sensors (0, 1 (id 'b')); choose one with --sensor"),
    (["render", "{d}/two.xml", "--sensor", "c"], "none is 'c'"),
    (["render", "{d}/ok.xml", "--sampler", "bogus"], "unknown sampler 'bogus'"),
    (["render", "{d}/ok.xml", "-o", "{o}/no/x.exr"], "does not exist"),
    (["render", "{d}/ok.xml", "-o", "{d}/adir"], "must be an .exr file"),
    (["render", "{d}/ok.xml", "-o", "{o}/x.png"], "must be an .exr file"),
    (["render", "{d}/ok.xml", "-D", "spp"], "-D expects name=value, got 'spp'"),
    (["render", "{d}/ok.xml", "-D", "nosuch=1"], "has no $nosuch parameter"),
    (["render", "{d}/ok.xml", "-D", "spp=abc", "-o", "{o}/x.exr"],
     'could not parse integer value "abc"'),
    (["render", "{d}/badplugin.xml", "-o", "{o}/x.exr"], 'Plugin "nosuchshape" not found'),
    (["render", "{d}/ok.xml", "--variant", "nosuch"], "Mitsuba variant 'nosuch' is unavailable"),
    (["render", "{d}/ok.xml", "--adaptive"],
     "--adaptive needs a reconstruction filter other than the box"),
    (["render", "{d}/ok.xml", "--adaptive", "--sampler", "multijitter"],
     "it needs --sampler trihex (got 'multijitter')"),
    (["render", "{d}/ok.xml", "--adaptive", "-D", "filter=gaussian", "--spp", "4", "-o",
      "{o}/x.exr"], "trihex_adaptive: a budget of 4 spp leaves a pilot of 4 spp and 0"),
    (["render", "{d}/ok.xml", "--adaptive", "-D", "filter=gaussian", "--spp", "8",
      "--passes", "2", "-o", "{o}/x.exr"],
     "trihex_adaptive: a budget of 4 spp leaves a pilot of 4 spp and 0"),
    (["render", "{d}/ok.xml", "--res", "64"], "--res expects WxH"),
    (["render", "{d}/ok.xml", "--mode", "bogus"], "unknown --mode 'bogus'"),
    (["render", "{d}/ok.xml", "--sampler", "multijitter", "--mode", "film"],
     "it needs --sampler trihex"),
    (["render", "{d}/ok.xml", "--dims", "sobol"], "unknown --dims 'sobol'; valid: cmj, trihex"),
    (["render", "{d}/ok.xml", "--passes", "3", "--spp", "16", "-o", "{o}/x.exr"],
     "--passes 3 does not divide the 16 samples per pixel"),
    # sample
    (["sample", "-n", "0", "--out", "{o}/s.npy"], "must be a positive integer, got 0"),
    (["sample", "-n", "ten", "--out", "{o}/s.npy"], "expected a positive integer, got 'ten'"),
    (["sample", "-n", OVER, "--out", "{o}/s.npy"], f"n = {OVER} exceeds the limit of 268435456"),
    (["sample", "-n", "100", "--table", "nosuch", "--out", "{o}/s.npy"], NAMES),
    (["sample", "-n", "100", "--table", "{d}/adir", "--out", "{o}/s.npy"], "is a directory"),
    (["sample", "-n", "100", "--table", "{d}/none.npz", "--out", "{o}/s.npy"],
     "none.npz not found"),
    (["sample", "-n", "100", "--table", "{d}/corrupt.npz", "--out", "{o}/s.npy"],
     "corrupt.npz is truncated or corrupt"),
    (["sample", "-n", "100", "--table", "{d}/shape.npz", "--out", "{o}/s.npy"],
     "'offsets' has shape (407, 37, 35, 2), expected (407, 37, 36, 2)"),
    (["sample", "-n", "100", "--table", "{d}/nan.npz", "--out", "{o}/s.npy"],
     "nan.npz: array 'offsets' holds 2 NaN or infinite values"),
    (["sample", "-n", "100", "--table", "tiling", "--out", "{o}/s.npy"],
     "is a 'tiling' table, expected 'lut'"),
    (["sample", "-n", "100", "--density", "{d}/none.png", "--out", "{o}/s.npy"],
     "density file {d}/none.png not found"),
    (["sample", "-n", "100", "--density", "{d}/bad.png", "--out", "{o}/s.npy"], "cannot be read"),
    (["sample", "-n", "100", "--density", "{d}/neg.npy", "--out", "{o}/s.npy"], "16 negative"),
    (["sample", "-n", "100", "--density", "{d}/file.txt", "--out", "{o}/s.npy"],
     "unsupported format '.txt'"),
    (["sample", "-n", "100", "--out", "{d}/adir"], "is a directory"),
    (["sample", "-n", "100", "--out", "{o}/no/s.npy"], "does not exist"),
    # centroids
    (["centroids", "--tiling", "penrose", "-n", "100", "--out", "{o}/c.npy"], "invalid choice"),
    (["centroids", "--tiling", "trihex", "-n", OVER, "--out", "{o}/c.npy"], "exceeds the limit"),
    (["centroids", "--tiling", "trihex", "-n", "100", "--table", "blue", "--out", "{o}/c.npy"],
     "is a 'lut' table, expected 'tiling'"),
    (["centroids", "--tiling", "trihex", "-n", "100", "--table", "{d}/tshape.npz",
      "--out", "{o}/c.npy"],
     "'irregular_child_offset' has shape (407, 36, 2), expected (407, 37, 2)"),
    (["centroids", "--tiling", "trihex", "-n", "100", "--rotation", "abc", "--out", "{o}/c.npy"],
     "invalid float value"),
    (["centroids", "--tiling", "trihex", "-n", "100"], "required: --out"),
    # spectrum
    (["spectrum", "{d}/none.npy", "--out", "{o}/s.png"], "point file {d}/none.npy not found"),
    (["spectrum", "{d}/pts3.npy", "--out", "{o}/s.png"], "expected (N, 2) or (R, N, 2)"),
    (["spectrum", "{d}/file.txt", "--out", "{o}/s.png"], "is not a readable .npy array"),
    (["spectrum", "{d}/pts.npy", "--nu-max", "0", "--out", "{o}/s.png"],
     "expected a number in [1, 10], got '0'"),
    (["spectrum", "{d}/pts.npy", "--out", "{d}/adir"], "is a directory"),
    (["spectrum", "{d}/pts.npy", "--out", "{o}/s.png", "--csv", "{o}/no/s.csv"], "does not exist"),
    # fig2
    (["fig2", "--out", "{d}/file.txt"], "exists and is not a directory"),
    (["fig2", "-n", OVER, "--out", "{o}/f"], "exceeds the limit"),
    (["fig2", "--table", "nosuch", "--out", "{o}/f"], NAMES),
    # bench
    (["bench", "--max-exp", "9"], "invalid choice"),
    (["bench", "--repeats", "0"], "must be a positive integer"),
    (["bench", "--table", "nosuch"], NAMES),
    (["bench", "--density", "{d}/none.npy"], "not found"),
    (["bench", "--csv", "{d}/adir"], "is a directory"),
    (["bench", "--tables", "blue-type,nosuch"], NAMES),
    (["bench", "--process-size", "1920"], "expected WxH"),
    (["bench", "--process-size", "0x10"], "expected WxH"),
    (["bench", "--process-film", "64,x"], "--process-film"),
    # studies
    (["study", "uniform", "-n", OVER, "--out", "{o}/u"], "exceeds the limit"),
    (["study", "uniform", "--out", "{d}/file.txt"], "exists and is not a directory"),
    (["study", "integration", "--max-n", "10", "--out", "{o}/i"], "--max-n 10 is below"),
    (["study", "pixel", "--scenes", "nosuch", "--out", "{o}/p"], "unknown scene 'nosuch'"),
    (["study", "pixel", "--samplers", "bogus", "--out", "{o}/p"], "unknown sampler 'bogus'"),
    (["study", "pixel", "--spp", "1,x", "--out", "{o}/p"], "comma-separated positive integers"),
    (["study", "envmap", "--maps", "nosuch", "--out", "{o}/e"], "unknown environment map 'nosuch'"),
    (["study", "envmap", "--samplers", "bogus", "--out", "{o}/e"], "unknown sampler 'bogus'"),
    (["study", "lightsets", "--spp", "4,-1", "--out", "{o}/l"],
     "comma-separated positive integers"),
    (["study", "lightsets", "--maps", "constant,nosuch", "--out", "{o}/l"],
     "unknown environment map 'nosuch'"),
    (["study", "pixelsets", "--spp", "4,0", "--out", "{o}/p"],
     "comma-separated positive integers"),
    (["study", "pixelsets", "--sets", "100000", "--edges", "100000", "--out", "{o}/p"],
     "over 2^31 point-edge tests"),
    (["study", "stratasets", "--sizes", "16,0", "--out", "{o}/s"],
     "comma-separated positive integers"),
    (["study", "stratasets", "--sizes", "100000", "--out", "{o}/s"],
     "over 2^24 points a method"),
    (["bench", "--backend", "metal"], "invalid choice: 'metal'"),
    (["study", "targets", "--tables", "nosuch", "--out", "{o}/t"], NAMES),
    (["study", "targets", "--tables", "blue", "--out", "{o}/t"], "has no target curve"),
    (["study", "targets", "--tables", ",", "--out", "{o}/t"], "--tables expects"),
    (["study", "bogus"], "invalid choice: 'bogus'"),
    # build
    (["build", "tiling", "--solutions", "0", "--out", "{o}/t.npz"], "--solutions must be >= 1"),
    (["build", "tiling", "--out", "{o}/no/t.npz"], "is missing or not writable"),
    (["build", "lut", "--target", "bogus", "--out", "{o}/l.npz"], "unknown target 'bogus'"),
    (["build", "lut", "--states", "full", "--target", "step:nu0=0.45", "--out", "{o}/l.npz"],
     "refines blue-noise tables only"),
    (["build", "repair", "--table", "nosuch", "--out", "{o}/r.npz"], NAMES),
    (["build", "film-tiles", "--counts", "0,4", "--out", "{o}/f.npz"], "every count must be in 1"),
    (["build", "film-tiles", "--counts", "4,x", "--out", "{o}/f.npz"], "comma-separated integers"),
    (["build", "film-tiles", "--tiles", "0", "--out", "{o}/f.npz"], "--tiles must be >= 1"),
    (["build", "repair", "--table", "{d}/shape.npz", "--out", "{o}/r.npz"],
     "'offsets' has shape (407, 37, 35, 2)"),
    (["build", "repair", "--table", "{d}/nan.npz", "--out", "{o}/r.npz"], "NaN or infinite"),
    (["build", "repair", "--table", "{d}/adir", "--out", "{o}/r.npz"], "is a directory"),
    (["build", "repair", "-n", "0", "--out", "{o}/r.npz"], "--n must be >= 1"),
    (["build", "banks", "--max-spp", "100000", "--out", "{o}/b.npz"], "--max-spp is at most"),
    (["build", "banks", "--table", "nosuch", "--out", "{o}/b.npz"], NAMES),
]


def _command(argv: list[str]) -> str:
    """'sample', 'study pixel', 'build lut': the command a case exercises."""
    return " ".join(argv[:2]) if argv[0] in ("study", "build") else argv[0]


def _ids() -> list[str]:
    return [f"{i:02d}-{_command(argv).replace(' ', '-')}" for i, (argv, _) in enumerate(CASES)]


def _variant(src: str, out: Path, **arrays: np.ndarray) -> None:
    """A copy of the installed table ``src`` with some arrays replaced (valid checksum)."""
    old, meta = load_table(resolve_table(src))
    save_table(out, {**old, **arrays}, meta)


def _make_inputs(d: Path) -> None:
    (d / "adir").mkdir()
    (d / "file.txt").write_text("not an image, not an array\n")
    (d / "corrupt.npz").write_bytes(b"PK\x03\x04 this is not a table")
    (d / "bad.png").write_bytes(b"\x89PNG\r\n\x1a\n truncated")
    (d / "ok.xml").write_text((scenes_dir() / "direct_area.xml").read_text())
    (d / "broken.xml").write_text('<scene version="3.0.0"><shape type="sphere"/>')
    (d / "notscene.xml").write_text("<foo/>")
    (d / "nosensor.xml").write_text('<scene version="3.0.0"><shape type="sphere"/></scene>')
    (d / "two.xml").write_text('<scene version="3.0.0"><sensor type="perspective"/>'
                               '<sensor type="perspective" id="b"/></scene>')
    (d / "badplugin.xml").write_text('<scene version="3.0.0"><shape type="nosuchshape"/>'
                                     '<sensor type="perspective"/></scene>')
    np.save(d / "neg.npy", -np.ones((4, 4)))
    np.save(d / "pts.npy", np.random.default_rng(0).random((64, 2)))
    np.save(d / "pts3.npy", np.zeros((10, 3)))
    off = load_table(resolve_table("blue-type"))[0]["offsets"]
    _variant("blue-type", d / "shape.npz", offsets=off[:, :, :35])
    nan = off.copy()
    nan[3, 2, 5] = [np.nan, np.inf]
    _variant("blue-type", d / "nan.npz", offsets=nan)
    child = load_table(resolve_table("tiling"))[0]["irregular_child_offset"]
    _variant("tiling", d / "tshape.npz", irregular_child_offset=child[:, :36])


def _files(folder: Path) -> set[Path]:
    return {p for p in folder.rglob("*") if p.is_file()}


def _run_batch(batch: list[dict]) -> None:
    """Run the cases of one batch through workmeter.py (one process, a fork per case)."""
    fd, path = tempfile.mkstemp(suffix=".json")
    with os.fdopen(fd, "w") as f:
        json.dump(batch, f)
    try:
        subprocess.run([sys.executable, str(METER), path], check=True)
    finally:
        os.unlink(path)


@pytest.fixture(scope="module")
def results(tmp_path_factory):
    """Every case run once, in parallel batches: ({index: (result, work, folder)}, inputs)."""
    d = tmp_path_factory.mktemp("inputs")
    _make_inputs(d)
    before = _files(d)
    folders = [tmp_path_factory.mktemp(f"case{i:02d}") for i in range(len(CASES))]
    logs = tmp_path_factory.mktemp("work")
    cases = [{"argv": [a.format(d=d, o=folders[i]) for a in argv], "cwd": str(folders[i]),
              "log": str(logs / f"{i}.json")} for i, (argv, _) in enumerate(CASES)]
    workers = max(1, min(4, os.cpu_count() or 2))
    with ThreadPoolExecutor(max_workers=workers) as pool:
        list(pool.map(_run_batch, [cases[k::workers] for k in range(workers)]))
    out = {}
    for i, case in enumerate(cases):
        rec = json.loads(Path(case["log"]).read_text())
        res = SimpleNamespace(returncode=rec["returncode"], stdout=rec["stdout"],
                              stderr=rec["stderr"])
        out[i] = (res, rec, folders[i])
    assert _files(d) == before, "a failed command wrote into the inputs folder"
    return out, d


@pytest.mark.parametrize("index", range(len(CASES)), ids=_ids())
def test01_bad_input_is_one_line_and_leaves_nothing(results, index):
    out, d = results
    res, work, folder = out[index]
    one_line_error(res)
    assert CASES[index][1].format(d=d) in res.stderr, res.stderr
    assert not _files(folder), f"left behind: {sorted(_files(folder))}"
    assert not work["calls"], f"did work before failing: {work['calls']}"
    assert work["peak_bytes"] < MAX_BYTES, f"peak memory {work['peak_bytes'] / 2**20:.0f} MiB"


def test02_enough_cases_over_every_command():
    covered = {_command(argv) for argv, _ in CASES}
    assert len(CASES) >= 25
    assert {"render", "sample", "centroids", "spectrum", "fig2", "bench", "study uniform",
            "study integration", "study pixel", "study pixelsets", "study stratasets",
            "study envmap", "study lightsets",
            "study targets", "build tiling", "build lut", "build repair", "build banks"} <= covered


@pytest.mark.parametrize("module, func, argv", [
    (commands, "run_centroids", ["centroids", "--tiling", "trihex", "-n", "10", "--out", "c.npy"]),
    (study, "_run_uniform", ["study", "uniform", "--out", "u"]),
], ids=["centroids", "study-uniform"])
def test03_a_bug_keeps_its_exception(monkeypatch, tmp_path, module, func, argv):
    """A ValueError that is not a TrihexError propagates out of main (no exit code 2)."""
    def broken(args):
        raise ValueError("a bug, not a user error")

    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(module, func, broken)
    with pytest.raises(ValueError, match="a bug") as info:
        main(argv)
    assert not isinstance(info.value, TrihexError)


def test04_a_user_error_in_process_is_exit_2(monkeypatch, capsys, tmp_path):
    def refuse(args):
        raise TrihexError("bad value; fix it")

    monkeypatch.setattr(commands, "run_centroids", refuse)
    argv = ["centroids", "--tiling", "trihex", "-n", "10", "--out", str(tmp_path / "c.npy")]
    assert main(argv) == 2
    assert capsys.readouterr().err == "trihex centroids: error: bad value; fix it\n"


def test05_a_bug_in_a_subprocess_has_a_traceback(tmp_path):
    """End to end: the same bug in a fresh process exits 1 with its traceback."""
    code = ("import sys; from trihex.cli import commands, main\n"
            "def broken(args): raise ValueError('a bug')\n"
            "commands.run_centroids = broken\n"
            "sys.exit(main.main(sys.argv[1:]))\n")
    res = subprocess.run([sys.executable, "-c", code, "centroids", "--tiling", "trihex",
                          "-n", "10", "--out", str(tmp_path / "c.npy")],
                         capture_output=True, text=True)
    assert res.returncode == 1 and "Traceback" in res.stderr and "ValueError: a bug" in res.stderr


LIMIT_CALLS = {
    "uniform": lambda: trihex.sample(2 ** 28 + 1),
    "adaptive": lambda: trihex.sample(2 ** 28 + 1, density=np.ones((2, 2))),
    "centroids": lambda: tiling.centroids("trihex", 2 ** 29),
}


@pytest.mark.parametrize("what", LIMIT_CALLS)
def test06_counts_over_the_limit_are_refused_before_any_work(monkeypatch, what):
    def no_table(*args, **kwargs):
        raise AssertionError("a table was loaded before the count was checked")

    monkeypatch.setattr(sampling, "load_lut", no_table)
    monkeypatch.setattr(tiling, "load_tiling", no_table)
    with pytest.raises(TrihexError, match=r"exceeds the limit of 268435456 \(2\*\*28\)"):
        LIMIT_CALLS[what]()


def test07_the_limit_itself_is_accepted_by_the_check():
    assert sampling.MAX_POINTS == tiling.check_count(2 ** 28) == 2 ** 28
    assert tiling.check_count(np.int64(5)) == 5
    for bad in (0, -1, 2.5, True, "7"):
        with pytest.raises(TrihexError, match="positive integer"):
            tiling.check_count(bad)


def test08_argument_types_refuse_in_one_line():
    parse = args.float_in(1.0, 10.0)
    assert parse("2.5") == 2.5
    for bad in ("0", "nan", "inf", "x", "11"):
        with pytest.raises(argparse.ArgumentTypeError, match=r"expected a number in \[1, 10\]"):
            parse(bad)
    assert args.point_count(str(2 ** 28)) == 2 ** 28
    with pytest.raises(argparse.ArgumentTypeError, match="exceeds the limit"):
        args.point_count(OVER)
