//! `openapi.json` against the Rust types it documents: every field of the
//! job spec, the settings and the scene is in the schema, every schema
//! `default` is what the server does with an absent field, and every bound is
//! the constant validation uses (and validation accepts the bound and refuses
//! just past it). `scripts/api-conformance.sh` checks the running server
//! against the same document from outside.

use crate::support::{client, free_port, start_coordinator, temp_dir};
use lux_common::filter::{MAX_FILTER_RADIUS_PX, PixelFilter};
use lux_common::job::{JobSpec, MAX_TILE, MAX_UNITS};
use lux_common::sampler::Sampler;
use lux_common::scene::{
    CameraSpec, FieldOfView, FovAxis, FsAssets, MAX_OBJECTS, MaterialSpec, MatrixRows, MeshRef, ObjectSpec, SceneSpec,
    ShapeSpec, gilded_room_spec, sha256_hex,
};
use lux_common::settings::{
    MAX_ABS_T0_PS, MAX_BINS, MAX_DEPTH, MAX_DT_PS, MAX_EXPOSURE_STOPS, MAX_IMAGE_EDGE, MAX_SIGMA_PS, MAX_SPP,
    RenderSettingsSpec,
};
use serde_json::{Value, json};
use std::collections::BTreeSet;

const OPENAPI: &str = include_str!("../../openapi.json");

fn doc() -> Value {
    serde_json::from_str(OPENAPI).expect("openapi.json is JSON")
}

/// `components.schemas[name]`, following a `$ref` or a one-element `allOf` wrapper.
fn schema<'a>(doc: &'a Value, name: &str) -> &'a Value {
    let s = &doc["components"]["schemas"][name];
    assert!(s.is_object(), "openapi.json has no schema {name}");
    s
}

fn resolve<'a>(doc: &'a Value, s: &'a Value) -> &'a Value {
    let s = match s["allOf"].as_array() {
        Some(all) if all.len() == 1 => &all[0],
        _ => s,
    };
    match s["$ref"].as_str() {
        Some(r) => schema(doc, r.strip_prefix("#/components/schemas/").expect("a local $ref")),
        None => s,
    }
}

fn property<'a>(s: &'a Value, field: &str) -> &'a Value {
    let p = &s["properties"][field];
    assert!(p.is_object(), "the schema has no property {field}: {s}");
    p
}

fn property_names(s: &Value) -> BTreeSet<String> {
    s["properties"].as_object().expect("properties").keys().cloned().collect()
}

fn keys(v: &Value) -> BTreeSet<String> {
    v.as_object().expect("an object").keys().cloned().collect()
}

/// JSON values equal as the schema means them: 40 and 40.0 are the same number.
fn same(a: &Value, b: &Value) -> bool {
    match (a, b) {
        (Value::Number(x), Value::Number(y)) => match (x.as_u64(), y.as_u64(), x.as_i64(), y.as_i64()) {
            (Some(x), Some(y), _, _) => x == y,
            (_, _, Some(x), Some(y)) => x == y,
            _ => x.as_f64() == y.as_f64(),
        },
        (Value::Array(x), Value::Array(y)) => x.len() == y.len() && x.iter().zip(y).all(|(x, y)| same(x, y)),
        (Value::Object(x), Value::Object(y)) => {
            x.len() == y.len() && x.iter().all(|(k, v)| y.get(k).is_some_and(|w| same(v, w)))
        }
        _ => a == b,
    }
}

/// A settings value in which no field is skipped when written (`auto_window`
/// is left out when false, `sampler` when independent, `exposure_stops`
/// when 0), so its JSON names every field.
fn settings_with_every_field() -> Value {
    let spec =
        RenderSettingsSpec { auto_window: true, sampler: Sampler::Sobol, exposure_stops: 1.0, ..Default::default() };
    let v = serde_json::to_value(spec).expect("settings serialise");
    let default_keys = keys(&serde_json::to_value(RenderSettingsSpec::default()).expect("settings serialise"));
    assert!(keys(&v).is_superset(&default_keys));
    v
}

#[test]
fn settings_schema_lists_every_field_and_only_those() {
    let doc = doc();
    let settings = schema(&doc, "Settings");
    assert_eq!(property_names(settings), keys(&settings_with_every_field()));
    assert_eq!(settings["additionalProperties"], json!(false), "the type denies unknown fields");
    // And each schema property is a field the type reads (it denies unknown ones).
    for (field, p) in settings["properties"].as_object().expect("properties") {
        let one = object(field, p["default"].clone());
        serde_json::from_value::<RenderSettingsSpec>(one.clone()).unwrap_or_else(|e| panic!("{one}: {e}"));
    }
}

