<!-- Direct lighting only: a diffuse floor and a sphere under one square area light.
     The direct integrator draws the pixel 2D sample, one light 2D sample and one BSDF
     (1D + 2D) sample per pixel sample; soft shadows and the light's highlight on the
     floor are where placement matters. Box filter (parameter filter). -->
<scene version="3.0.0">
    <default name="spp" value="16"/>
    <default name="res" value="128"/>
    <default name="sampler" value="independent"/>
    <default name="filter" value="box"/>
    <integrator type="direct">
        <integer name="emitter_samples" value="1"/>
        <integer name="bsdf_samples" value="1"/>
    </integrator>
    <sensor type="perspective">
        <float name="fov" value="40"/>
        <transform name="to_world">
            <lookat origin="0, 3.2, 4.2" target="0, 0.4, 0" up="0, 1, 0"/>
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
    <shape type="rectangle">
        <transform name="to_world">
            <rotate x="1" angle="-90"/>
            <scale value="4"/>
        </transform>
        <bsdf type="diffuse"><rgb name="reflectance" value="0.7"/></bsdf>
    </shape>
    <shape type="sphere">
        <point name="center" value="0, 0.6, 0"/>
        <float name="radius" value="0.6"/>
        <bsdf type="diffuse"><rgb name="reflectance" value="0.4, 0.5, 0.7"/></bsdf>
    </shape>
    <shape type="rectangle">
        <transform name="to_world">
            <rotate x="1" angle="90"/>
            <scale value="0.6"/>
            <translate x="0.8" y="2.6" z="0.3"/>
        </transform>
        <emitter type="area"><rgb name="radiance" value="12"/></emitter>
    </shape>
</scene>
