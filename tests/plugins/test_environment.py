"""The rendering stack the Makefile sets up: Mitsuba's llvm_ad_rgb variant renders."""
import os
import subprocess
import sys

import pytest

SCRIPT = """
import mitsuba as mi
mi.set_variant('llvm_ad_rgb')
scene = mi.load_dict({'type': 'scene', 'integrator': {'type': 'path'},
    'sensor': {'type': 'perspective', 'film': {'type': 'hdrfilm', 'width': 16, 'height': 16},
               'sampler': {'type': 'independent', 'sample_count': 4}},
    'emitter': {'type': 'constant'},
    'shape': {'type': 'sphere', 'center': [0, 0, 4]}})
img = mi.render(scene)
print(float(mi.TensorXf(img).numpy().mean()))
"""


def test01_llvm_variant_renders():
    if not os.environ.get("DRJIT_LIBLLVM_PATH"):
        pytest.skip("DRJIT_LIBLLVM_PATH not set: run the suite through `make test`")
    res = subprocess.run([sys.executable, "-c", SCRIPT], capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr[-2000:]
    assert float(res.stdout.strip().splitlines()[-1]) > 0
