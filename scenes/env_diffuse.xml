<!-- Environment lighting only: a diffuse sphere on a diffuse disc lit by an HDR map
     (CC0, envmaps/LICENSE.txt). direct integrator with one emitter sample and no BSDF
     sample by default (parameters emitter_samples, bsdf_samples; 1 and 1 = MIS), so the
     emitter's 2D sample (the envmap warp) is the only light decision. Used by the
     environment-map study. Box filter (parameter filter). -->
<scene version="3.0.0">
    <default name="spp" value="16"/>
    <default name="res" value="128"/>
    <default name="sampler" value="independent"/>
    <default name="filter" value="box"/>
    <default name="envmap" value="envmaps/sunset.exr"/>
    <default name="emitter_samples" value="1"/>
    <default name="bsdf_samples" value="0"/>
    <integrator type="direct">
        <integer name="emitter_samples" value="$emitter_samples"/>
        <integer name="bsdf_samples" value="$bsdf_samples"/>
    </integrator>
    <sensor type="perspective">
        <float name="fov" value="35"/>
        <transform name="to_world">
            <lookat origin="0, 1.6, 4.5" target="0, 0.5, 0" up="0, 1, 0"/>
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
        <string name="filename" value="$envmap"/>
    </emitter>
    <shape type="sphere">
        <point name="center" value="0, 0.7, 0"/>
        <float name="radius" value="0.7"/>
        <bsdf type="diffuse"><rgb name="reflectance" value="0.6"/></bsdf>
    </shape>
    <shape type="disk">
        <transform name="to_world">
            <rotate x="1" angle="-90"/>
            <scale value="3"/>
        </transform>
        <bsdf type="diffuse"><rgb name="reflectance" value="0.5"/></bsdf>
    </shape>
</scene>
