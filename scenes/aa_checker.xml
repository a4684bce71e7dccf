<!-- Anti-aliasing only: a camera facing an emitting plane textured with a fine, rotated
     checkerboard (contrast 0.02 : 1). max_depth 1 = emitted radiance only, so the pixel
     2D sample is the only random decision. Box filter (parameter filter). -->
<scene version="3.0.0">
    <default name="spp" value="16"/>
    <default name="res" value="128"/>
    <default name="sampler" value="independent"/>
    <default name="filter" value="box"/>
    <integrator type="path">
        <integer name="max_depth" value="1"/>
    </integrator>
    <sensor type="orthographic">
        <transform name="to_world">
            <lookat origin="0, 0, 1" target="0, 0, 0" up="0, 1, 0"/>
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
        <emitter type="area">
            <texture type="checkerboard" name="radiance">
                <rgb name="color0" value="0.02"/>
                <rgb name="color1" value="1.0"/>
                <transform name="to_uv">
                    <rotate z="1" angle="17"/>
                    <scale value="23.7"/>
                </transform>
            </texture>
        </emitter>
    </shape>
</scene>
