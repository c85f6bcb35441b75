//! A JSON object that names a key twice is refused: serde_json keeps the last,
//! so a task with `"waypoints"` twice would lose the first in silence.

use std::collections::HashSet;
use std::fmt;

use serde::de::{Deserialize, Deserializer, Error, MapAccess, SeqAccess, Visitor};

/// Walks `text` (valid JSON) and names the first key an object gives twice, with its place.
pub fn check(text: &str) -> Result<(), String> {
    serde_json::from_str::<Walked>(text).map(|_| ()).map_err(|e| e.to_string())
}

struct Walked;

impl<'de> Deserialize<'de> for Walked {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        d.deserialize_any(Walk)
    }
}

struct Walk;

impl<'de> Visitor<'de> for Walk {
    type Value = Walked;

    fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str("any JSON value")
    }

    fn visit_bool<E: Error>(self, _: bool) -> Result<Walked, E> {
        Ok(Walked)
    }

    fn visit_i64<E: Error>(self, _: i64) -> Result<Walked, E> {
        Ok(Walked)
    }

    fn visit_u64<E: Error>(self, _: u64) -> Result<Walked, E> {
        Ok(Walked)
    }

    fn visit_f64<E: Error>(self, _: f64) -> Result<Walked, E> {
        Ok(Walked)
    }

    fn visit_str<E: Error>(self, _: &str) -> Result<Walked, E> {
        Ok(Walked)
    }

    fn visit_unit<E: Error>(self) -> Result<Walked, E> {
        Ok(Walked)
    }

    fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<Walked, A::Error> {
        while seq.next_element::<Walked>()?.is_some() {}
        Ok(Walked)
    }

    fn visit_map<A: MapAccess<'de>>(self, mut map: A) -> Result<Walked, A::Error> {
        let mut seen = HashSet::new();
        while let Some(key) = map.next_key::<String>()? {
            if seen.contains(&key) {
                return Err(A::Error::custom(format!("the key {key:?} is given twice in one object")));
            }
            map.next_value::<Walked>()?;
            seen.insert(key);
        }
        Ok(Walked)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_key_given_twice_is_named_with_its_place_at_any_depth() {
        assert_eq!(check(r#"{"a": [1, {"b": 2, "c": null}], "b": "x", "d": true}"#), Ok(()));
        let e = check(r#"{"a": 1, "a": 2}"#).expect_err("top level");
        assert!(e.contains("the key \"a\" is given twice") && e.contains("line 1"), "{e}");
        let e = check("{\"f\": [{\"name\": 1},\n {\"name\": 2, \"name\": 3}]}").expect_err("nested");
        assert!(e.contains("\"name\"") && e.contains("line 2"), "{e}");
    }
}
