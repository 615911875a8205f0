//! JSON request bodies: an object wherever the OpenAPI document says one, then the typed value.
//!
//! serde's derived structs also read an array of their fields in order, so
//! `[]` would be a default job and `{"settings": [64, 48, 2]}` a 64 × 48
//! job. The document is the contract, so the body is first walked against
//! its schema and an array where the schema has an object is refused.

use super::error::{ApiError, json_body};
use super::routes::OPENAPI;
use axum::Json;
use axum::extract::rejection::JsonRejection;
use serde::de::DeserializeOwned;
use serde_json::Value;
use std::sync::OnceLock;

fn document() -> &'static Value {
    static DOC: OnceLock<Value> = OnceLock::new();
    DOC.get_or_init(|| serde_json::from_str(OPENAPI).expect("openapi.json is JSON (a unit test parses it)"))
}

/// The body as `T`, if it is JSON whose objects are objects where the
/// document's schema `schema` (a name under `components/schemas`) says so.
pub(super) fn typed_body<T: DeserializeOwned>(
    body: Result<Json<Value>, JsonRejection>,
    schema: &str,
    what: &str,
) -> Result<T, ApiError> {
    let value = json_body(body)?;
    let root = serde_json::json!({ "$ref": format!("#/components/schemas/{schema}") });
    if let Some(path) = array_for_object(&value, &root, "") {
        let at = if path.is_empty() { "the body".to_string() } else { path };
        return Err(ApiError::Unprocessable(format!("invalid {what}: {at}: must be an object, not an array")));
    }
    serde_path_to_error::deserialize(value).map_err(|e| {
        let path = e.path().to_string();
        let at = if path == "." { String::new() } else { format!("{path}: ") };
        ApiError::Unprocessable(format!("invalid {what}: {at}{}", e.into_inner()))
    })
}

/// The path of the first array found where `schema` expects an object.
fn array_for_object(value: &Value, schema: &Value, path: &str) -> Option<String> {
    let schema = resolve(schema);
    if let Some(all) = schema.get("allOf").and_then(Value::as_array) {
        return all.iter().find_map(|part| array_for_object(value, part, path));
    }
    if let Some(alternatives) = schema.get("oneOf").or_else(|| schema.get("anyOf")).and_then(Value::as_array) {
        // An array is wrong if every alternative wants an object; otherwise
        // look inside the alternative a tagged object names.
        if value.is_array() && alternatives.iter().all(|a| is_object_schema(resolve(a))) {
            return Some(path.to_string());
        }
        return alternatives.iter().find_map(|a| {
            let a = resolve(a);
            let tag_matches = a.get("properties").and_then(Value::as_object).is_some_and(|props| {
                props.iter().all(|(k, p)| match (p.get("enum").and_then(Value::as_array), value.get(k)) {
                    (Some(allowed), Some(v)) => allowed.contains(v),
                    (Some(_), None) => false,
                    _ => true,
                })
            });
            if tag_matches { array_for_object(value, a, path) } else { None }
        });
    }
    if is_object_schema(schema) {
        let object = match value {
            Value::Array(_) => return Some(path.to_string()),
            Value::Object(o) => o,
            _ => return None, // another type error, reported by the typed parse
        };
        let properties = schema.get("properties").and_then(Value::as_object)?;
        return object.iter().find_map(|(key, v)| {
            let child = properties.get(key)?;
            array_for_object(v, child, &join(path, key))
        });
    }
    if let (Some(items), Value::Array(values)) = (schema.get("items"), value) {
        return values.iter().enumerate().find_map(|(i, v)| array_for_object(v, items, &format!("{path}[{i}]")));
    }
    None
}

fn is_object_schema(schema: &Value) -> bool {
    schema.get("type").and_then(Value::as_str) == Some("object")
}

/// Follows `$ref`s into the document (they are all local: `#/components/schemas/Name`).
fn resolve(schema: &Value) -> &Value {
    let mut schema = schema;
    while let Some(next) = schema
        .get("$ref")
        .and_then(Value::as_str)
        .and_then(|target| target.strip_prefix('#'))
        .and_then(|pointer| document().pointer(pointer))
    {
        schema = next;
    }
    schema
}

fn join(path: &str, key: &str) -> String {
    if path.is_empty() { key.to_string() } else { format!("{path}.{key}") }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn check(body: Value, schema: &str) -> Option<String> {
        let root = serde_json::json!({ "$ref": format!("#/components/schemas/{schema}") });
        array_for_object(&body, &root, "")
    }

    /// Regression: serde read these arrays as structs (a default job, a
    /// 64 × 48 job, a lease for worker "w"); the schema says objects.
    #[test]
    fn arrays_where_the_document_has_objects_are_found() {
        assert_eq!(check(serde_json::json!([]), "JobSpec").as_deref(), Some(""));
        assert_eq!(check(serde_json::json!({ "settings": [64, 48, 2] }), "JobSpec").as_deref(), Some("settings"));
        assert_eq!(check(serde_json::json!(["w"]), "LeaseRequest").as_deref(), Some(""));
        let scene = |object: Value| serde_json::json!({ "scene": { "camera": {}, "objects": [object] } });
        assert_eq!(check(scene(serde_json::json!([])), "JobSpec").as_deref(), Some("scene.objects[0]"));
        let shape = serde_json::json!({ "shape": [[0, 0, 0], 1], "material": {} });
        assert_eq!(check(scene(shape), "JobSpec").as_deref(), Some("scene.objects[0].shape"));
        assert_eq!(check(serde_json::json!({ "scene": { "camera": [] } }), "JobSpec").as_deref(), Some("scene.camera"));
    }

    #[test]
    fn objects_and_arrays_of_numbers_pass() {
        let spec = serde_json::to_value(lux_common::job::JobSpec::default()).expect("JSON");
        assert_eq!(check(spec, "JobSpec"), None);
        assert_eq!(check(serde_json::json!({ "worker": "w" }), "LeaseRequest"), None);
    }
}