/// The schema's `default` of a settings field is what the server does when
/// the field is absent. For every field but `sampler` that is the type's
/// `Default`; a JSON without `sampler` means independent (the jobs from
/// before the choice), while `Default` (what the CLI sends) is Sobol.
#[test]
fn settings_defaults_are_the_rust_defaults() {
    let doc = doc();
    let settings = schema(&doc, "Settings");
    let absent: RenderSettingsSpec = serde_json::from_str("{}").expect("an empty settings object is valid");
    assert_eq!(absent.sampler, Sampler::unspecified());
    assert_eq!(RenderSettingsSpec { sampler: Sampler::default(), ..absent.clone() }, RenderSettingsSpec::default());

    let mut expected = serde_json::to_value(RenderSettingsSpec::default()).expect("settings serialise");
    // Left out when false, so not in the JSON above.
    expected["auto_window"] = json!(absent.auto_window);
    expected["exposure_stops"] = json!(absent.exposure_stops);
    expected["sampler"] = serde_json::to_value(absent.sampler).expect("sampler serialises");
    for field in keys(&settings_with_every_field()) {
        let documented = &property(settings, &field)["default"];
        assert!(
            same(documented, &expected[&field]),
            "Settings.{field}: openapi.json says default {documented}, the server uses {}",
            expected[&field]
        );
    }
}

#[test]
fn job_spec_schema_lists_every_field_with_its_default() {
    let doc = doc();
    let job = schema(&doc, "JobSpec");
    let every = serde_json::to_value(JobSpec { batch_spp: Some(1), ..Default::default() }).expect("spec serialises");
    assert_eq!(property_names(job), keys(&every));
    assert_eq!(job["additionalProperties"], json!(false), "the type denies unknown fields");

    let defaults = serde_json::to_value(JobSpec::default()).expect("spec serialises");
    let absent: JobSpec = serde_json::from_str("{}").expect("an empty job is valid");
    assert_eq!(absent, JobSpec::default());
    for field in keys(&every) {
        let p = property(job, &field);
        if field == "settings" {
            // Documented field by field (above).
            assert_eq!(p["$ref"], "#/components/schemas/Settings");
            continue;
        }
        assert!(
            same(&p["default"], &defaults[&field]),
            "JobSpec.{field}: openapi.json says default {}, the server uses {}",
            p["default"],
            defaults[&field]
        );
    }
    assert!(same(&property(job, "scene")["default"], &serde_json::to_value(gilded_room_spec()).expect("scene")));
}

/// A field the server writes as null (`GET /v1/jobs/{id}/spec` answers
/// `batch_spp: null`) is `nullable` in the schema.
#[test]
fn fields_written_as_null_are_nullable() {
    let doc = doc();
    let spec = serde_json::to_value(JobSpec::default()).expect("spec serialises");
    let mut nulls = 0;
    for (name, value) in [("JobSpec", &spec), ("Settings", &spec["settings"])] {
        for (field, v) in value.as_object().expect("an object") {
            if v.is_null() {
                nulls += 1;
                assert_eq!(property(schema(&doc, name), field)["nullable"], json!(true), "{name}.{field}");
            }
        }
    }
    assert!(nulls >= 1, "the default spec writes batch_spp as null");
}

/// `{field: value}`.
fn object(field: &str, value: Value) -> Value {
    Value::Object([(field.to_string(), value)].into_iter().collect())
}

/// Validation's verdict on settings JSON `{field: value}` (a value the type
/// cannot hold is refused too). Values go in as JSON values, not text, so a
/// double is exactly the one meant.
fn settings_accept(field: &str, value: Value) -> bool {
    serde_json::from_value::<RenderSettingsSpec>(object(field, value)).is_ok_and(|s| s.validate().is_ok())
}

fn job_accepts(field: &str, value: Value) -> bool {
    serde_json::from_value::<JobSpec>(object(field, value)).is_ok_and(|s| s.validate().is_ok())
}

/// The next double away from zero (past a bound).
fn past(x: f64) -> f64 {
    if x == 0.0 { -f64::MIN_POSITIVE } else { f64::from_bits(x.to_bits() + 1) }
}

