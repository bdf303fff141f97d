//! The visitor of a message's fields and its four implementations: the JSON
//! writer, the JSON reader, the JSON Schema writer and the text writer.

use crate::json_message::JsonDecodeError;
use poke_contract::messages::Stamp;
use serde_json::{json, Map, Value};

/// Visits the fields of a message, each with its name and description.
///
/// Writers read the `&mut` values; the reader writes them.
pub trait FieldVisitor {
    /// An unsigned integer field.
    fn u64(&mut self, name: &'static str, value: &mut u64, description: &'static str);
    /// An unsigned 32-bit field.
    fn u32(&mut self, name: &'static str, value: &mut u32, description: &'static str) {
        let mut v = *value as u64;
        self.u64(name, &mut v, description);
        *value = v as u32;
    }
    /// A float field.
    fn f64(&mut self, name: &'static str, value: &mut f64, description: &'static str);
    /// The first `used` entries of a float array (a reader fills from the JSON array).
    fn f64s(&mut self, name: &'static str, values: &mut [f64], used: usize, description: &'static str);
    /// The first `used` entries of an integer array.
    fn u64s(&mut self, name: &'static str, values: &mut [u64], used: usize, description: &'static str);
    /// An enumeration code; `name_of` names a known code.
    fn code(&mut self, name: &'static str, value: &mut u32, name_of: fn(u32) -> Option<String>, description: &'static str);
    /// Zero-padded UTF-8 text.
    fn text(&mut self, name: &'static str, value: &mut [u8], description: &'static str);
    /// The message's stamp, as the object `stamp {t_ns, seq}`.
    fn stamp(&mut self, stamp: &mut Stamp);
}

/// Suffix of the field that carries a code's name (`mode_name`).
const NAME_SUFFIX: &str = "_name";

fn text_of(bytes: &[u8]) -> String {
    let end = bytes.iter().position(|&b| b == 0).unwrap_or(bytes.len());
    String::from_utf8_lossy(&bytes[..end]).into_owned()
}

/// Writes the fields into a JSON object.
#[derive(Default)]
pub struct JsonWriter {
    object: Map<String, Value>,
}

impl JsonWriter {
    /// The object written.
    pub fn finish(self) -> Value {
        Value::Object(self.object)
    }
    fn put(&mut self, name: &str, value: Value) {
        self.object.insert(name.to_string(), value);
    }
}

impl FieldVisitor for JsonWriter {
    fn u64(&mut self, name: &'static str, value: &mut u64, _: &'static str) {
        self.put(name, json!(*value));
    }
    fn f64(&mut self, name: &'static str, value: &mut f64, _: &'static str) {
        // JSON has no NaN or infinity: they become null.
        self.put(name, json!(*value));
    }
    fn f64s(&mut self, name: &'static str, values: &mut [f64], used: usize, _: &'static str) {
        self.put(name, json!(values[..used.min(values.len())]));
    }
    fn u64s(&mut self, name: &'static str, values: &mut [u64], used: usize, _: &'static str) {
        self.put(name, json!(values[..used.min(values.len())]));
    }
    fn code(&mut self, name: &'static str, value: &mut u32, name_of: fn(u32) -> Option<String>, _: &'static str) {
        self.put(name, json!(*value));
        self.put(&format!("{name}{NAME_SUFFIX}"), json!(name_of(*value).unwrap_or_else(|| "unknown".into())));
    }
    fn text(&mut self, name: &'static str, value: &mut [u8], _: &'static str) {
        self.put(name, json!(text_of(value)));
    }
    fn stamp(&mut self, stamp: &mut Stamp) {
        self.put("stamp", json!({"t_ns": stamp.t_ns, "seq": stamp.seq}));
    }
}

/// Writes the fields as one line of `name=value` pairs.
#[derive(Default)]
pub struct TextWriter {
    parts: Vec<String>,
}

impl TextWriter {
    /// The line written.
    pub fn finish(self) -> String {
        self.parts.join(" ")
    }
}

