//! Mitsuba XML to a tree of objects and their properties, with `$name`
//! substitution; every property and nested object must then be consumed by
//! a plugin, or the file is refused naming it.

use super::super::SceneFileError;
use crate::transform::Transform;
use glam::{DMat4, DVec3};
use std::collections::BTreeMap;

/// A property's value, as typed in the file.
#[derive(Debug, Clone, PartialEq)]
pub(super) enum Value {
    Float(f64),
    Integer(i64),
    Boolean(bool),
    Text(String),
    Rgb([f64; 3]),
    Vector([f64; 3]),
    Transform(Box<Transform>),
    /// `<spectrum>`: kept as written, only to be refused.
    Spectrum,
}

#[derive(Debug, Clone, PartialEq)]
pub(super) struct Prop {
    pub name: String,
    pub line: u32,
    pub value: Value,
}

/// One object element (`<shape type="obj">`, `<bsdf>`, …) or a `<ref>`.
#[derive(Debug, Clone, PartialEq)]
pub(super) struct Obj {
    /// The element's tag: shape, bsdf, emitter, sensor, film, …, or ref.
    pub tag: String,
    /// The plugin (`type`); for a ref, the id it refers to.
    pub plugin: String,
    pub id: Option<String>,
    pub line: u32,
    pub props: Vec<Prop>,
    pub children: Vec<Obj>,
}

/// What a parse needs to name a place in the file.
#[derive(Debug, Clone)]
pub(super) struct Ctx {
    pub file: String,
}

impl Ctx {
    pub fn refuse(&self, obj: &Obj, line: u32, reason: impl Into<String>) -> SceneFileError {
        SceneFileError::Refused {
            file: self.file.clone(),
            line,
            element: obj.tag.clone(),
            plugin: obj.plugin.clone(),
            reason: reason.into(),
        }
    }
    pub fn xml(&self, line: u32, reason: impl Into<String>) -> SceneFileError {
        SceneFileError::Xml { file: self.file.clone(), line, reason: reason.into() }
    }
}

const OBJECT_TAGS: [&str; 12] = [
    "shape",
    "bsdf",
    "emitter",
    "sensor",
    "film",
    "rfilter",
    "sampler",
    "integrator",
    "texture",
    "medium",
    "phase",
    "volume",
];
const PROPERTY_TAGS: [&str; 9] =
    ["float", "integer", "boolean", "string", "rgb", "point", "vector", "spectrum", "transform"];

fn line_of(doc: &roxmltree::Document, node: roxmltree::Node) -> u32 {
    doc.text_pos_at(node.range().start).row
}

/// Replaces `$name` in an attribute by its parameter (`\$` is a literal `$`).
fn substitute(ctx: &Ctx, line: u32, text: &str, params: &BTreeMap<String, String>) -> Result<String, SceneFileError> {
    let mut out = String::with_capacity(text.len());
    let mut chars = text.char_indices().peekable();
    while let Some((i, c)) = chars.next() {
        if c == '\\' && text[i + 1..].starts_with('$') {
            out.push('$');
            chars.next();
        } else if c == '$' {
            let rest = &text[i + 1..];
            let len = rest.find(|ch: char| !(ch.is_ascii_alphanumeric() || ch == '_')).unwrap_or(rest.len());
            let name = &rest[..len];
            let value = params.get(name).ok_or_else(|| ctx.xml(line, format!("undefined parameter ${name}")))?;
            out.push_str(value);
            for _ in 0..len {
                chars.next();
            }
        } else {
            out.push(c);
        }
    }
    Ok(out)
}

/// A node's attributes, substituted.
pub(super) struct Attrs {
    map: BTreeMap<String, String>,
    line: u32,
}

