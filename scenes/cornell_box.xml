<!-- Mitsuba's Cornell box, mi.cornell_box() of Mitsuba 3.9 written out as XML (128^2; the
     sensor's sampler is replaced by the studies). path, max_depth 8, gaussian filter. -->
<scene version="3.0.0">
    <integrator type="path">
        <integer name="max_depth" value="8"/>
    </integrator>
    <sensor type="perspective">
        <string name="fov_axis" value="smaller"/>
        <float name="near_clip" value="0.001"/>
        <float name="far_clip" value="100"/>
        <integer name="focus_distance" value="1000"/>
        <float name="fov" value="39.3077"/>
        <transform name="to_world"><matrix value="-1 0 0 0 0 0.99999994 0 0 0 0 -0.99999994 3.9000001 0 0 0 1"/></transform>
        <sampler type="independent" name="sampler">
            <integer name="sample_count" value="64"/>
        </sampler>
        <film type="hdrfilm" name="film">
            <integer name="width" value="128"/>
            <integer name="height" value="128"/>
            <rfilter type="gaussian" name="rfilter">
            </rfilter>
            <string name="pixel_format" value="rgb"/>
            <string name="component_format" value="float32"/>
        </film>
    </sensor>
    <bsdf type="diffuse" id="white">
        <rgb name="reflectance" value="0.885809, 0.698859, 0.666422"/>
    </bsdf>
    <bsdf type="diffuse" id="green">
        <rgb name="reflectance" value="0.105421, 0.37798, 0.076425"/>
    </bsdf>
    <bsdf type="diffuse" id="red">
        <rgb name="reflectance" value="0.570068, 0.0430135, 0.0443706"/>
    </bsdf>
    <shape type="rectangle">
        <transform name="to_world"><matrix value="0.229999989 0 0 0 0 -8.30516367e-09 -0.189999998 0.99000001 0 0.189999998 -8.30516367e-09 0.00999999978 0 0 0 1"/></transform>
        <ref id="white" name="bsdf"/>
        <emitter type="area" name="emitter">
            <rgb name="radiance" value="18.387, 13.9873, 6.75357"/>
        </emitter>
    </shape>
    <shape type="rectangle">
        <transform name="to_world"><matrix value="0.99999994 0 0 0 0 -4.37113883e-08 1 -1 0 -1 -4.37113883e-08 0 0 0 0 1"/></transform>
        <ref id="white" name="bsdf"/>
    </shape>
    <shape type="rectangle">
        <transform name="to_world"><matrix value="0.99999994 0 0 0 0 -4.37113883e-08 -1 1 0 1 -4.37113883e-08 0 0 0 0 1"/></transform>
        <ref id="white" name="bsdf"/>
    </shape>
    <shape type="rectangle">
        <transform name="to_world"><matrix value="1 0 0 0 0 1 0 0 0 0 1 -1 0 0 0 1"/></transform>
        <ref id="white" name="bsdf"/>
    </shape>
    <shape type="rectangle">
        <transform name="to_world"><matrix value="-4.37113883e-08 0 -1 1 0 0.99999994 0 0 1 0 -4.37113883e-08 0 0 0 0 1"/></transform>
        <ref id="green" name="bsdf"/>
    </shape>
    <shape type="rectangle">
        <transform name="to_world"><matrix value="-4.37113883e-08 0 1 -1 0 0.99999994 0 0 -1 0 -4.37113883e-08 0 0 0 0 1"/></transform>
        <ref id="red" name="bsdf"/>
    </shape>
    <shape type="cube">
        <transform name="to_world"><matrix value="0.28689146 0 -0.087711513 0.335000008 0 0.300000012 0 -0.699999988 0.087711513 0 0.28689146 0.379999995 0 0 0 1"/></transform>
        <ref id="white" name="bsdf"/>
    </shape>
    <shape type="cube">
        <transform name="to_world"><matrix value="0.284909755 0 0.0939491391 -0.330000013 0 0.610000014 0 -0.400000006 -0.0939491391 0 0.284909755 -0.280000001 0 0 0 1"/></transform>
        <ref id="white" name="bsdf"/>
    </shape>
</scene>
