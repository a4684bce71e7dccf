<!-- Concentrated noise: a caustic under a glass sphere. A small spherical light above a
     glass ball on a diffuse floor; the caustic below the ball (light reached only through
     the glass, by BSDF sampling) and the ball's refractions carry most of the noise; the
     floor elsewhere is lit directly (next-event estimation, little noise). path, max_depth 8.
     Box filter (parameter filter); trihex_adaptive needs filter="gaussian". -->
<scene version="3.0.0">
    <default name="spp" value="16"/>
    <default name="res" value="128"/>
    <default name="sampler" value="independent"/>
    <default name="filter" value="box"/>
    <integrator type="path">
        <integer name="max_depth" value="8"/>
    </integrator>
    <sensor type="perspective">
        <float name="fov" value="40"/>
        <transform name="to_world">
            <lookat origin="0, 2.2, 3.2" target="0, 0.3, 0" up="0, 1, 0"/>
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
        <transform name="to_world"><rotate x="1" angle="-90"/><scale value="4"/></transform>
        <bsdf type="diffuse"><rgb name="reflectance" value="0.6"/></bsdf>
    </shape>
    <shape type="sphere">
        <point name="center" value="0, 0.5, 0"/>
        <float name="radius" value="0.5"/>
        <bsdf type="dielectric"><float name="int_ior" value="1.5"/></bsdf>
    </shape>
    <shape type="sphere">
        <point name="center" value="0.9, 3.0, -0.6"/>
        <float name="radius" value="0.3"/>
        <emitter type="area"><rgb name="radiance" value="20, 18, 15"/></emitter>
    </shape>
</scene>