/// Checks a property's bounds against the constants, and validation against
/// the bounds: the bound itself is accepted (unless exclusive), the next
/// value past it refused.
fn check_bounds(
    name: &str,
    p: &Value,
    (min, max): (Value, Value),
    exclusive_min: bool,
    accepts: impl Fn(Value) -> bool,
) {
    assert!(same(&p["minimum"], &min), "{name}: openapi.json minimum {} but validation uses {min}", p["minimum"]);
    assert!(same(&p["maximum"], &max), "{name}: openapi.json maximum {} but validation uses {max}", p["maximum"]);
    assert_eq!(p["exclusiveMinimum"].as_bool().unwrap_or(false), exclusive_min, "{name}: exclusiveMinimum");
    assert!(p["exclusiveMaximum"].is_null(), "{name}: no bound here is exclusive at the top");
    if p["type"] == "integer" {
        let (lo, hi) = (min.as_u64().expect("integer bounds are ≥ 0"), max.as_u64().expect("integer"));
        assert!(accepts(json!(lo)) && accepts(json!(hi)), "{name}: validation refuses a bound");
        // Past u64::MAX the JSON number is no u64 (serde_json reads it as a double).
        let above: Value = serde_json::from_str(&(u128::from(hi) + 1).to_string()).expect("a JSON number");
        assert!(!accepts(above), "{name}: validation accepts {}", u128::from(hi) + 1);
        if let Some(below) = lo.checked_sub(1) {
            assert!(!accepts(json!(below)), "{name}: validation accepts {below}");
        }
    } else {
        let (lo, hi) = (min.as_f64().expect("number"), max.as_f64().expect("number"));
        assert!(accepts(json!(hi)), "{name}: validation refuses {hi}");
        assert!(!accepts(json!(past(hi))), "{name}: validation accepts {}", past(hi));
        assert_eq!(accepts(json!(lo)), !exclusive_min, "{name}: validation at the minimum {lo}");
        assert!(!accepts(json!(past(lo))), "{name}: validation accepts {}", past(lo));
    }
}

#[test]
fn bounds_are_the_ones_validation_enforces() {
    let doc = doc();
    let settings = schema(&doc, "Settings");
    let integer_bounds: [(&str, u64, u64); 6] = [
        ("width", 1, MAX_IMAGE_EDGE.into()),
        ("height", 1, MAX_IMAGE_EDGE.into()),
        ("spp", 1, MAX_SPP),
        ("bins", 1, MAX_BINS.into()),
        ("max_depth", 1, MAX_DEPTH.into()),
        ("seed", 0, u64::MAX),
    ];
    for (field, min, max) in integer_bounds {
        check_bounds(field, property(settings, field), (json!(min), json!(max)), false, |v| settings_accept(field, v));
    }
    let number_bounds = [
        ("dt_ps", 0.0, MAX_DT_PS, true),
        ("t0_ps", -MAX_ABS_T0_PS, MAX_ABS_T0_PS, false),
        ("sigma_ps", 0.0, MAX_SIGMA_PS, false),
        ("exposure_stops", -MAX_EXPOSURE_STOPS, MAX_EXPOSURE_STOPS, false),
    ];
    for (field, min, max, exclusive) in number_bounds {
        check_bounds(field, property(settings, field), (json!(min), json!(max)), exclusive, |v| {
            settings_accept(field, v)
        });
    }
    // Every settings field is bounded or an enumeration.
    for field in keys(&settings_with_every_field()) {
        let p = property(settings, &field);
        assert!(
            p.get("maximum").is_some() || p.get("enum").is_some() || p["type"] == "boolean",
            "Settings.{field} states no bounds: {p}"
        );
    }

    let job = schema(&doc, "JobSpec");
    check_bounds("tile", property(job, "tile"), (json!(1), json!(MAX_TILE)), false, |v| job_accepts("tile", v));
    // batch_spp ≤ spp ≤ MAX_SPP; the rule across the two is in the description.
    let batch = property(job, "batch_spp");
    assert!(same(&batch["minimum"], &json!(1)) && same(&batch["maximum"], &json!(MAX_SPP)), "{batch}");
    assert!(!job_accepts("batch_spp", json!(0)));
    assert!(!job_accepts("batch_spp", json!(RenderSettingsSpec::default().spp + 1)), "batch_spp ≤ spp");
    assert!(batch["description"].as_str().is_some_and(|d| d.contains("settings.spp")), "{batch}");
    // Rules across fields are listed where the schema cannot state them.
    let described = job["description"].as_str().expect("JobSpec description");
    assert!(described.contains(&MAX_UNITS.to_string()), "the unit limit {MAX_UNITS}: {described}");
    assert!(described.contains("auto_window"), "{described}");
    let objects = property(schema(&doc, "Scene"), "objects");
    assert!(same(&objects["maxItems"], &json!(MAX_OBJECTS)), "{objects}");
    assert!(schema(&doc, "Scene")["description"].as_str().is_some_and(|d| d.contains("look_from")));
    assert!(doc["paths"]["/v1/jobs"]["post"]["responses"]["422"].is_object(), "POST /v1/jobs documents 422");
}

/// The one schema in a `oneOf` whose `type` tag is `tag`.
fn tagged<'a>(doc: &'a Value, one_of: &'a Value, tag: &str) -> &'a Value {
    let found: Vec<&Value> = one_of["oneOf"]
        .as_array()
        .expect("oneOf")
        .iter()
        .map(|s| resolve(doc, s))
        .filter(|s| s["properties"]["type"]["enum"] == json!([tag]))
        .collect();
    assert_eq!(found.len(), 1, "one schema tagged {tag}");
    found[0]
}

