"""``trihex bench`` pieces: whole-process peak memory is the child's own; Dr.Jit rows, chart."""
import numpy as np

from helpers import llvm_only
from trihex.studies import bench


def test01_child_peak_is_not_the_parents(monkeypatch):
    """A parent holding 400 MB forks a child that touches 48 MB: the child's peak is
    reported (ru_maxrss would count the parent's resident memory at the fork)."""
    script = ("import sys, numpy as np\n"
              "a = np.ones(6 << 20)\n" + bench.PROCESS_SCRIPT.split("mi.util.write_bitmap(out, img)\n")[1])
    monkeypatch.setattr(bench, "PROCESS_SCRIPT", script)
    held = np.ones(50 << 20)                                  # 400 MB, resident
    wall, peak = bench._run_process([], {})
    assert held[-1] == 1.0 and wall > 0
    assert 48 < peak < 200


@llvm_only
def test02_rows_include_the_jit_backend():
    rows = bench.run_bench(sizes=(1000, 20000), repeats=1, bank_spps=(), jit_backend="llvm")
    modes = [r["mode"] for r in rows]
    assert modes.count("uniform, llvm (Dr.Jit)") == 2
    assert modes.count("uniform, llvm, copied to numpy") == 2
    assert all(r["seconds"] > 0 for r in rows if r["mode"].startswith("uniform,"))


@llvm_only
def test03_adaptive_jit_rows_and_chart(tmp_path):
    """An image density adds the adaptive rows and chart curve of the Dr.Jit backend (a
    callable does not: its values come from the host)."""
    img = np.random.default_rng(0).random((16, 24)) + 0.1
    rows = bench.run_bench(sizes=(1000, 20000), repeats=1, bank_spps=(), jit_backend="llvm",
                           density=img)
    jit_rows = [r for r in rows if r["mode"].startswith("adaptive (density array), llvm")]
    assert len(jit_rows) == 2 and all(r["mpts_per_s"] > 0 for r in jit_rows)
    assert not any(r["mode"].startswith("adaptive (smooth), llvm") for r in rows)
    out = tmp_path / "tp.png"
    chart = bench.throughput_chart(out, sizes=(1000, 5000), density=img, repeats=1,
                                   jit_backend="llvm")
    assert out.stat().st_size > 0 and all(r["jit_adaptive"] > 0 for r in chart)
