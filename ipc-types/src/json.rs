//! The JSON form of bus messages: what `auv echo` prints, what the flight recorder writes into
//! its MCAP channels (with a JSON Schema per message type, so Foxglove and PlotJuggler open the
//! logs without plugins), and what `auv replay` reads back into typed messages.
//!
//! JSON has no NaN: `serde_json` writes a non-finite float as `null`. Bus messages have no
//! optional fields, so [`from_json`] reads every `null` where a float is expected as NaN, and a
//! message with NaN fields (an altitude-less mission leg, an injected NaN sensor fault) comes
//! back as it went in. Floats are printed in their shortest round-tripping form and parsed with
//! `serde_json`'s `float_roundtrip`, so every finite value comes back bit for bit.

use crate::Message;
use serde::de::value::StringDeserializer;
use serde::de::{self, DeserializeSeed, IntoDeserializer, MapAccess, SeqAccess, Visitor};
use serde_json::{Map, Value};

/// Why a JSON message could not be read back.
#[derive(Debug, thiserror::Error)]
#[error("{schema}: {reason}")]
pub struct JsonError {
    pub schema: &'static str,
    pub reason: String,
}

/// The message as JSON bytes.
pub fn to_json<T: Message>(message: &T) -> Vec<u8> {
    // Serializing a plain struct into a Vec cannot fail: no maps with non-string keys, no I/O.
    serde_json::to_vec(message).unwrap_or_default()
}

/// A message from its JSON form, `null` floats as NaN.
pub fn from_json<T: Message>(bytes: &[u8]) -> Result<T, JsonError> {
    let error = |reason: String| JsonError {
        schema: T::schema_name(),
        reason,
    };
    let value: Value = serde_json::from_slice(bytes).map_err(|e| error(e.to_string()))?;
    serde_path_to_error::deserialize(NanAware(value)).map_err(|e| {
        let path = e.path().to_string();
        error(format!("at `{path}`: {}", e.into_inner()))
    })
}

/// A JSON Schema (draft 2020-12) of `T`'s JSON form, inferred from its serialized example:
/// objects with their properties, integers, numbers (which may be `null`: NaN), strings,
/// booleans and arrays with the schema of their first element.
pub fn schema<T: Message>() -> Value {
    let example = serde_json::to_value(T::schema_example()).unwrap_or(Value::Null);
    let mut schema = schema_of(&example);
    if let Value::Object(map) = &mut schema {
        map.insert(
            "$schema".into(),
            "https://json-schema.org/draft/2020-12/schema".into(),
        );
        map.insert("title".into(), T::schema_name().into());
    }
    schema
}

fn schema_of(value: &Value) -> Value {
    let mut map = Map::new();
    match value {
        Value::Null => {
            map.insert("type".into(), serde_json::json!(["number", "null"]));
        }
        Value::Bool(_) => {
            map.insert("type".into(), "boolean".into());
        }
        Value::Number(n) if n.is_f64() => {
            map.insert("type".into(), serde_json::json!(["number", "null"]));
        }
        Value::Number(_) => {
            map.insert("type".into(), "integer".into());
        }
        Value::String(_) => {
            map.insert("type".into(), "string".into());
        }
        Value::Array(items) => {
            map.insert("type".into(), "array".into());
            map.insert(
                "items".into(),
                items
                    .first()
                    .map(schema_of)
                    .unwrap_or(Value::Object(Map::new())),
            );
        }
        Value::Object(fields) => {
            map.insert("type".into(), "object".into());
            let properties: Map<String, Value> = fields
                .iter()
                .map(|(name, field)| (name.clone(), schema_of(field)))
                .collect();
            map.insert("properties".into(), Value::Object(properties));
        }
    }
    Value::Object(map)
}

/// Copies `from` into the fixed-capacity `into` and returns the count; an error when it does
/// not fit. For the `Deserialize` impls of messages with a count and an array.
pub(crate) fn fill<T: Copy, E: de::Error>(
    field: &'static str,
    into: &mut [T],
    from: &[T],
) -> Result<u32, E> {
    if from.len() > into.len() {
        return Err(E::custom(format_args!(
            "`{field}` has {} entries, the message holds at most {}",
            from.len(),
            into.len()
        )));
    }
    into[..from.len()].copy_from_slice(from);
    Ok(from.len() as u32)
}