impl FieldVisitor for TextWriter {
    fn u64(&mut self, name: &'static str, value: &mut u64, _: &'static str) {
        self.parts.push(format!("{name}={value}"));
    }
    fn f64(&mut self, name: &'static str, value: &mut f64, _: &'static str) {
        self.parts.push(format!("{name}={value:.6}"));
    }
    fn f64s(&mut self, name: &'static str, values: &mut [f64], used: usize, _: &'static str) {
        let v: Vec<String> = values[..used.min(values.len())].iter().map(|x| format!("{x:.6}")).collect();
        self.parts.push(format!("{name}=[{}]", v.join(",")));
    }
    fn u64s(&mut self, name: &'static str, values: &mut [u64], used: usize, _: &'static str) {
        let v: Vec<String> = values[..used.min(values.len())].iter().map(u64::to_string).collect();
        self.parts.push(format!("{name}=[{}]", v.join(",")));
    }
    fn code(&mut self, name: &'static str, value: &mut u32, name_of: fn(u32) -> Option<String>, _: &'static str) {
        match name_of(*value) {
            Some(n) => self.parts.push(format!("{name}={n}")),
            None => self.parts.push(format!("{name}=unknown({value})")),
        }
    }
    fn text(&mut self, name: &'static str, value: &mut [u8], _: &'static str) {
        self.parts.push(format!("{name}={:?}", text_of(value)));
    }
    fn stamp(&mut self, stamp: &mut Stamp) {
        self.parts.push(format!("t={:.3}s seq={}", stamp.t_ns as f64 * 1e-9, stamp.seq));
    }
}

/// Writes the JSON Schema of the fields.
#[derive(Default)]
pub struct SchemaWriter {
    properties: Map<String, Value>,
}

impl SchemaWriter {
    /// The schema of an object with the fields visited.
    pub fn finish(self, title: &str, description: &str) -> Value {
        let required: Vec<&String> = self.properties.keys().collect();
        json!({
            "$schema": "https://json-schema.org/draft/2020-12/schema",
            "title": title,
            "description": description,
            "type": "object",
            "properties": self.properties,
            "required": required,
        })
    }
    fn put(&mut self, name: &str, schema: Value) {
        self.properties.insert(name.to_string(), schema);
    }
}

impl FieldVisitor for SchemaWriter {
    fn u64(&mut self, name: &'static str, _: &mut u64, description: &'static str) {
        self.put(name, json!({"type": "integer", "minimum": 0, "description": description}));
    }
    fn f64(&mut self, name: &'static str, _: &mut f64, description: &'static str) {
        self.put(name, json!({"type": ["number", "null"], "description": description}));
    }
    fn f64s(&mut self, name: &'static str, values: &mut [f64], _: usize, description: &'static str) {
        self.put(
            name,
            json!({"type": "array", "items": {"type": ["number", "null"]}, "maxItems": values.len(), "description": description}),
        );
    }
    fn u64s(&mut self, name: &'static str, values: &mut [u64], _: usize, description: &'static str) {
        self.put(
            name,
            json!({"type": "array", "items": {"type": "integer", "minimum": 0}, "maxItems": values.len(), "description": description}),
        );
    }
    fn code(&mut self, name: &'static str, _: &mut u32, _: fn(u32) -> Option<String>, description: &'static str) {
        self.put(name, json!({"type": "integer", "minimum": 0, "description": description}));
        self.put(&format!("{name}{NAME_SUFFIX}"), json!({"type": "string", "description": format!("name of the {name} code")}));
    }
    fn text(&mut self, name: &'static str, _: &mut [u8], description: &'static str) {
        self.put(name, json!({"type": "string", "description": description}));
    }
    fn stamp(&mut self, _: &mut Stamp) {
        self.put(
            "stamp",
            json!({
                "type": "object",
                "description": "robot time (ns) and the publisher's sequence number",
                "properties": {
                    "t_ns": {"type": "integer", "minimum": 0, "description": "robot time, ns"},
                    "seq": {"type": "integer", "minimum": 0, "description": "publisher's sequence number"}
                },
                "required": ["t_ns", "seq"]
            }),
        );
    }
}

/// Reads the fields from a JSON object; the first error is kept.
pub struct JsonReader<'a> {
    object: &'a Value,
    error: Option<JsonDecodeError>,
}

impl<'a> JsonReader<'a> {
    /// A reader of `object`.
    pub fn new(object: &'a Value) -> Self {
        JsonReader { object, error: None }
    }