/// The names serde's error lists after "expected" (every variant of an
/// enum, every field of a struct that denies unknown ones), so the list
/// comes from the type itself.
fn expected_names(error: &str) -> BTreeSet<String> {
    let (_, expected) = error.split_once("expected").unwrap_or_else(|| panic!("no expected list: {error}"));
    expected.split('`').skip(1).step_by(2).map(String::from).collect()
}

/// Every tag of a `type`-tagged enum, as serde refuses an unknown one.
fn every_tag<T: serde::de::DeserializeOwned + std::fmt::Debug>() -> BTreeSet<String> {
    let error = serde_json::from_value::<T>(json!({ "type": "no such variant" })).expect_err("an unknown tag");
    expected_names(&error.to_string())
}

/// Every field of a struct (or struct variant) that denies unknown fields.
fn every_field<T: serde::de::DeserializeOwned + std::fmt::Debug>(v: &Value) -> BTreeSet<String> {
    let mut v = v.clone();
    v["no such field"] = json!(1);
    let error = serde_json::from_value::<T>(v).expect_err("an unknown field");
    expected_names(&error.to_string())
}

/// Checks one schema against a value of `T` with every field set: the same
/// properties, `required` the fields serde cannot do without, and unknown
/// fields refused by both or by neither.
fn check_object<T: serde::de::DeserializeOwned + std::fmt::Debug>(what: &str, s: &Value, v: &Value) {
    assert_eq!(property_names(s), keys(v), "{what}: the schema's properties are the type's fields");
    assert_eq!(s["type"], "object", "{what}: body.rs finds arrays by `type: object`");
    // The schema says what serde does (a unit variant of a tagged enum
    // would accept unknown fields; the box filter is `Box {}` for that).
    let mut extra = v.clone();
    extra["no such field"] = json!(1);
    let denies = serde_json::from_value::<T>(extra).is_err();
    assert_eq!(
        s["additionalProperties"] == json!(false),
        denies,
        "{what}: additionalProperties false iff serde denies unknown fields"
    );
    serde_json::from_value::<T>(v.clone()).unwrap_or_else(|e| panic!("{what}: {v}: {e}"));
    let needed: BTreeSet<String> = keys(v)
        .into_iter()
        .filter(|k| {
            let mut less = v.clone();
            less.as_object_mut().expect("an object").remove(k);
            serde_json::from_value::<T>(less).is_err()
        })
        .collect();
    let required: BTreeSet<String> =
        s["required"].as_array().expect("required").iter().map(|r| r.as_str().expect("name").into()).collect();
    assert_eq!(required, needed, "{what}: required is what serde requires");
}

/// Checks a `oneOf` of `type`-tagged schemas against the enum `T`: one
/// schema per variant (all of serde's tags), each checked as by `check_object`.
fn check_tagged<T: serde::de::DeserializeOwned + std::fmt::Debug>(
    doc: &Value,
    what: &str,
    one_of: &Value,
    values: &[Value],
) {
    let tags: BTreeSet<String> = values.iter().map(|v| v["type"].as_str().expect("tagged").to_string()).collect();
    assert_eq!(tags, every_tag::<T>(), "{what}: the test names every variant");
    assert_eq!(one_of["oneOf"].as_array().expect("oneOf").len(), values.len(), "{what}: one schema per variant");
    for v in values {
        let tag = v["type"].as_str().expect("tagged");
        check_object::<T>(&format!("{what} {tag}"), tagged(doc, one_of, tag), v);
    }
}

/// A 4 × 4 matrix as rows, and its schema: four rows of four numbers.
fn check_matrix_rows(doc: &Value, what: &str, s: &Value) {
    let m = resolve(doc, s);
    assert_eq!(m["type"], "array", "{what}");
    assert!(same(&m["minItems"], &json!(4)) && same(&m["maxItems"], &json!(4)), "{what}: four rows");
    let row = &m["items"];
    assert_eq!(row["type"], "array", "{what}");
    assert!(same(&row["minItems"], &json!(4)) && same(&row["maxItems"], &json!(4)), "{what}: four columns");
    assert_eq!(row["items"]["type"], "number", "{what}");
}

const SHA: &str = "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad";

fn rows() -> MatrixRows {
    [[2.0, 0.0, 0.0, 1.0], [0.0, 2.0, 0.0, 0.0], [0.0, 0.0, 2.0, 0.0], [0.0, 0.0, 0.0, 1.0]]
}

