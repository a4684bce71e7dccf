"""``trihex bench`` pieces: whole-process peak memory is the child's own; the Dr.Jit rows."""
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
