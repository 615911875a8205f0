//! `openapi.json` against the Rust types it documents: every field of the
//! job spec, the settings and the scene is in the schema, every schema
//! `default` is what the server does with an absent field, and every bound is
//! the constant validation uses (and validation accepts the bound and refuses
//! just past it). `scripts/api-conformance.sh` checks the running server
//! against the same document from outside.

use crate::support::{client, free_port, start_coordinator, temp_dir};
use lux_common::job::{JobSpec, MAX_TILE, MAX_UNITS};
use lux_common::sampler::Sampler;
use lux_common::scene::{CameraSpec, MAX_OBJECTS, MaterialSpec, ObjectSpec, SceneSpec, ShapeSpec, gilded_room_spec};
use lux_common::settings::{
    MAX_ABS_T0_PS, MAX_BINS, MAX_DEPTH, MAX_DT_PS, MAX_IMAGE_EDGE, MAX_SIGMA_PS, MAX_SPP, RenderSettingsSpec,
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
/// is left out when false, `sampler` when independent), so its JSON names
/// every field.
fn settings_with_every_field() -> Value {
    let spec = RenderSettingsSpec { auto_window: true, sampler: Sampler::Sobol, ..Default::default() };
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

#[test]
fn scene_schema_lists_every_field() {
    let doc = doc();
    let spec = SceneSpec {
        camera: CameraSpec {
            look_from: [0.0, 0.0, 1.0],
            look_at: [0.0; 3],
            up: [0.0, 1.0, 0.0],
            vfov_deg: Some(40.0),
            fov: None,
            near_clip_m: None,
            filter: Default::default(),
        },
        objects: vec![],
    };
    let scene = resolve(&doc, property(schema(&doc, "JobSpec"), "scene"));
    let v = serde_json::to_value(&spec).expect("scene serialises");
    assert_eq!(property_names(scene), keys(&v));
    assert_eq!(property_names(resolve(&doc, property(scene, "camera"))), keys(&v["camera"]));

    let object_schema = resolve(&doc, &property(scene, "objects")["items"]);
    let shapes = [
        ShapeSpec::Sphere { center: [0.0; 3], radius: 1.0 },
        ShapeSpec::Quad { corner: [0.0; 3], edge_u: [1.0, 0.0, 0.0], edge_v: [0.0, 1.0, 0.0] },
    ];
    let materials = [
        MaterialSpec::Lambertian { albedo: [0.5; 3], one_sided: false },
        MaterialSpec::Metal { albedo: [0.5; 3], fuzz: 0.0, one_sided: false },
        MaterialSpec::Dielectric { ior: 1.5, ext_ior: None },
        MaterialSpec::Emitter { radiance: [1.0; 3] },
    ];
    for (key, variants) in [
        ("shape", shapes.iter().map(|s| serde_json::to_value(s).expect("shape")).collect::<Vec<_>>()),
        ("material", materials.iter().map(|m| serde_json::to_value(m).expect("material")).collect()),
    ] {
        let one_of = property(object_schema, key);
        assert_eq!(one_of["oneOf"].as_array().expect("oneOf").len(), variants.len(), "{key}: one schema per variant");
        for v in variants {
            let tag = v["type"].as_str().expect("tagged");
            let s = tagged(&doc, one_of, tag);
            assert_eq!(property_names(s), keys(&v), "{key} {tag}");
            let required: BTreeSet<String> =
                s["required"].as_array().expect("required").iter().map(|r| r.as_str().expect("name").into()).collect();
            assert_eq!(required, keys(&v), "{key} {tag}: every field is required");
        }
    }
    let named = ObjectSpec { name: Some("n".into()), shape: shapes[0].clone(), material: materials[0].clone() };
    assert_eq!(property_names(object_schema), keys(&serde_json::to_value(named).expect("object")));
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