/// Every shape variant, every optional field set (so none is skipped when written).
fn every_shape() -> Vec<ShapeSpec> {
    vec![
        ShapeSpec::Sphere { center: [0.0; 3], radius: 1.0 },
        ShapeSpec::Quad { corner: [0.0; 3], edge_u: [1.0, 0.0, 0.0], edge_v: [0.0, 1.0, 0.0] },
        ShapeSpec::Disk { to_world: rows() },
        ShapeSpec::Cube { to_world: rows() },
        ShapeSpec::Mesh {
            file: MeshRef { file: "meshes/a.ply".into(), sha256: SHA.into() },
            face_normals: true,
            to_world: Some(rows()),
        },
    ]
}

fn every_material() -> Vec<MaterialSpec> {
    vec![
        MaterialSpec::Lambertian { albedo: [0.5; 3], one_sided: true },
        MaterialSpec::Metal { albedo: [0.5; 3], fuzz: 0.1, one_sided: true },
        MaterialSpec::Dielectric { ior: 1.5, ext_ior: Some(1.33) },
        MaterialSpec::Emitter { radiance: [1.0; 3] },
    ]
}

fn every_filter() -> Vec<PixelFilter> {
    vec![PixelFilter::Box {}, PixelFilter::Tent { radius_px: 1.0 }, PixelFilter::Gaussian { stddev_px: 0.5 }]
}

fn to_values<T: serde::Serialize>(values: &[T]) -> Vec<Value> {
    values.iter().map(|v| serde_json::to_value(v).expect("serialises")).collect()
}

#[test]
fn scene_schema_lists_every_field() {
    let doc = doc();
    // Both fields of view, which validation refuses together; serde reads
    // them, and the schema must name each.
    let camera = CameraSpec {
        look_from: [0.0, 0.0, 1.0],
        look_at: [0.0; 3],
        up: [0.0, 1.0, 0.0],
        vfov_deg: Some(40.0),
        fov: Some(FieldOfView { axis: FovAxis::Diagonal, deg: 40.0 }),
        near_clip_m: Some(0.1),
        filter: PixelFilter::Tent { radius_px: 1.0 },
    };
    let object =
        ObjectSpec { name: Some("n".into()), shape: every_shape()[0].clone(), material: every_material()[0].clone() };
    let spec = SceneSpec { camera, objects: vec![object] };
    let scene = resolve(&doc, property(schema(&doc, "JobSpec"), "scene"));
    let v = serde_json::to_value(&spec).expect("scene serialises");
    check_object::<SceneSpec>("Scene", scene, &v);
    assert_eq!(keys(&v), every_field::<SceneSpec>(&v));

    let camera_schema = resolve(&doc, property(scene, "camera"));
    check_object::<CameraSpec>("Camera", camera_schema, &v["camera"]);
    assert_eq!(keys(&v["camera"]), every_field::<CameraSpec>(&v["camera"]), "the camera value sets every field");

    let fov_schema = resolve(&doc, property(camera_schema, "fov"));
    check_object::<FieldOfView>("FieldOfView", fov_schema, &v["camera"]["fov"]);
    let axes = [FovAxis::X, FovAxis::Y, FovAxis::Diagonal, FovAxis::Smaller, FovAxis::Larger];
    let axis_names: BTreeSet<String> =
        axes.iter().map(|a| serde_json::to_value(a).expect("axis").as_str().expect("a string").into()).collect();
    let refused = serde_json::from_value::<FovAxis>(json!("no such axis")).expect_err("an unknown axis");
    assert_eq!(axis_names, expected_names(&refused.to_string()), "the test names every axis");
    let documented: BTreeSet<String> = property(fov_schema, "axis")["enum"]
        .as_array()
        .expect("an enum")
        .iter()
        .map(|a| a.as_str().expect("a string").into())
        .collect();
    assert_eq!(documented, axis_names, "FieldOfView.axis");

    check_tagged::<PixelFilter>(&doc, "filter", property(camera_schema, "filter"), &to_values(&every_filter()));

    let object_schema = resolve(&doc, &property(scene, "objects")["items"]);
    check_object::<ObjectSpec>("SceneObject", object_schema, &v["objects"][0]);
    assert_eq!(keys(&v["objects"][0]), every_field::<ObjectSpec>(&v["objects"][0]));
    let shapes = property(object_schema, "shape");
    let materials = property(object_schema, "material");
    check_tagged::<ShapeSpec>(&doc, "shape", shapes, &to_values(&every_shape()));
    check_tagged::<MaterialSpec>(&doc, "material", materials, &to_values(&every_material()));
    // Where serde lists a variant's fields (a flattened one it cannot), the value sets each.
    for v in to_values(&every_shape()).iter().filter(|v| v["type"] != "mesh") {
        let mut fields = every_field::<ShapeSpec>(v);
        fields.insert("type".into());
        assert_eq!(keys(v), fields, "{v}");
    }
    for v in to_values(&every_material()) {
        let mut fields = every_field::<MaterialSpec>(&v);
        fields.insert("type".into());
        assert_eq!(keys(&v), fields, "{v}");
    }
    for v in to_values(&every_filter()).iter().filter(|v| v["type"] != "box") {
        let mut fields = every_field::<PixelFilter>(v);
        fields.insert("type".into());
        assert_eq!(keys(v), fields, "{v}");
    }
    // The mesh's own fields besides MeshRef's (flattened into it).
    let mesh_ref = serde_json::to_value(MeshRef { file: "a.obj".into(), sha256: SHA.into() }).expect("MeshRef");
    assert_eq!(keys(&mesh_ref), every_field::<MeshRef>(&mesh_ref));
    assert!(property_names(tagged(&doc, shapes, "mesh")).is_superset(&keys(&mesh_ref)));

    for tag in ["disk", "cube"] {
        check_matrix_rows(&doc, tag, property(tagged(&doc, shapes, tag), "to_world"));
    }
    check_matrix_rows(&doc, "mesh", property(tagged(&doc, shapes, "mesh"), "to_world"));
    // Rows, as serde writes them: `rows()[0]` is the first row.
    assert_eq!(v_of(&every_shape()[2])["to_world"][0], json!(rows()[0]));
}

