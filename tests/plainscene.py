"""A plain Mitsuba 3 scene, as a user writes it (not for trihex): its own texture file,
an ``independent`` sampler of its own, no ``$`` parameters, Mitsuba's default (gaussian)
reconstruction filter unless ``rfilter`` is given."""
from __future__ import annotations

from pathlib import Path

import numpy as np

SCENE = """<?xml version="1.0" encoding="utf-8"?>
<!-- A small room corner: a tiled floor (its own texture), a rough metal sphere, one area
     light and a dim sky. Written for Mitsuba 3, nothing trihex-specific. -->
<scene version="3.0.0">
    <integrator type="path">
        <integer name="max_depth" value="4"/>
    </integrator>
    <sensor type="perspective" id="camera">
        <float name="fov" value="39"/>
        <transform name="to_world">
            <lookat origin="0, 1.2, 3.4" target="0, 0.45, 0" up="0, 1, 0"/>
        </transform>
        <sampler type="independent">
            <integer name="sample_count" value="64"/>
            <integer name="seed" value="7"/>
        </sampler>
        <film type="hdrfilm">
            <integer name="width" value="{width}"/>
            <integer name="height" value="{height}"/>
            {rfilter}
        </film>
    </sensor>
    <bsdf type="diffuse" id="tiles">
        <texture type="bitmap" name="reflectance">
            <string name="filename" value="textures/tiles.png"/>
        </texture>
    </bsdf>
    <shape type="rectangle">
        <transform name="to_world">
            <rotate x="1" angle="-90"/>
            <scale value="3"/>
        </transform>
        <ref id="tiles"/>
    </shape>
    <shape type="sphere">
        <point name="center" value="0, 0.5, 0"/>
        <float name="radius" value="0.5"/>
        <bsdf type="roughconductor">
            <float name="alpha" value="0.25"/>
        </bsdf>
    </shape>
    <shape type="rectangle">
        <transform name="to_world">
            <rotate x="1" angle="90"/>
            <scale value="0.5"/>
            <translate x="0.9" y="2.2" z="0.6"/>
        </transform>
        <emitter type="area">
            <rgb name="radiance" value="10"/>
        </emitter>
    </shape>
    <emitter type="constant">
        <rgb name="radiance" value="0.15"/>
    </emitter>
</scene>
"""


def write_plain_scene(folder: Path, width: int = 48, height: int = 36,
                      rfilter: str | None = None) -> Path:
    """Write ``folder/room.xml`` and its texture ``folder/textures/tiles.png``."""
    import matplotlib.pyplot as plt
    folder = Path(folder)
    (folder / "textures").mkdir(parents=True, exist_ok=True)
    y, x = np.mgrid[0:64, 0:64]
    check = ((x // 8 + y // 8) % 2).astype(float)
    img = np.stack([0.25 + 0.6 * check, 0.3 + 0.3 * check, 0.2 + 0.1 * (1 - check)], -1)
    plt.imsave(folder / "textures" / "tiles.png", (img * 255).astype(np.uint8))
    path = folder / "room.xml"
    path.write_text(SCENE.format(width=width, height=height,
                                 rfilter=f'<rfilter type="{rfilter}"/>' if rfilter else ""))
    return path