/// A `serde_json::Value` deserializer that reads `null` as NaN where a float is asked for.
struct NanAware(Value);

impl<'de> de::Deserializer<'de> for NanAware {
    type Error = serde_json::Error;

    fn deserialize_any<V: Visitor<'de>>(self, visitor: V) -> Result<V::Value, Self::Error> {
        match self.0 {
            Value::Null => visitor.visit_unit(),
            Value::Bool(b) => visitor.visit_bool(b),
            Value::Number(n) => {
                if let Some(u) = n.as_u64() {
                    visitor.visit_u64(u)
                } else if let Some(i) = n.as_i64() {
                    visitor.visit_i64(i)
                } else {
                    visitor.visit_f64(n.as_f64().unwrap_or(f64::NAN))
                }
            }
            Value::String(s) => visitor.visit_string(s),
            Value::Array(items) => visitor.visit_seq(Seq(items.into_iter())),
            Value::Object(fields) => visitor.visit_map(Fields {
                fields: fields.into_iter(),
                value: None,
            }),
        }
    }

    fn deserialize_f64<V: Visitor<'de>>(self, visitor: V) -> Result<V::Value, Self::Error> {
        match self.0 {
            Value::Null => visitor.visit_f64(f64::NAN),
            other => NanAware(other).deserialize_any(visitor),
        }
    }

    fn deserialize_f32<V: Visitor<'de>>(self, visitor: V) -> Result<V::Value, Self::Error> {
        match self.0 {
            Value::Null => visitor.visit_f32(f32::NAN),
            other => NanAware(other).deserialize_any(visitor),
        }
    }

    fn deserialize_option<V: Visitor<'de>>(self, visitor: V) -> Result<V::Value, Self::Error> {
        match self.0 {
            Value::Null => visitor.visit_none(),
            other => visitor.visit_some(NanAware(other)),
        }
    }

    /// Unit variants only: the bus's enums are C-like and written as their names.
    fn deserialize_enum<V: Visitor<'de>>(
        self,
        _name: &'static str,
        _variants: &'static [&'static str],
        visitor: V,
    ) -> Result<V::Value, Self::Error> {
        match self.0 {
            Value::String(s) => {
                let variant: StringDeserializer<serde_json::Error> = s.into_deserializer();
                visitor.visit_enum(variant)
            }
            other => Err(de::Error::invalid_type(
                de::Unexpected::Other(&other.to_string()),
                &"the name of a variant",
            )),
        }
    }

    serde::forward_to_deserialize_any! {
        bool i8 i16 i32 i64 i128 u8 u16 u32 u64 u128 char str string bytes byte_buf unit
        unit_struct newtype_struct seq tuple tuple_struct map struct identifier ignored_any
    }
}

struct Seq(std::vec::IntoIter<Value>);

impl<'de> SeqAccess<'de> for Seq {
    type Error = serde_json::Error;

    fn next_element_seed<S: DeserializeSeed<'de>>(
        &mut self,
        seed: S,
    ) -> Result<Option<S::Value>, Self::Error> {
        self.0
            .next()
            .map(|value| seed.deserialize(NanAware(value)))
            .transpose()
    }

    fn size_hint(&self) -> Option<usize> {
        Some(self.0.len())
    }
}

struct Fields {
    fields: serde_json::map::IntoIter,
    value: Option<Value>,
}

impl<'de> MapAccess<'de> for Fields {
    type Error = serde_json::Error;