fn v_of<T: serde::Serialize>(v: &T) -> Value {
    serde_json::to_value(v).expect("serialises")
}

/// A valid scene with a sphere, a quad, a disk and a cube, each material
/// once; the bound tests change one field of it at a time.
fn base_scene() -> Value {
    json!({
        "camera": { "look_from": [0.0, 0.0, 5.0], "look_at": [0.0, 0.0, 0.0], "up": [0.0, 1.0, 0.0], "vfov_deg": 40.0 },
        "objects": [
            { "shape": { "type": "sphere", "center": [0.0, 0.0, 0.0], "radius": 1.0 },
              "material": { "type": "lambertian", "albedo": [0.5, 0.5, 0.5] } },
            { "shape": { "type": "quad", "corner": [0.0, 0.0, 0.0], "edge_u": [1.0, 0.0, 0.0], "edge_v": [0.0, 1.0, 0.0] },
              "material": { "type": "metal", "albedo": [0.5, 0.5, 0.5], "fuzz": 0.1 } },
            { "shape": { "type": "disk", "to_world": rows() },
              "material": { "type": "dielectric", "ior": 1.5 } },
            { "shape": { "type": "cube", "to_world": rows() },
              "material": { "type": "emitter", "radiance": [1.0, 1.0, 1.0] } }
        ]
    })
}

/// Validation's verdict on `base_scene()` with `value` at the JSON pointer `at`.
fn scene_accepts(base: &Value, at: &str, value: Value) -> bool {
    let mut scene = base.clone();
    let (parent, field) = at.rsplit_once('/').expect("a pointer");
    match scene.pointer_mut(parent).expect("the parent exists") {
        Value::Array(a) => a[field.parse::<usize>().expect("an index")] = value,
        parent => parent[field] = value,
    }
    serde_json::from_value::<SceneSpec>(scene).is_ok_and(|s| s.validate().is_ok())
}

/// As `check_bounds`, for a scene field that may be exclusive at either end
/// or have no maximum (then the largest double is accepted).
fn check_scene_bounds(
    name: &str,
    p: &Value,
    (min, max): (f64, Option<f64>),
    (exclusive_min, exclusive_max): (bool, bool),
    accepts: impl Fn(Value) -> bool,
) {
    assert!(
        same(&p["minimum"], &json!(min)),
        "{name}: openapi.json minimum {} but validation uses {min}",
        p["minimum"]
    );
    assert_eq!(p["exclusiveMinimum"].as_bool().unwrap_or(false), exclusive_min, "{name}: exclusiveMinimum");
    assert_eq!(accepts(json!(min)), !exclusive_min, "{name}: validation at the minimum {min}");
    let below = if min == 0.0 { -f64::MIN_POSITIVE } else { f64::from_bits(min.to_bits() - 1) };
    assert!(!accepts(json!(below)), "{name}: validation accepts {below}");
    assert_eq!(p["exclusiveMaximum"].as_bool().unwrap_or(false), exclusive_max, "{name}: exclusiveMaximum");
    match max {
        Some(max) => {
            assert!(
                same(&p["maximum"], &json!(max)),
                "{name}: openapi.json maximum {} but validation uses {max}",
                p["maximum"]
            );
            assert_eq!(accepts(json!(max)), !exclusive_max, "{name}: validation at the maximum {max}");
            assert!(!accepts(json!(past(max))), "{name}: validation accepts {}", past(max));
        }
        None => {
            assert!(p["maximum"].is_null(), "{name}: validation states no maximum");
            assert!(accepts(json!(f64::MAX)), "{name}: validation refuses {}", f64::MAX);
        }
    }
}