impl Attrs {
    fn of(
        ctx: &Ctx,
        doc: &roxmltree::Document,
        node: roxmltree::Node,
        params: &BTreeMap<String, String>,
    ) -> Result<Attrs, SceneFileError> {
        let line = line_of(doc, node);
        let mut map = BTreeMap::new();
        for a in node.attributes() {
            map.insert(a.name().to_string(), substitute(ctx, line, a.value(), params)?);
        }
        Ok(Attrs { map, line })
    }
    fn get(&self, name: &str) -> Option<&str> {
        self.map.get(name).map(String::as_str)
    }
    fn need(&self, ctx: &Ctx, tag: &str, name: &str) -> Result<&str, SceneFileError> {
        self.get(name).ok_or_else(|| ctx.xml(self.line, format!("<{tag}> needs a {name:?} attribute")))
    }
    /// Refuses attributes outside `allowed`.
    fn only(&self, ctx: &Ctx, tag: &str, allowed: &[&str]) -> Result<(), SceneFileError> {
        match self.map.keys().find(|k| !allowed.contains(&k.as_str())) {
            Some(k) => Err(ctx.xml(self.line, format!("<{tag}>: unexpected attribute {k:?}"))),
            None => Ok(()),
        }
    }
}

pub(super) fn number(ctx: &Ctx, line: u32, text: &str) -> Result<f64, SceneFileError> {
    let v: f64 = text.trim().parse().map_err(|_| ctx.xml(line, format!("could not parse the number {text:?}")))?;
    if !v.is_finite() {
        return Err(ctx.xml(line, format!("the number {text:?} is not finite")));
    }
    Ok(v)
}

fn numbers(ctx: &Ctx, line: u32, text: &str) -> Result<Vec<f64>, SceneFileError> {
    text.split(|c: char| c == ',' || c.is_whitespace())
        .filter(|t| !t.is_empty())
        .map(|t| number(ctx, line, t))
        .collect()
}

fn three(ctx: &Ctx, line: u32, text: &str, what: &str) -> Result<[f64; 3], SceneFileError> {
    match numbers(ctx, line, text)?.as_slice() {
        [v] => Ok([*v; 3]),
        [x, y, z] => Ok([*x, *y, *z]),
        other => Err(ctx.xml(line, format!("{what} needs 1 or 3 values, got {}", other.len()))),
    }
}

/// x/y/z attributes (each defaulting to `default`) or a `value` of 1 or 3 numbers.
fn xyz(ctx: &Ctx, tag: &str, a: &Attrs, default: f64) -> Result<DVec3, SceneFileError> {
    if let Some(v) = a.get("value") {
        if a.get("x").is_some() || a.get("y").is_some() || a.get("z").is_some() {
            return Err(ctx.xml(a.line, format!("<{tag}>: cannot mix \"value\" and \"x\"/\"y\"/\"z\"")));
        }
        return Ok(DVec3::from_array(three(ctx, a.line, v, &format!("<{tag}> value"))?));
    }
    let c = |k| a.get(k).map_or(Ok(default), |t| number(ctx, a.line, t));
    Ok(DVec3::new(c("x")?, c("y")?, c("z")?))
}

/// Rotation by `angle_deg` about `axis` (right-handed, Rodrigues).
pub(super) fn rotation(axis: DVec3, angle_deg: f64) -> DMat4 {
    DMat4::from_axis_angle(axis.normalize(), angle_deg.to_radians())
}

/// Mitsuba's look-at: columns left = up × dir, up' = dir × left, dir, origin.
pub(super) fn look_at(origin: DVec3, target: DVec3, up: DVec3) -> DMat4 {
    let dir = (target - origin).normalize();
    let up = if up == DVec3::ZERO { crate::sampling::Frame::from_normal(dir).s } else { up };
    let left = up.cross(dir).normalize();
    let new_up = dir.cross(left);
    DMat4::from_cols(left.extend(0.0), new_up.extend(0.0), dir.extend(0.0), origin.extend(1.0))
}