    fn next_key_seed<K: DeserializeSeed<'de>>(
        &mut self,
        seed: K,
    ) -> Result<Option<K::Value>, Self::Error> {
        match self.fields.next() {
            Some((key, value)) => {
                self.value = Some(value);
                let key: StringDeserializer<serde_json::Error> = key.into_deserializer();
                seed.deserialize(key).map(Some)
            }
            None => Ok(None),
        }
    }

    fn next_value_seed<V: DeserializeSeed<'de>>(
        &mut self,
        seed: V,
    ) -> Result<V::Value, Self::Error> {
        let value = self
            .value
            .take()
            .ok_or_else(|| de::Error::custom("a value without its key"))?;
        seed.deserialize(NanAware(value))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::topics::{self, TopicVisitor};
    use crate::{Header, MissionItem, MissionPlan, NavState, SonarContact, SonarContacts, Topic};

    #[test]
    fn nan_fields_come_back_as_nan_and_finite_ones_bit_for_bit() {
        let mut plan = MissionPlan {
            header: Header::stamped(123_456_789_012, crate::source::TOOL),
            mission_id: 7,
            ..MissionPlan::default()
        };
        plan.items[0] = MissionItem {
            north_m: 0.1 + 0.2,
            east_m: -1.0 / 3.0,
            depth_m: f64::NAN,
            altitude_m: 2.5,
            ..MissionItem::default()
        };
        plan.count = 1;
        let json = to_json(&plan);
        assert!(String::from_utf8_lossy(&json).contains("\"depth_m\":null"));
        let back: MissionPlan = from_json(&json).unwrap();
        assert_eq!(back.count, 1);
        assert_eq!(back.mission_id, 7);
        assert_eq!(back.header, plan.header);
        assert!(back.items[0].depth_m.is_nan());
        assert_eq!(back.items[0].north_m.to_bits(), (0.1f64 + 0.2).to_bits());
        assert_eq!(back.items[0].east_m.to_bits(), (-1.0f64 / 3.0).to_bits());
        assert_eq!(back.items[1], MissionItem::default());

        let mut ping = SonarContacts::default();
        ping.push(SonarContact {
            range_m: 12.345_678,
            bearing_rad: f32::NAN,
            elevation_rad: -0.1,
            strength: 0.9,
        });
        let back: SonarContacts = from_json(&to_json(&ping)).unwrap();
        assert_eq!(back.count, 1);
        assert_eq!(back.contacts[0].range_m.to_bits(), 12.345_678f32.to_bits());
        assert!(back.contacts[0].bearing_rad.is_nan());
    }

    #[test]
    fn bad_json_names_the_message_and_the_problem() {
        let error = from_json::<NavState>(b"{\"header\": 3}").unwrap_err();
        assert_eq!(error.schema, NavState::schema_name());
        assert!(error.reason.contains("header"), "{error}");
        let mut too_many = serde_json::to_value(SonarContacts::default()).unwrap();
        too_many["contacts"] = Value::Array(
            (0..=SonarContacts::CAPACITY)
                .map(|_| serde_json::to_value(SonarContact::EMPTY).unwrap())
                .collect(),
        );
        let error = from_json::<SonarContacts>(too_many.to_string().as_bytes()).unwrap_err();
        assert!(error.reason.contains("at most 64"), "{error}");
    }

    /// Every topic's example message survives JSON, and its schema describes its fields.
    #[test]
    fn every_topic_round_trips_and_has_a_schema_of_its_fields() {
        struct RoundTrip;
        impl TopicVisitor for RoundTrip {
            type Output = ();
            fn visit<T: Message>(self, topic: Topic<T>) {
                let example = T::schema_example();
                let json = to_json(&example);
                let back: T = from_json(&json).unwrap_or_else(|e| panic!("{}: {e}", topic.name));
                assert_eq!(to_json(&back), json, "{}", topic.name);
                let schema = schema::<T>();
                assert_eq!(schema["title"], T::schema_name());
                let value: Value = serde_json::from_slice(&json).unwrap();
                for field in value.as_object().unwrap().keys() {
                    assert!(
                        schema["properties"].get(field).is_some(),
                        "{}: no schema for {field}",
                        topic.name
                    );
                }
                assert_eq!(
                    schema["properties"]["header"]["properties"]["stamp_ns"]["type"],
                    "integer"
                );
            }
        }
        for info in topics::ALL {
            topics::visit(info.name, RoundTrip).unwrap();
        }
        let nav = schema::<NavState>();
        assert_eq!(nav["properties"]["position_ned_m"]["type"], "array");
        assert_eq!(
            nav["properties"]["position_ned_m"]["items"]["type"],
            serde_json::json!(["number", "null"])
        );
        let sonar = schema::<SonarContacts>();
        assert_eq!(
            sonar["properties"]["contacts"]["items"]["properties"]["range_m"]["type"],
            serde_json::json!(["number", "null"])
        );
    }
}
