//! Mitsuba XML: transforms against hand-computed matrices, every supported
//! element mapped as Mitsuba means it, and every refusal naming element,
//! plugin and line.

use crate::support::scenes_dir;
use lux_common::filter::PixelFilter;
use lux_common::scene::{FovAxis, FsAssets, MaterialSpec, SceneSpec, ShapeSpec};
use lux_common::scene_file::{LoadedScene, SceneFileError, parse_mitsuba};
use lux_common::settings::PulseShape;
use std::collections::BTreeMap;

const SENSOR: &str = r#"<sensor type="perspective"><float name="fov" value="40"/>
<transform name="to_world"><lookat origin="0, 0, 5" target="0, 0, 0" up="0, 1, 0"/></transform></sensor>"#;

fn scene_xml(body: &str) -> String {
    format!("<scene version=\"3.0.0\">\n{SENSOR}\n{body}\n</scene>\n")
}

fn parse(text: &str, defines: &[(&str, &str)]) -> Result<LoadedScene, SceneFileError> {
    let defines: BTreeMap<String, String> = defines.iter().map(|(k, v)| (k.to_string(), v.to_string())).collect();
    parse_mitsuba(text, "test.xml", &defines, &FsAssets { root: scenes_dir() })
}

fn one_shape(body: &str) -> (ShapeSpec, MaterialSpec) {
    let loaded = parse(&scene_xml(body), &[]).expect("supported");
    let o = &loaded.scene.objects[0];
    (o.shape.clone(), o.material.clone())
}

fn close(a: [[f64; 4]; 4], b: [[f64; 4]; 4]) -> bool {
    // 1e-12: a few ulps of products of unit-scale entries.
    a.iter().flatten().zip(b.iter().flatten()).all(|(x, y)| (x - y).abs() < 1e-12)
}

/// Each transform step premultiplies: scale 2, then rotate 90° about y
/// (x → −z, z → x), then translate (1, 2, 3).
#[test]
fn transforms_equal_hand_computed_matrices() {
    let (shape, _) = one_shape(
        r#"<shape type="disk"><transform name="to_world"><scale value="2"/><rotate y="1" angle="90"/>
           <translate x="1" y="2" z="3"/></transform></shape>"#,
    );
    let hand = [[0.0, 0.0, 2.0, 1.0], [0.0, 2.0, 0.0, 2.0], [-2.0, 0.0, 0.0, 3.0], [0.0, 0.0, 0.0, 1.0]];
    let ShapeSpec::Disk { to_world } = shape else { panic!("{shape:?}") };
    assert!(close(to_world, hand), "{to_world:?}");
    // A row-major matrix, then a non-uniform scale applied after it.
    let (shape, _) = one_shape(
        r#"<shape type="disk"><transform name="to_world"><matrix value="1 0 0 5  0 0 -1 6  0 1 0 7  0 0 0 1"/>
           <scale x="2" y="3" z="4"/></transform></shape>"#,
    );
    let ShapeSpec::Disk { to_world } = shape else { panic!() };
    assert!(close(
        to_world,
        [[2.0, 0.0, 0.0, 10.0], [0.0, 0.0, -3.0, 18.0], [0.0, 4.0, 0.0, 28.0], [0.0, 0.0, 0.0, 1.0]]
    ));
    // Look-at: columns left = up × dir, up, dir, origin; our camera keeps
    // the origin, the forward axis and the up axis.
    let text = scene_xml(r#"<shape type="sphere"/>"#).replace(
        r#"<lookat origin="0, 0, 5" target="0, 0, 0" up="0, 1, 0"/>"#,
        r#"<lookat origin="1, 2, 3" target="1, 2, 2" up="0, 1, 0"/><rotate y="1" angle="90"/>"#,
    );
    let c = parse(&text, &[]).expect("valid").scene.camera;
    // Rotating (1, 2, 3) by 90° about y gives (3, 2, −1); the view direction −z becomes −x.
    let (from, at) = (c.look_from, c.look_at);
    for (got, want) in from.iter().zip([3.0, 2.0, -1.0]).chain(at.iter().zip([2.0, 2.0, -1.0])) {
        assert!((got - want).abs() < 1e-12, "{from:?} {at:?}");
    }
}

