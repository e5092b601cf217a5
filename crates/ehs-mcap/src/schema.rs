//! JSON schemas in the subset Foxglove reads.

use schemars::JsonSchema;
use schemars::generate::SchemaSettings;
use serde_json::Value;

/// The JSON schema of what `T` serializes, as Foxglove reads it: every property with one
/// `type` (`number`, `integer`, `string`, `boolean`, `object` or `array`), nested types
/// written in place (no `$ref`), an optional field's type without `null` (an absent value
/// is left out, never written as null), a string enum as `"enum"` (not `oneOf`). The doc
/// comments are the descriptions.
pub fn json_schema<T: JsonSchema>() -> Value {
    let generator = SchemaSettings::draft2020_12()
        .for_serialize()
        .with(|s| s.inline_subschemas = true)
        .into_generator();
    let mut schema = generator.into_root_schema_for::<T>().to_value();
    simplify(&mut schema);
    schema
}

/// Rewrites what Foxglove does not read (`["number", "null"]`, `oneOf` of string
/// constants) into what it does, everywhere in `v`.
fn simplify(v: &mut Value) {
    match v {
        Value::Object(map) => {
            if let Some(Value::Array(types)) = map.get("type") {
                let rest: Vec<Value> = types.iter().filter(|t| *t != "null").cloned().collect();
                if let [only] = rest.as_slice() {
                    map.insert("type".into(), only.clone());
                }
            }
            if let Some(Value::Array(alternatives)) = map.get("oneOf") {
                let constants: Option<Vec<Value>> = alternatives
                    .iter()
                    .map(|a| (a["type"] == "string").then(|| a["const"].clone()))
                    .collect();
                if let Some(constants) = constants.filter(|c| c.iter().all(Value::is_string)) {
                    map.remove("oneOf");
                    map.insert("type".into(), "string".into());
                    map.insert("enum".into(), Value::Array(constants));
                }
            }
            map.values_mut().for_each(simplify);
        }
        Value::Array(items) => items.iter_mut().for_each(simplify),
        _ => {}
    }
}