#[test]
fn scene_bounds_are_the_ones_validation_enforces() {
    let doc = doc();
    let base = base_scene();
    assert!(scene_accepts(&base, "/objects/0/shape/radius", json!(1.0)), "the base scene is valid");
    let with_camera = |change: &dyn Fn(&mut serde_json::Map<String, Value>)| {
        let mut s = base.clone();
        change(s["camera"].as_object_mut().expect("camera"));
        s
    };
    let with_fov = with_camera(&|c| {
        c.remove("vfov_deg");
        c.insert("fov".into(), json!({ "axis": "x", "deg": 40.0 }));
    });
    let with_tent = with_camera(&|c| {
        c.insert("filter".into(), json!({ "type": "tent", "radius_px": 1.0 }));
    });
    let with_gaussian = with_camera(&|c| {
        c.insert("filter".into(), json!({ "type": "gaussian", "stddev_px": 0.5 }));
    });
    let camera = schema(&doc, "Camera");
    let shapes = property(schema(&doc, "SceneObject"), "shape");
    let materials = property(schema(&doc, "SceneObject"), "material");
    let fov = resolve(&doc, property(camera, "fov"));
    let filters = property(camera, "filter");
    let material = |tag: &str, field: &str| property(tagged(&doc, materials, tag), field);
    let r = MAX_FILTER_RADIUS_PX;
    // (where in the scene, its schema, the scene it goes in, (min, max), (exclusive min, exclusive max))
    let cases = [
        ("/camera/vfov_deg", property(camera, "vfov_deg"), &base, (0.0, Some(180.0)), (true, true)),
        ("/camera/fov/deg", property(fov, "deg"), &with_fov, (0.0, Some(180.0)), (true, true)),
        ("/camera/near_clip_m", property(camera, "near_clip_m"), &base, (0.0, None), (false, false)),
        (
            "/camera/filter/radius_px",
            property(tagged(&doc, filters, "tent"), "radius_px"),
            &with_tent,
            (0.0, Some(r)),
            (true, false),
        ),
        (
            "/camera/filter/stddev_px",
            property(tagged(&doc, filters, "gaussian"), "stddev_px"),
            &with_gaussian,
            (0.0, Some(r / 4.0)),
            (true, false),
        ),
        (
            "/objects/0/shape/radius",
            property(tagged(&doc, shapes, "sphere"), "radius"),
            &base,
            (0.0, None),
            (true, false),
        ),
        (
            "/objects/0/material/albedo/1",
            &material("lambertian", "albedo")["items"],
            &base,
            (0.0, Some(1.0)),
            (false, false),
        ),
        (
            "/objects/1/material/albedo/1",
            &material("metal", "albedo")["items"],
            &base,
            (0.0, Some(1.0)),
            (false, false),
        ),
        ("/objects/1/material/fuzz", material("metal", "fuzz"), &base, (0.0, Some(1.0)), (false, false)),
        ("/objects/2/material/ior", material("dielectric", "ior"), &base, (1.0, Some(10.0)), (false, false)),
        ("/objects/2/material/ext_ior", material("dielectric", "ext_ior"), &base, (1.0, Some(10.0)), (false, false)),
        (
            "/objects/3/material/radiance/1",
            &material("emitter", "radiance")["items"],
            &base,
            (0.0, None),
            (false, false),
        ),
    ];
    for (at, p, base, bounds, exclusive) in cases {
        check_scene_bounds(at, p, bounds, exclusive, |v| scene_accepts(base, at, v));
    }
    let objects = property(schema(&doc, "Scene"), "objects");
    assert!(same(&objects["minItems"], &json!(1)), "{objects}");
    assert!(!scene_accepts(&base, "/objects", json!([])));

    // The mesh's name and hash: the rules MeshRef::check applies.
    let mesh = tagged(&doc, shapes, "mesh");
    let sha = property(mesh, "sha256");
    assert_eq!(sha["pattern"], "^[0-9a-f]{64}$");
    let file = property(mesh, "file");
    assert!(same(&file["minLength"], &json!(1)) && same(&file["maxLength"], &json!(1024)), "{file}");
    let ok = |file: &str, sha256: &str| MeshRef { file: file.into(), sha256: sha256.into() }.check().is_ok();
    assert!(ok("a.ply", SHA) && ok(&format!("{}.obj", "a".repeat(1020)), SHA));
    assert!(!ok("", SHA) && !ok(&format!("{}.obj", "a".repeat(1021)), SHA), "1 to 1024 bytes");
    assert!(!ok("a.ply", &SHA.to_uppercase()) && !ok("a.ply", &SHA[1..]), "64 lowercase hex digits");
    let described = file["description"].as_str().expect("the path rules");
    for rule in ["1024 bytes", "..", "NUL", ".obj", ".ply"] {
        assert!(described.contains(rule), "Mesh.file: {rule}: {described}");
    }
    // A coordinator reads a job's meshes from its store by hash: a mesh not
    // uploaded first is refused, naming the upload, and the schema says so.
    let mut with_mesh = base.clone();
    with_mesh["objects"][0]["shape"] = v_of(&every_shape()[4]);
    let empty_store = lux_coordinator::store::StoreAssets::of_root(&std::env::temp_dir().join("lux-no-such-store"));
    let refused = serde_json::from_value::<SceneSpec>(with_mesh)
        .expect("serde reads it")
        .validate_with(&empty_store)
        .expect_err("a mesh that was not uploaded");
    assert!(refused.to_string().contains("PUT /v1/assets/"), "{refused}");
    let scene_described = schema(&doc, "Scene")["description"].as_str().expect("description");
    assert!(scene_described.contains("PUT /v1/assets/"), "{scene_described}");
}

