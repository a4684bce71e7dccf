"""The study report page (report.html): built from images, checked in headless Chromium.

The browser test needs Chromium (Debian's ``chromium``, installed by ``make test`` when
missing); without one it is skipped with a message.
"""
from __future__ import annotations

import re
import shutil
import struct
import subprocess

import numpy as np
import pytest

from trihex.studies.report import Shown, crop_window, write_report

BROWSER = shutil.which("chromium") or shutil.which("chromium-browser") or \
    shutil.which("google-chrome")
WINDOW = (1100, 1700)


def _study(tmp_path):
    """A report of two scenes and three samplers (synthetic images, a known hot spot)."""
    rng = np.random.default_rng(0)
    scenes, rows = {}, []
    for name in ("box", "sky"):
        ref = np.tile(np.linspace(0.1, 0.9, 40)[None, :, None], (30, 1, 3))
        shown = Shown(reference=ref, spp=16, about="gaussian filter, 40x30")
        for j, s in enumerate(("independent", "multijitter", "trihex")):
            img = ref + rng.normal(0, 0.02 * (3 - j), ref.shape)
            if s == "independent":
                img[20:26, 4:10] += 0.5                       # where the samplers differ
            shown.images[s] = img
            for spp in (4, 16):
                rows.append({"scene": name, "sampler": s, "spp": spp, "mse": 0.01 / spp / (j + 1),
                             "seconds": 0.1 * spp})
        scenes[name] = shown
    import matplotlib.pyplot as plt
    plt.imsave(tmp_path / "chart.png", np.zeros((20, 30, 3)))
    return write_report(tmp_path, "a study", rows, ["chart.png"], scenes, ["a note"])


def test01_crop_window_is_where_the_errors_differ():
    a, b = np.zeros((40, 50)), np.zeros((40, 50))
    b[30:34, 8:12] = 1.0
    r, c = crop_window([a, b], 8)
    assert r <= 30 and r + 8 >= 34 and c <= 8 and c + 8 >= 12


def test02_page_links_resolve_and_table_has_ratios(tmp_path):
    page = _study(tmp_path)
    text = page.read_text()
    srcs = re.findall(r"<img src='([^']+)'", text)
    assert len(srcs) == 1 + 2 * (1 + 2 + 3 * 3)      # the chart; per scene scale, reference, 3 x 3
    assert all((tmp_path / s).is_file() for s in srcs)
    assert "<script" not in text
    assert "×2.00" in text and "×0.67" in text               # ratios to multijitter
    assert not [p for p in tmp_path.rglob(".*")]              # no temp file left


def _png_size(path) -> tuple[int, int]:
    head = path.read_bytes()[:24]
    assert head[:8] == b"\x89PNG\r\n\x1a\n"
    return struct.unpack(">II", head[16:24])


@pytest.mark.skipif(BROWSER is None, reason="no Chromium (make test installs Debian's "
                    "'chromium' as root; apt-get install chromium)")
def test03_page_in_headless_chromium(tmp_path):
    """Every image loads (a probe copy of the page logs each broken one and the count),
    the console shows no error, and the screenshot has the window's size."""
    page = _study(tmp_path)
    probe = tmp_path / "probe.html"
    probe.write_text(page.read_text().replace("</body>", (
        "<script>window.addEventListener('load',()=>{let bad=0;for(const i of document.images)"
        "{if(!i.complete||!i.naturalWidth){bad++;console.error('broken '+i.src)}}"
        "console.log('images '+document.images.length+' broken '+bad)})</script></body>")))
    shot = tmp_path / "shot.png"
    res = subprocess.run([BROWSER, "--headless=new", "--no-sandbox", "--disable-gpu",
                          "--hide-scrollbars", "--enable-logging=stderr", "--v=0",
                          "--virtual-time-budget=5000", f"--window-size={WINDOW[0]},{WINDOW[1]}",
                          f"--screenshot={shot}", probe.as_uri()],
                         capture_output=True, text=True, timeout=120)
    console = [ln for ln in res.stderr.splitlines() if ":CONSOLE" in ln]
    n = len(re.findall(r"<img ", page.read_text()))
    assert any(f'"images {n} broken 0"' in ln for ln in console), console
    assert len(console) == 1, console
    assert _png_size(shot) == WINDOW
