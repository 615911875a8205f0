<?xml version="1.0" encoding="utf-8"?>
<!-- The Cornell box as a Mitsuba 3 and mitransient scene: a 2 m room
     ([-1, 1]^3, open at z = +1), a 0.5 m square light under the ceiling,
     two blocks. Meshes are under meshes/ (scripts/make-cornell-box.py).
     Render with lux render and this file as the scene; scenes/cornell-box.json is
     the same scene in our JSON. -->
<scene version="3.0.0">
    <default name="spp" value="64"/>
    <default name="resx" value="256"/>
    <default name="resy" value="256"/>

    <integrator type="transient_path">
        <integer name="max_depth" value="8"/>
        <integer name="rr_depth" value="5"/>
    </integrator>

    <sensor type="perspective">
        <float name="fov" value="39.3077"/>
        <string name="fov_axis" value="x"/>
        <float name="near_clip" value="0.01"/>
        <transform name="to_world">
            <lookat origin="0, 0, 3.9" target="0, 0, 0" up="0, 1, 0"/>
        </transform>
        <sampler type="independent">
            <integer name="sample_count" value="$spp"/>
        </sampler>
        <film type="transient_hdr_film">
            <integer name="width" value="$resx"/>
            <integer name="height" value="$resy"/>
            <integer name="temporal_bins" value="300"/>
            <float name="bin_width_opl" value="0.02"/>
            <float name="start_opl" value="3.0"/>
            <rfilter type="box"/>
        </film>
    </sensor>

    <bsdf type="diffuse" id="white">
        <rgb name="reflectance" value="0.725, 0.71, 0.68"/>
    </bsdf>
    <bsdf type="diffuse" id="red">
        <rgb name="reflectance" value="0.63, 0.065, 0.05"/>
    </bsdf>
    <bsdf type="diffuse" id="green">
        <rgb name="reflectance" value="0.14, 0.45, 0.091"/>
    </bsdf>
    <bsdf type="diffuse" id="black">
        <rgb name="reflectance" value="0"/>
    </bsdf>

    <shape type="obj" id="floor">
        <string name="filename" value="meshes/cbox-floor.obj"/>
        <ref id="white"/>
    </shape>
    <shape type="obj" id="ceiling">
        <string name="filename" value="meshes/cbox-ceiling.obj"/>
        <ref id="white"/>
    </shape>
    <shape type="obj" id="back">
        <string name="filename" value="meshes/cbox-back.obj"/>
        <ref id="white"/>
    </shape>
    <shape type="obj" id="left wall">
        <string name="filename" value="meshes/cbox-left.obj"/>
        <ref id="red"/>
    </shape>
    <shape type="obj" id="right wall">
        <string name="filename" value="meshes/cbox-right.obj"/>
        <ref id="green"/>
    </shape>
    <shape type="ply" id="tall block">
        <string name="filename" value="meshes/cbox-tall-block.ply"/>
        <ref id="white"/>
    </shape>
    <shape type="ply" id="short block">
        <string name="filename" value="meshes/cbox-short-block.ply"/>
        <ref id="white"/>
    </shape>
    <shape type="rectangle" id="light">
        <transform name="to_world">
            <scale value="0.25"/>
            <rotate x="1" angle="90"/>
            <translate y="0.99"/>
        </transform>
        <ref id="black"/>
        <emitter type="area">
            <rgb name="radiance" value="17, 12, 4"/>
        </emitter>
    </shape>
</scene>