/// A scene field's `default` is what validation makes of the field absent.
#[test]
fn scene_defaults_are_what_absent_fields_mean() {
    let doc = doc();
    let validated =
        |s: &Value| serde_json::from_value::<SceneSpec>(s.clone()).expect("serde").validate().expect("valid");
    let base = base_scene();
    let absent = validated(&base);
    let camera = schema(&doc, "Camera");
    let mut with = base.clone();
    with["camera"]["near_clip_m"] = property(camera, "near_clip_m")["default"].clone();
    assert_eq!(validated(&with).camera(1.5), absent.camera(1.5), "near_clip_m");
    let mut with = base.clone();
    with["camera"]["filter"] = property(camera, "filter")["default"].clone();
    assert_eq!(validated(&with).pixel_filter(), absent.pixel_filter(), "filter");
    let materials = property(schema(&doc, "SceneObject"), "material");
    for (i, tag, field) in [(0, "lambertian", "one_sided"), (1, "metal", "one_sided"), (2, "dielectric", "ext_ior")] {
        let mut with = base.clone();
        with["objects"][i]["material"][field] = property(tagged(&doc, materials, tag), field)["default"].clone();
        assert_eq!(validated(&with).objects(), absent.objects(), "{tag}.{field}");
    }
    // A mesh's defaults, read from a file through FsAssets.
    let dir = temp_dir("openapi-mesh");
    let obj = b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n";
    std::fs::write(dir.join("t.obj"), obj).expect("mesh file");
    let assets = FsAssets { root: dir.clone() };
    let mesh = tagged(&doc, property(schema(&doc, "SceneObject"), "shape"), "mesh");
    let mut absent = base.clone();
    absent["objects"][0]["shape"] = json!({ "type": "mesh", "file": "t.obj", "sha256": sha256_hex(obj) });
    let read = |s: &Value| serde_json::from_value::<SceneSpec>(s.clone()).expect("serde").validate_with(&assets);
    let without = read(&absent).expect("a valid mesh scene");
    for field in ["face_normals", "to_world"] {
        let mut with = absent.clone();
        with["objects"][0]["shape"][field] = property(mesh, field)["default"].clone();
        assert_eq!(read(&with).expect("valid").objects(), without.objects(), "mesh.{field}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// The served document is this file, and the lease request's name bounds
/// (a rule of the handler, with no constant to import) hold on a real
/// server: the bounds are accepted, one past them refused.
#[test]
fn served_document_is_the_file_and_worker_name_bounds_hold() {
    let port = free_port();
    let data = temp_dir("openapi-schema");
    let _coordinator = start_coordinator(port, &data, &[]);
    let c = client(port);
    let served = c.get("/v1/openapi.json").expect("openapi.json");
    assert_eq!(served.status, 200);
    assert_eq!(serde_json::from_slice::<Value>(&served.body).expect("JSON"), doc());

    let doc = doc();
    let worker = property(schema(&doc, "LeaseRequest"), "worker");
    let (min, max) = (worker["minLength"].as_u64().expect("minLength"), worker["maxLength"].as_u64().expect("max"));
    assert_eq!(min, 1);
    assert_eq!(max as usize, lux_api::wire::MAX_WORKER_NAME_CHARS);
    // Characters, not bytes: a name of `max` two-byte characters is allowed
    // (schemathesis found the server counting bytes).
    for letter in ["w", "é"] {
        for (len, ok) in [(min - 1, false), (min, true), (max, true), (max + 1, false)] {
            let name = letter.repeat(len as usize);
            let answer = c.post_json("/v1/leases", &json!({ "worker": name })).expect("lease request");
            let expected = if ok { 204 } else { 422 };
            assert_eq!(answer.status, expected, "a worker name of {len} {letter:?} characters");
        }
    }
    let _ = std::fs::remove_dir_all(&data);
}