/// A `<transform>`'s children, each applied after (premultiplied onto) the ones before.
fn transform(
    ctx: &Ctx,
    doc: &roxmltree::Document,
    node: roxmltree::Node,
    params: &BTreeMap<String, String>,
) -> Result<Transform, SceneFileError> {
    let mut m = DMat4::IDENTITY;
    for child in node.children().filter(roxmltree::Node::is_element) {
        let tag = child.tag_name().name();
        let a = Attrs::of(ctx, doc, child, params)?;
        let step = match tag {
            "translate" => {
                a.only(ctx, tag, &["x", "y", "z", "value"])?;
                DMat4::from_translation(xyz(ctx, tag, &a, 0.0)?)
            }
            "scale" => {
                a.only(ctx, tag, &["x", "y", "z", "value"])?;
                DMat4::from_scale(xyz(ctx, tag, &a, 1.0)?)
            }
            "rotate" => {
                a.only(ctx, tag, &["x", "y", "z", "value", "angle"])?;
                let axis = xyz(ctx, tag, &a, 0.0)?;
                let angle = number(ctx, a.line, a.need(ctx, tag, "angle")?)?;
                if axis == DVec3::ZERO {
                    return Err(ctx.xml(a.line, "<rotate>: the axis is zero"));
                }
                rotation(axis, angle)
            }
            "lookat" => {
                a.only(ctx, tag, &["origin", "target", "up"])?;
                let p = |k: &str| -> Result<DVec3, SceneFileError> {
                    let v = numbers(ctx, a.line, a.need(ctx, tag, k)?)?;
                    <[f64; 3]>::try_from(v.as_slice())
                        .map(DVec3::from_array)
                        .map_err(|_| ctx.xml(a.line, format!("<lookat> {k} needs 3 values")))
                };
                let up = if a.get("up").is_some() { p("up")? } else { DVec3::ZERO };
                let m = look_at(p("origin")?, p("target")?, up);
                if !m.is_finite() {
                    return Err(ctx.xml(a.line, "invalid lookat transformation"));
                }
                m
            }
            "matrix" => {
                a.only(ctx, tag, &["value"])?;
                let v = numbers(ctx, a.line, a.need(ctx, tag, "value")?)?;
                let n = match v.len() {
                    16 => 4,
                    9 => 3,
                    k => return Err(ctx.xml(a.line, format!("matrix must have 9 or 16 values, got {k}"))),
                };
                // Row-major in the file.
                let mut cols = DMat4::IDENTITY.to_cols_array_2d();
                for i in 0..n {
                    for j in 0..n {
                        cols[j][i] = v[i * n + j];
                    }
                }
                DMat4::from_cols_array_2d(&cols)
            }
            other => return Err(ctx.xml(a.line, format!("unexpected <{other}> element inside <transform>"))),
        };
        m = step * m;
    }
    Transform::from_matrix(m)
        .ok_or_else(|| ctx.xml(line_of(doc, node), "the transform is not an invertible affine matrix"))
}

/// Reads an object element and everything inside it.
pub(super) fn object(
    ctx: &Ctx,
    doc: &roxmltree::Document,
    node: roxmltree::Node,
    params: &BTreeMap<String, String>,
) -> Result<Obj, SceneFileError> {
    let tag = node.tag_name().name().to_string();
    let a = Attrs::of(ctx, doc, node, params)?;
    if tag == "ref" {
        a.only(ctx, "ref", &["id", "name"])?;
        let id = a.need(ctx, "ref", "id")?.to_string();
        return Ok(Obj { tag, plugin: id, id: None, line: a.line, props: Vec::new(), children: Vec::new() });
    }
    a.only(ctx, &tag, &["type", "id", "name"])?;
    let mut obj = Obj {
        plugin: a.need(ctx, &tag, "type")?.to_string(),
        tag,
        id: a.get("id").map(str::to_string),
        line: a.line,
        props: Vec::new(),
        children: Vec::new(),
    };
    for child in node.children().filter(roxmltree::Node::is_element) {
        let ctag = child.tag_name().name();
        if OBJECT_TAGS.contains(&ctag) || ctag == "ref" {
            obj.children.push(object(ctx, doc, child, params)?);
        } else if PROPERTY_TAGS.contains(&ctag) {
            obj.props.push(property(ctx, doc, child, params)?);
        } else {
            let line = line_of(doc, child);
            return Err(ctx.refuse(&obj, line, format!("unexpected element <{ctag}>")));
        }
    }
    Ok(obj)
}

