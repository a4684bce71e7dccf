<!-- Concentrated noise: a small glossy object under an open sky. The HDR sky (CC0,
     envmaps/LICENSE.txt) fills most of the frame and is seen directly (noise-free but for
     anti-aliasing); the object's pixels carry nearly all the noise. path, max_depth 4.
     Box filter (parameter filter); trihex_adaptive needs filter="gaussian". -->
<scene version="3.0.0">
    <default name="spp" value="16"/>
    <default name="res" value="128"/>
    <default name="sampler" value="independent"/>
    <default name="filter" value="box"/>
    <integrator type="path">
        <integer name="max_depth" value="4"/>
    </integrator>
    <sensor type="perspective">
        <float name="fov" value="40"/>
        <transform name="to_world">
            <lookat origin="0, 0.9, 4" target="0, 0.9, 0" up="0, 1, 0"/>
        </transform>
        <sampler type="$sampler">
            <integer name="sample_count" value="$spp"/>
        </sampler>
        <film type="hdrfilm">
            <integer name="width" value="$res"/>
            <integer name="height" value="$res"/>
            <rfilter type="$filter"/>
        </film>
    </sensor>
    <emitter type="envmap">
        <string name="filename" value="envmaps/sunrise.exr"/>
    </emitter>
    <shape type="sphere">
        <point name="center" value="-0.12, 0.8, 0"/>
        <float name="radius" value="0.3"/>
        <bsdf type="roughconductor">
            <string name="material" value="Au"/>
            <float name="alpha" value="0.25"/>
        </bsdf>
    </shape>
    <shape type="cube">
        <transform name="to_world">
            <scale x="0.18" y="0.18" z="0.18"/><rotate y="1" angle="30"/>
            <translate x="0.35" y="0.72" z="0.2"/>
        </transform>
        <bsdf type="diffuse"><rgb name="reflectance" value="0.7, 0.7, 0.65"/></bsdf>
    </shape>
</scene>
