"""A regular (non-editable) install carries the tables and scenes: sample and render from it.

The wheel is built from a copy of the checkout and installed into a fresh virtual environment whose
only other path is this environment's site-packages (numpy, mitsuba, ...), so the
repository's editable install cannot be what answers.
"""
from __future__ import annotations

import shutil
import subprocess
import sys
import sysconfig
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]
RENDER = """
import mitsuba as mi, numpy as np, trihex
from trihex.resources import scenes_dir, tables_dir
assert 'site-packages' in str(tables_dir()) and (tables_dir() / 'blue.npz').is_file()
assert (scenes_dir() / 'envmaps' / 'sunset.exr').is_file()
from trihex.runtime.bank import _shipped_files
assert [m['table'] for _, m in _shipped_files()] == ['blue']      # the shipped banks
mi.set_variant('scalar_rgb'); trihex.register()
scene = mi.load_string('''<scene version="3.0.0"><integrator type="path"/>
<sensor type="perspective"><film type="hdrfilm"><integer name="width" value="8"/>
<integer name="height" value="8"/></film>
<sampler type="trihex"><integer name="sample_count" value="4"/></sampler></sensor>
<emitter type="constant"/><shape type="sphere"><point name="center" x="0" y="0" z="4"/></shape>
</scene>''')
print(trihex.__file__, float(np.array(mi.render(scene)).mean()))
"""


@pytest.mark.slow
def test01_wheel_install_samples_and_renders(tmp_path):
    pytest.importorskip("mitsuba")
    wheels = tmp_path / "wheels"
    # built from a copy: pip builds in the source tree (build/, *.egg-info), which another
    # test run of the same checkout may be building at the same time
    src = tmp_path / "src"
    shutil.copytree(ROOT, src, ignore=shutil.ignore_patterns(
        ".git", ".venv", "results", "build", "*.egg-info", "__pycache__", ".pytest_cache",
        "docs", "tests", "*-full.npz", "scratch", ".*.parts"))
    subprocess.run([sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "-w", str(wheels),
                    str(src)], check=True, capture_output=True)
    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(venv)], check=True)
    python = venv / "bin" / "python"
    purelib = subprocess.run([str(python), "-c", "import sysconfig; print(sysconfig.get_paths()"
                              "['purelib'])"], check=True, capture_output=True, text=True)
    Path(purelib.stdout.strip(), "deps.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    subprocess.run([sys.executable, "-m", "pip", "--python", str(python), "install", "-q",
                    "--no-deps", *map(str, wheels.glob("*.whl"))], check=True,
                   capture_output=True)
    out = tmp_path / "x.npy"
    res = subprocess.run([str(venv / "bin" / "trihex"), "sample", "-n", "16", "--out", str(out)],
                         capture_output=True, text=True, cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    assert np.load(out).shape == (16, 2)
    res = subprocess.run([str(python), "-c", RENDER], capture_output=True, text=True,
                         cwd=tmp_path)
    assert res.returncode == 0, res.stderr[-2000:]
    where, mean = res.stdout.split()
    assert str(venv) in where and float(mean) > 0