fn property(
    ctx: &Ctx,
    doc: &roxmltree::Document,
    node: roxmltree::Node,
    params: &BTreeMap<String, String>,
) -> Result<Prop, SceneFileError> {
    let tag = node.tag_name().name();
    let a = Attrs::of(ctx, doc, node, params)?;
    let name = a.need(ctx, tag, "name")?.to_string();
    let line = a.line;
    let value = match tag {
        "transform" => {
            a.only(ctx, tag, &["name"])?;
            Value::Transform(Box::new(transform(ctx, doc, node, params)?))
        }
        "point" | "vector" => {
            a.only(ctx, tag, &["name", "x", "y", "z", "value"])?;
            Value::Vector(xyz(ctx, tag, &a, 0.0)?.to_array())
        }
        "spectrum" => Value::Spectrum,
        _ => {
            a.only(ctx, tag, &["name", "value"])?;
            let v = a.need(ctx, tag, "value")?;
            match tag {
                "float" => Value::Float(number(ctx, line, v)?),
                "integer" => Value::Integer(
                    v.trim().parse().map_err(|_| ctx.xml(line, format!("could not parse the integer {v:?}")))?,
                ),
                "boolean" => Value::Boolean(match v.trim() {
                    "true" => true,
                    "false" => false,
                    _ => return Err(ctx.xml(line, format!("could not parse the boolean {v:?}"))),
                }),
                "string" => Value::Text(v.to_string()),
                "rgb" => Value::Rgb(three(ctx, line, v, "<rgb>")?),
                _ => unreachable!("PROPERTY_TAGS"),
            }
        }
    };
    Ok(Prop { name, line, value })
}

/// The file's root: `<scene>`, its `<default>` parameters (overridden by
/// `defines`), and its top-level objects.
pub(super) fn document(ctx: &Ctx, text: &str, defines: &BTreeMap<String, String>) -> Result<Vec<Obj>, SceneFileError> {
    let doc = roxmltree::Document::parse(text).map_err(|e| ctx.xml(e.pos().row, e.to_string()))?;
    let root = doc.root_element();
    if root.tag_name().name() != "scene" {
        return Err(
            ctx.xml(line_of(&doc, root), format!("the root element is <{}>, not <scene>", root.tag_name().name()))
        );
    }
    let mut params = defines.clone();
    let mut objects = Vec::new();
    for node in root.children().filter(roxmltree::Node::is_element) {
        let tag = node.tag_name().name();
        let line = line_of(&doc, node);
        match tag {
            "default" => {
                let a = Attrs::of(ctx, &doc, node, &params)?;
                a.only(ctx, tag, &["name", "value"])?;
                let name = a.need(ctx, tag, "name")?.to_string();
                let value = a.need(ctx, tag, "value")?.to_string();
                params.entry(name).or_insert(value);
            }
            _ if OBJECT_TAGS.contains(&tag) => objects.push(object(ctx, &doc, node, &params)?),
            "include" | "alias" | "path" | "ref" => {
                return Err(ctx.xml(line, format!("<{tag}> at the top level is not supported")));
            }
            _ => return Err(ctx.xml(line, format!("unexpected element <{tag}> in <scene>"))),
        }
    }
    Ok(objects)
}

/// Typed access to an object's properties, each taken at most once; what is
/// left at the end is refused by name.
impl Obj {
    pub fn take(&mut self, name: &str) -> Option<Prop> {
        let i = self.props.iter().position(|p| p.name == name)?;
        Some(self.props.remove(i))
    }

    pub fn float(&mut self, ctx: &Ctx, name: &str) -> Result<Option<f64>, SceneFileError> {
        match self.take(name) {
            None => Ok(None),
            Some(Prop { value: Value::Float(v), .. }) => Ok(Some(v)),
            Some(Prop { value: Value::Integer(v), .. }) => Ok(Some(v as f64)),
            Some(p) => Err(ctx.refuse(self, p.line, format!("{name:?} must be a <float>"))),
        }
    }