#[test]
fn every_supported_shape_maps_as_mitsuba_means_it() {
    // rectangle: [−1, 1]² facing +z; scaled by 0.5 and moved up 1.
    let (shape, material) = one_shape(
        r#"<shape type="rectangle"><transform name="to_world"><scale value="0.5"/><translate y="1"/></transform></shape>"#,
    );
    assert_eq!(shape, ShapeSpec::Quad { corner: [-0.5, 0.5, 0.0], edge_u: [1.0, 0.0, 0.0], edge_v: [0.0, 1.0, 0.0] });
    // No BSDF: Mitsuba's default, a one-sided diffuse of reflectance 0.5.
    assert_eq!(material, MaterialSpec::Lambertian { albedo: [0.5; 3], one_sided: true });
    // A mirroring transform flips the normal with the inverse transpose: the edges swap.
    let (shape, _) =
        one_shape(r#"<shape type="rectangle"><transform name="to_world"><scale z="-1"/></transform></shape>"#);
    assert_eq!(shape, ShapeSpec::Quad { corner: [-1.0, -1.0, 0.0], edge_u: [0.0, 2.0, 0.0], edge_v: [2.0, 0.0, 0.0] });
    // sphere: to_world · translate(center) · scale(radius).
    let (shape, _) = one_shape(
        r#"<shape type="sphere"><point name="center" x="1" y="0" z="0"/><float name="radius" value="2"/>
           <transform name="to_world"><scale value="3"/><translate z="1"/></transform></shape>"#,
    );
    assert_eq!(shape, ShapeSpec::Sphere { center: [3.0, 0.0, 1.0], radius: 6.0 });
    let (shape, _) =
        one_shape(r#"<shape type="cube"><transform name="to_world"><scale value="0.5"/></transform></shape>"#);
    assert!(matches!(shape, ShapeSpec::Cube { to_world } if to_world[0][0] == 0.5));
    for (plugin, file) in [("obj", "meshes/cbox-floor.obj"), ("ply", "meshes/cbox-tall-block.ply")] {
        let (shape, _) = one_shape(&format!(
            r#"<shape type="{plugin}"><string name="filename" value="{file}"/><boolean name="face_normals" value="true"/></shape>"#
        ));
        let ShapeSpec::Mesh { file: mesh, face_normals, to_world } = shape else { panic!() };
        assert_eq!((mesh.file.as_str(), face_normals, to_world), (file, true, None));
        let bytes = std::fs::read(scenes_dir().join(file)).expect("shipped");
        assert_eq!(mesh.sha256, lux_common::scene::sha256_hex(&bytes));
    }
}

#[test]
fn bsdfs_refs_defaults_and_emitters() {
    let body = r#"<default name="albedo" value="0.25"/>
        <bsdf type="diffuse" id="grey"><rgb name="reflectance" value="$albedo"/></bsdf>
        <shape type="sphere"><ref id="grey"/></shape>
        <shape type="sphere"><bsdf type="twosided"><bsdf type="diffuse"><rgb name="reflectance" value="0.1 0.2 0.3"/></bsdf></bsdf></shape>
        <shape type="sphere"><bsdf type="conductor"><rgb name="specular_reflectance" value="0.9"/></bsdf></shape>
        <shape type="sphere"><bsdf type="dielectric"><string name="int_ior" value="water"/><float name="ext_ior" value="1.1"/></bsdf></shape>
        <shape type="sphere"><bsdf type="dielectric"/></shape>
        <shape type="sphere"><bsdf type="diffuse"><float name="reflectance" value="0"/></bsdf>
            <emitter type="area"><rgb name="radiance" value="1, 2, 3"/></emitter></shape>"#;
    let loaded = parse(&scene_xml(body), &[]).expect("supported");
    let m: Vec<MaterialSpec> = loaded.scene.objects.iter().map(|o| o.material.clone()).collect();
    assert_eq!(m[0], MaterialSpec::Lambertian { albedo: [0.25; 3], one_sided: true });
    assert_eq!(m[1], MaterialSpec::Lambertian { albedo: [0.1, 0.2, 0.3], one_sided: false });
    assert_eq!(m[2], MaterialSpec::Metal { albedo: [0.9; 3], fuzz: 0.0, one_sided: true });
    assert_eq!(m[3], MaterialSpec::Dielectric { ior: 1.3330f32 as f64, ext_ior: Some(1.1) });
    // Mitsuba's defaults: BK7 inside, air outside.
    assert_eq!(m[4], MaterialSpec::Dielectric { ior: 1.5046f32 as f64, ext_ior: Some(1.000277f32 as f64) });
    assert_eq!(m[5], MaterialSpec::Emitter { radiance: [1.0, 2.0, 3.0] });
    // -D overrides a <default>.
    let loaded = parse(&scene_xml(body), &[("albedo", "0.75")]).expect("supported");
    assert_eq!(loaded.scene.objects[0].material, MaterialSpec::Lambertian { albedo: [0.75; 3], one_sided: true });
}

#[test]
fn sensor_film_filter_sampler_and_integrator() {
    let text = r#"<scene version="3.0.0">
        <integrator type="transient_path"><integer name="max_depth" value="6"/><integer name="rr_depth" value="3"/></integrator>
        <sensor type="perspective"><float name="fov" value="50"/><string name="fov_axis" value="smaller"/>
            <float name="near_clip" value="0.1"/>
            <sampler type="independent"><integer name="sample_count" value="32"/></sampler>
            <film type="transient_hdr_film"><integer name="width" value="40"/><integer name="height" value="30"/>
                <integer name="temporal_bins" value="100"/><float name="bin_width_opl" value="0.0299792458"/>
                <float name="start_opl" value="0.299792458"/><string name="pixel_format" value="rgb"/>
                <rfilter type="box"/></film></sensor>
        <shape type="sphere"/></scene>"#;
    let loaded = parse(text, &[]).expect("supported");
    let d = &loaded.defaults;
    assert_eq!((d.width, d.height, d.spp, d.bins), (Some(40), Some(30), Some(32), Some(100)));
    // 0.03 m of optical path is 100 ps; 0.3 m is 1000 ps.
    assert!((d.dt_ps.expect("dt") - 100.0).abs() < 1e-9 && (d.t0_ps.expect("t0") - 1000.0).abs() < 1e-9);
    assert_eq!((d.pulse, d.sigma_ps), (Some(PulseShape::Delta), Some(0.0)));
    assert_eq!((d.max_depth, d.russian_roulette_after), (Some(6), Some(2)));
    assert_eq!(loaded.warnings.len(), 1, "pixel_format is ignored with a warning");
    let c = &loaded.scene.camera;
    assert_eq!(
        (c.fov.map(|f| f.axis), c.near_clip_m, c.filter),
        (Some(FovAxis::Smaller), Some(0.1), PixelFilter::Box {})
    );
    // A steady film without an rfilter gets Mitsuba's Gaussian; tent keeps its radius.
    let steady = |film: &str| {
        parse(&scene_xml("<shape type=\"sphere\"/>").replace("</sensor>", &format!("{film}</sensor>")), &[])
    };
    let l = steady(r#"<film type="hdrfilm"><integer name="width" value="8"/></film>"#).expect("ok");
    assert_eq!(
        (l.scene.camera.filter, l.defaults.width, l.defaults.height, l.defaults.bins),
        (PixelFilter::Gaussian { stddev_px: 0.5 }, Some(8), Some(576), None)
    );
    let l = steady(r#"<film type="hdrfilm"><rfilter type="tent"><float name="radius" value="1.5"/></rfilter></film>"#)
        .expect("ok");
    assert_eq!(l.scene.camera.filter, PixelFilter::Tent { radius_px: 1.5 });
    // fov along x of a 2:1 image: tan(v/2) = tan(25°)/2.
    let f = lux_common::scene::FieldOfView { axis: FovAxis::X, deg: 50.0 };
    assert!((f.vertical_deg(2.0) - 2.0 * (25f64.to_radians().tan() / 2.0).atan().to_degrees()).abs() < 1e-12);
    let f = lux_common::scene::FieldOfView { axis: FovAxis::Diagonal, deg: 50.0 };
    assert!((f.vertical_deg(4.0 / 3.0) - 2.0 * (25f64.to_radians().tan() * 0.6).atan().to_degrees()).abs() < 1e-12);
}

/// Each refusal names the element, the plugin and the line it is on.
#[test]
fn refusals_name_element_plugin_and_line() {
    let cases: [(&str, &str, &str); 14] = [
        (r#"<shape type="cylinder"/>"#, "shape", "cylinder"),
        (r#"<shape type="sphere"><bsdf type="roughconductor"/></shape>"#, "bsdf", "roughconductor"),
        (
            r#"<shape type="sphere"><bsdf type="conductor"><string name="material" value="Au"/></bsdf></shape>"#,
            "bsdf",
            "conductor",
        ),
        (
            r#"<shape type="sphere"><bsdf type="diffuse"><spectrum name="reflectance" value="0.5"/></bsdf></shape>"#,
            "bsdf",
            "diffuse",
        ),
        (
            r#"<shape type="sphere"><bsdf type="diffuse"><float name="roughness" value="0.5"/></bsdf></shape>"#,
            "bsdf",
            "diffuse",
        ),
        (
            r#"<shape type="sphere"><emitter type="area"><rgb name="radiance" value="1"/></emitter></shape>"#,
            "shape",
            "sphere",
        ),
        (r#"<shape type="sphere"><emitter type="spot"/></shape>"#, "emitter", "spot"),
        (r#"<emitter type="constant"/>"#, "emitter", "constant"),
        (r#"<shape type="sphere"><boolean name="flip_normals" value="true"/></shape>"#, "shape", "sphere"),
        (r#"<shape type="sphere"><transform name="to_world"><scale x="2"/></transform></shape>"#, "shape", "sphere"),
        (r#"<integrator type="volpath"/><shape type="sphere"/>"#, "integrator", "volpath"),
        (
            r#"<integrator type="transient_path"><boolean name="camera_unwarp" value="true"/></integrator><shape type="sphere"/>"#,
            "integrator",
            "transient_path",
        ),
        (r#"<texture type="bitmap"/>"#, "texture", "bitmap"),
        (r#"<shape type="obj"><string name="filename" value="../escape.obj"/></shape>"#, "shape", "obj"),
    ];
    for (body, element, plugin) in cases {
        let text = scene_xml(body);
        let marker = format!("type=\"{plugin}\"");
        let line = 1 + text[..text.find(&marker).expect("marker")].matches('\n').count() as u32;
        match parse(&text, &[]) {
            Err(SceneFileError::Refused { file, line: l, element: e, plugin: p, reason }) => {
                assert_eq!((file.as_str(), l, e.as_str(), p.as_str()), ("test.xml", line, element, plugin), "{reason}");
                let message = SceneFileError::Refused { file, line: l, element: e, plugin: p, reason }.to_string();
                assert!(message.starts_with(&format!("test.xml:{line}: <{element} type=\"{plugin}\">: ")), "{message}");
            }
            other => panic!("{body}: {other:?}"),
        }
    }
    // The sensor's refusals, and a transient film with Mitsuba's default filter.
    for (sensor, plugin) in [
        (SENSOR.replace("perspective", "orthographic"), "orthographic"),
        (SENSOR.replace("</sensor>", r#"<film type="transient_hdr_film"/></sensor>"#), "transient_hdr_film"),
        (SENSOR.replace("</sensor>", r#"<film type="hdrfilm"><rfilter type="lanczos"/></film></sensor>"#), "lanczos"),
        (SENSOR.replace(r#"up="0, 1, 0"/>"#, r#"up="0, 1, 0"/><scale x="-1"/>"#), "perspective"),
    ] {
        let text = format!("<scene version=\"3.0.0\">\n{sensor}\n<shape type=\"sphere\"/></scene>");
        let e = parse(&text, &[]).expect_err("refused");
        assert!(matches!(&e, SceneFileError::Refused { plugin: p, .. } if p == plugin), "{e}");
    }
    // Malformed XML and unknown parameters name their line too.
    let e = parse("<scene>\n<shape type=\"sphere\">\n</scene>", &[]).expect_err("malformed");
    assert!(matches!(e, SceneFileError::Xml { line: 3, .. }), "{e}");
    let e = parse(&scene_xml(r#"<shape type="sphere"><float name="radius" value="$r"/></shape>"#), &[])
        .expect_err("undefined");
    assert!(e.to_string().contains("$r"), "{e}");
}

/// The shipped twin is the XML's translation, field for field.
#[test]
fn cornell_box_json_twin_is_the_xml() {
    let xml = lux_common::scene_file::load(&scenes_dir().join("cornell-box.xml"), &BTreeMap::new()).expect("loads");
    let json = SceneSpec::from_json(&std::fs::read_to_string(scenes_dir().join("cornell-box.json")).expect("shipped"))
        .expect("parses");
    assert_eq!(xml.scene, json);
}