    /// The first error, if any.
    pub fn finish(self) -> Result<(), JsonDecodeError> {
        match self.error {
            Some(e) => Err(e),
            None => Ok(()),
        }
    }

    fn fail(&mut self, field: &str, expected: &'static str, found: Option<&Value>) {
        if self.error.is_none() {
            let found = found.map_or_else(|| "nothing".to_string(), |v| v.to_string());
            self.error = Some(JsonDecodeError::Field { field: field.to_string(), expected, found });
        }
    }

    fn get(&self, path: &[&str]) -> Option<&'a Value> {
        path.iter().try_fold(self.object, |v, k| v.get(*k))
    }

    fn read_u64(&mut self, path: &[&str]) -> Option<u64> {
        let v = self.get(path);
        let r = v.and_then(Value::as_u64);
        if r.is_none() {
            self.fail(&path.join("."), "an unsigned integer", v);
        }
        r
    }

    /// A float; JSON null stands for NaN (JSON has no NaN).
    fn as_f64(v: &Value) -> Option<f64> {
        if v.is_null() {
            Some(f64::NAN)
        } else {
            v.as_f64()
        }
    }

    fn array(&mut self, name: &'static str, max: usize) -> Option<&'a Vec<Value>> {
        let v = self.get(&[name]);
        match v.and_then(Value::as_array) {
            Some(a) if a.len() <= max => Some(a),
            Some(a) => {
                if self.error.is_none() {
                    self.error = Some(JsonDecodeError::TooLong { field: name.into(), len: a.len(), max });
                }
                None
            }
            None => {
                self.fail(name, "an array", v);
                None
            }
        }
    }
}

impl FieldVisitor for JsonReader<'_> {
    fn u64(&mut self, name: &'static str, value: &mut u64, _: &'static str) {
        if let Some(v) = self.read_u64(&[name]) {
            *value = v;
        }
    }
    fn u32(&mut self, name: &'static str, value: &mut u32, _: &'static str) {
        let v = self.get(&[name]);
        match v.and_then(Value::as_u64).and_then(|x| u32::try_from(x).ok()) {
            Some(x) => *value = x,
            None => self.fail(name, "an unsigned 32-bit integer", v),
        }
    }
    fn f64(&mut self, name: &'static str, value: &mut f64, _: &'static str) {
        let v = self.get(&[name]);
        match v.and_then(Self::as_f64) {
            Some(x) => *value = x,
            None => self.fail(name, "a number", v),
        }
    }
    fn f64s(&mut self, name: &'static str, values: &mut [f64], _: usize, _: &'static str) {
        let Some(a) = self.array(name, values.len()) else { return };
        for (i, x) in a.iter().enumerate() {
            match Self::as_f64(x) {
                Some(f) => values[i] = f,
                None => return self.fail(&format!("{name}[{i}]"), "a number", Some(x)),
            }
        }
    }
    fn u64s(&mut self, name: &'static str, values: &mut [u64], _: usize, _: &'static str) {
        let Some(a) = self.array(name, values.len()) else { return };
        for (i, x) in a.iter().enumerate() {
            match x.as_u64() {
                Some(u) => values[i] = u,
                None => return self.fail(&format!("{name}[{i}]"), "an unsigned integer", Some(x)),
            }
        }
    }
    fn code(&mut self, name: &'static str, value: &mut u32, _: fn(u32) -> Option<String>, d: &'static str) {
        self.u32(name, value, d);
    }
    fn text(&mut self, name: &'static str, value: &mut [u8], _: &'static str) {
        let v = self.get(&[name]);
        match v.and_then(Value::as_str) {
            Some(s) => {
                value.fill(0);
                let mut end = s.len().min(value.len());
                while !s.is_char_boundary(end) {
                    end -= 1;
                }
                value[..end].copy_from_slice(&s.as_bytes()[..end]);
            }
            None => self.fail(name, "a string", v),
        }
    }
    fn stamp(&mut self, stamp: &mut Stamp) {
        if let (Some(t), Some(s)) = (self.read_u64(&["stamp", "t_ns"]), self.read_u64(&["stamp", "seq"])) {
            *stamp = Stamp { t_ns: t, seq: s };
        }
    }
}