    pub fn integer(&mut self, ctx: &Ctx, name: &str) -> Result<Option<i64>, SceneFileError> {
        match self.take(name) {
            None => Ok(None),
            Some(Prop { value: Value::Integer(v), .. }) => Ok(Some(v)),
            Some(p) => Err(ctx.refuse(self, p.line, format!("{name:?} must be an <integer>"))),
        }
    }

    pub fn boolean(&mut self, ctx: &Ctx, name: &str) -> Result<Option<bool>, SceneFileError> {
        match self.take(name) {
            None => Ok(None),
            Some(Prop { value: Value::Boolean(v), .. }) => Ok(Some(v)),
            Some(p) => Err(ctx.refuse(self, p.line, format!("{name:?} must be a <boolean>"))),
        }
    }

    pub fn text(&mut self, ctx: &Ctx, name: &str) -> Result<Option<String>, SceneFileError> {
        match self.take(name) {
            None => Ok(None),
            Some(Prop { value: Value::Text(v), .. }) => Ok(Some(v)),
            Some(p) => Err(ctx.refuse(self, p.line, format!("{name:?} must be a <string>"))),
        }
    }

    /// An `<rgb>`, or a `<float>` for all three channels.
    pub fn color(&mut self, ctx: &Ctx, name: &str) -> Result<Option<[f64; 3]>, SceneFileError> {
        match self.take(name) {
            None => Ok(None),
            Some(Prop { value: Value::Rgb(v), .. }) => Ok(Some(v)),
            Some(Prop { value: Value::Float(v), .. }) => Ok(Some([v; 3])),
            Some(p) => Err(ctx.refuse(
                self,
                p.line,
                format!("{name:?} must be an <rgb> or a <float> (spectra and textures are not supported)"),
            )),
        }
    }

    pub fn vector(&mut self, ctx: &Ctx, name: &str) -> Result<Option<DVec3>, SceneFileError> {
        match self.take(name) {
            None => Ok(None),
            Some(Prop { value: Value::Vector(v), .. }) => Ok(Some(DVec3::from_array(v))),
            Some(p) => Err(ctx.refuse(self, p.line, format!("{name:?} must be a <point> or <vector>"))),
        }
    }

    pub fn transform(&mut self, ctx: &Ctx, name: &str) -> Result<Option<Transform>, SceneFileError> {
        match self.take(name) {
            None => Ok(None),
            Some(Prop { value: Value::Transform(t), .. }) => Ok(Some(*t)),
            Some(p) => Err(ctx.refuse(self, p.line, format!("{name:?} must be a <transform>"))),
        }
    }

    /// Takes the nested objects with tag `tag`.
    pub fn children_tagged(&mut self, tag: &str) -> Vec<Obj> {
        let (taken, kept) = std::mem::take(&mut self.children).into_iter().partition(|c| c.tag == tag);
        self.children = kept;
        taken
    }

    /// Drops output-format parameters (they change no pixel), with a warning each.
    pub fn ignore_output_format(&mut self, ctx: &Ctx, warnings: &mut Vec<String>) {
        for name in ["pixel_format", "component_format", "file_format"] {
            if let Some(p) = self.take(name) {
                warnings.push(format!(
                    "{}:{}: <{} type=\"{}\">: {name:?} names an output format; ignored",
                    ctx.file, p.line, self.tag, self.plugin
                ));
            }
        }
    }

    /// Refuses whatever was not consumed.
    pub fn finish(&self, ctx: &Ctx) -> Result<(), SceneFileError> {
        if let Some(p) = self.props.first() {
            return Err(ctx.refuse(self, p.line, format!("the parameter {:?} is not supported", p.name)));
        }
        if let Some(c) = self.children.first() {
            return Err(ctx.refuse(
                self,
                c.line,
                format!("a nested <{} type=\"{}\"> is not supported here", c.tag, c.plugin),
            ));
        }
        Ok(())
    }
}
