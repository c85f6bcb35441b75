//! The text form of Bottles, as `yarp read` prints them and `yarp write` parses
//! them: `1 2.5 "two words" [vocab] {1 2 3} (nested list)`.

use crate::bottle::{vocab, vocab_str, Bottle, Budget, Value};
use crate::error::{Result, WireError};

/// Deepest nesting the parser follows.
pub const MAX_DEPTH: usize = 32;

/// The Bottle as YARP prints it.
pub fn to_text(b: &Bottle) -> String {
    let mut out = String::new();
    items_text(&b.0, &mut out);
    out
}

fn items_text(items: &[Value], out: &mut String) {
    for (i, v) in items.iter().enumerate() {
        if i > 0 {
            out.push(' ');
        }
        value_text(v, out);
    }
}

fn value_text(v: &Value, out: &mut String) {
    match v {
        Value::Int8(x) => out.push_str(&x.to_string()),
        Value::Int16(x) => out.push_str(&x.to_string()),
        Value::Int32(x) => out.push_str(&x.to_string()),
        Value::Int64(x) => out.push_str(&x.to_string()),
        Value::Float32(x) => out.push_str(&float_text(f64::from(*x))),
        Value::Float64(x) => out.push_str(&float_text(*x)),
        Value::Vocab(0) => out.push_str("false"),
        Value::Vocab(49) => out.push_str("true"),
        Value::Vocab(x) => {
            out.push('[');
            out.push_str(&vocab_str(*x));
            out.push(']');
        }
        Value::String(s) => quote(s, out),
        Value::Blob(b) => {
            out.push('{');
            let bytes: Vec<String> = b.iter().map(u8::to_string).collect();
            out.push_str(&bytes.join(" "));
            out.push('}');
        }
        Value::List(items) => {
            out.push('(');
            items_text(items, out);
            out.push(')');
        }
    }
}

/// A float as YARP prints it: C's `%.21g`, with `.0` added to integral values.
pub fn float_text(x: f64) -> String {
    if x.is_nan() {
        return if x.is_sign_negative() { "-nan".into() } else { "nan".into() };
    }
    if x.is_infinite() {
        return if x < 0.0 { "-inf".into() } else { "inf".into() };
    }
    const P: i32 = 21;
    let mut s = if x == 0.0 {
        if x.is_sign_negative() {
            "-0".to_string()
        } else {
            "0".to_string()
        }
    } else {
        let sci = format!("{:.*e}", (P - 1) as usize, x);
        let (mantissa, exp) = sci.split_once('e').unwrap_or((&sci, "0"));
        let exp: i32 = exp.parse().unwrap_or(0);
        if !(-4..P).contains(&exp) {
            let m = trim_zeros(mantissa);
            format!("{m}e{}{:02}", if exp < 0 { '-' } else { '+' }, exp.abs())
        } else {
            trim_zeros(&format!("{:.*}", (P - 1 - exp) as usize, x)).to_string()
        }
    };
    if !s.contains('.') && !s.contains('e') {
        s.push_str(".0");
    }
    s
}

fn trim_zeros(s: &str) -> &str {
    if s.contains('.') {
        s.trim_end_matches('0').trim_end_matches('.')
    } else {
        s
    }
}

/// A string in the quotes YARP puts around anything that is not a plain word.
fn quote(s: &str, out: &mut String) {
    let plain = !s.is_empty()
        && s != "true"
        && s != "false"
        && s.bytes().enumerate().all(|(i, c)| c.is_ascii_alphabetic() || c == b'_' || (i > 0 && (c.is_ascii_digit() || c == b'.' || c == b'-')));
    if plain {
        out.push_str(s);
        return;
    }
    out.push('"');
    for ch in s.chars() {
        match ch {
            '\n' => out.push_str("\\n"),
            '\r' => out.push_str("\\r"),
            '\0' => out.push_str("\\0"),
            '\\' | '"' => {
                out.push('\\');
                out.push(ch);
            }
            _ => out.push(ch),
        }
    }
    out.push('"');
}

/// Parses a line the way `yarp write` does. What the values hold is charged, as
/// [`Bottle::decode`] charges its own, against [`EXPANSION`](crate::bottle::EXPANSION) times the line plus
/// [`FLOOR`](crate::bottle::FLOOR): a line of a million one-letter words is refused, not expanded.
pub fn from_text(line: &str) -> Result<Bottle> {
    let mut budget = Budget::new(line.len(), "values of a text line");
    Ok(Bottle(parse_items(line, 0, &mut budget)?))
}

fn parse_items(line: &str, depth: usize, budget: &mut Budget) -> Result<Vec<Value>> {
    if depth > MAX_DEPTH {
        return Err(WireError::TooDeep { limit: MAX_DEPTH });
    }
    let mut items = Vec::new();
    // a word is the stretch of the line from where it begins: a slice, never a copy
    let mut start = 0;
    let (mut quoted, mut back, mut begun) = (false, false, false);
    let (mut nested, mut nested_alt) = (0i32, 0i32);
    for (at, ch) in line.char_indices().chain(std::iter::once((line.len(), ' '))) {
        if back {
            back = false;
            continue;
        }
        if !begun && !matches!(ch, ' ' | '\t' | '\n' | '\r') {
            begun = true;
            start = at;
        }
        if !begun {
            continue;
        }
        if ch == '"' {
            quoted = !quoted;
        }
        if !quoted {
            match ch {
                '(' => nested += 1,
                ')' => nested -= 1,
                '{' => nested_alt += 1,
                '}' => nested_alt -= 1,
                _ => {}
            }
        }
        if ch == '\\' {
            back = true;
        } else if !quoted && matches!(ch, ',' | ' ' | '\t' | '\n' | '\r') && nested == 0 && nested_alt == 0 {
            let arg = &line[start..at];
            // a separator that begins a word (",," or a leading ",") gives none, as in YARP
            if !arg.is_empty() {
                // the value, and the room it takes in a list that doubles as it grows
                budget.charge(2 * std::mem::size_of::<Value>())?;
                items.push(if arg == "null" { Value::Vocab(vocab("null")) } else { word(arg, depth, budget)? });
            }
            begun = false;
        }
    }
    Ok(items)
}

/// One word of a line: a number, a list, a vocab, a blob or a string.
fn word(s: &str, depth: usize, budget: &mut Budget) -> Result<Value> {
    let first = s.as_bytes()[0];
    if number_like(s) && (first.is_ascii_digit() || matches!(first, b'+' | b'-' | b'.' | b'i' | b'n')) && (first != b'.' || s.len() > 1) {
        if s == "inf" || s == "-inf" || s == "nan" || s.contains(['.', 'e', 'E']) && !is_hex(s) {
            return Ok(Value::Float64(parse_float(s)));
        }
        let v = parse_int(s);
        return Ok(match i32::try_from(v) {
            Ok(small) => Value::Int32(small),
            Err(_) => Value::Int64(v),
        });
    }
    Ok(match first {
        b'(' => Value::List(parse_items(inner(s), depth + 1, budget)?),
        b'[' => Value::Vocab(vocab(inner(s))),
        b'{' => Value::Blob(parse_items(inner(s), depth + 1, budget)?.iter().map(|v| v.as_i64().unwrap_or(0) as u8).collect()),
        _ => {
            budget.charge(crate::bottle::heap_bytes(s.len()))?;
            let text = unquote(s);
            match (first, text.as_str()) {
                (b'"', _) => Value::String(text),
                (_, "true") => Value::Vocab(u32::from(b'1')),
                (_, "false") => Value::Vocab(0),
                _ => Value::String(text),
            }
        }
    })
}

/// `s` without its first and last character (the brackets around a nested word).
fn inner(s: &str) -> &str {
    let mut chars = s.chars();
    chars.next();
    chars.next_back();
    chars.as_str()
}

fn is_hex(s: &str) -> bool {
    let t = s.trim_start_matches(['+', '-']);
    t.starts_with("0x") || t.starts_with("0X")
}

/// YARP's test for a word that reads as a number (BottleImpl::smartAdd).
fn number_like(s: &str) -> bool {
    if s == "inf" || s == "-inf" || s == "nan" {
        return true;
    }
    let (mut preamble, mut hex, mut periods, mut signs, mut hex_start) = (true, false, 0, 0, 0);
    for (i, c) in s.bytes().enumerate() {
        if c == b'.' {
            periods += 1;
            if periods > 1 {
                return false;
            }
        }
        if preamble && (c == b'x' || c == b'X') {
            hex = true;
            hex_start = i;
            continue;
        }
        if preamble && matches!(c, b'0' | b'+' | b'-') {
            if c != b'0' {
                signs += 1;
                if signs > 1 {
                    return false;
                }
            }
            continue;
        }
        preamble = false;
        let ok = c.is_ascii_digit() || matches!(c, b'.' | b'e' | b'E' | b'+' | b'-') || (hex && c.is_ascii_hexdigit());
        if !ok {
            return false;
        }
    }
    !(hex && s.len() - (hex_start + 1) > 8)
}

/// `strtoll(s, 0, 0)`: decimal, `0x` hex or leading-zero octal, up to the first stray character.
fn parse_int(s: &str) -> i64 {
    let (neg, t) = match s.as_bytes().first() {
        Some(b'-') => (true, &s[1..]),
        Some(b'+') => (false, &s[1..]),
        _ => (false, s),
    };
    let (radix, digits) = if let Some(h) = t.strip_prefix("0x").or_else(|| t.strip_prefix("0X")) {
        (16, h)
    } else if t.len() > 1 && t.starts_with('0') {
        (8, &t[1..])
    } else {
        (10, t)
    };
    let end = digits.find(|c: char| !c.is_digit(radix)).unwrap_or(digits.len());
    let v = i64::from_str_radix(&digits[..end], radix).unwrap_or(if end == 0 { 0 } else { i64::MAX });
    if neg {
        v.wrapping_neg()
    } else {
        v
    }
}

/// YARP's float parsing: the whole word or nothing (0.0).
fn parse_float(s: &str) -> f64 {
    match s {
        "inf" => f64::INFINITY,
        "-inf" => f64::NEG_INFINITY,
        "nan" => f64::NAN,
        _ => s.parse().unwrap_or(0.0),
    }
}

/// A string word without its quotes and escapes.
fn unquote(s: &str) -> String {
    // a quoted word's first and last character are its quotes
    let body = if s.starts_with('"') { inner(s) } else { s };
    let mut out = String::with_capacity(body.len());
    let mut back = false;
    for c in body.chars() {
        if c == '\\' {
            if back {
                out.push('\\');
            }
            back = !back;
            continue;
        }
        if back {
            out.push(match c {
                'n' => '\n',
                'r' => '\r',
                '0' => '\0',
                other => other,
            });
        } else {
            out.push(c);
        }
        back = false;
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn round(line: &str) -> String {
        to_text(&from_text(line).unwrap())
    }

    #[test]
    fn words_become_the_types_yarp_gives_them() {
        let b = from_text("1 -2 3000000000 0x1F 2.5 1e3 [add] {1 2 255} hello \"two words\" true null (1 (2 3))").unwrap();
        assert_eq!(
            b.0,
            vec![
                Value::Int32(1),
                Value::Int32(-2),
                Value::Int64(3_000_000_000),
                Value::Int32(31),
                Value::Float64(2.5),
                Value::Float64(1000.0),
                Value::Vocab(vocab("add")),
                Value::Blob(vec![1, 2, 255]),
                Value::String("hello".into()),
                Value::String("two words".into()),
                Value::Vocab(u32::from(b'1')),
                Value::Vocab(vocab("null")),
                Value::List(vec![Value::Int32(1), Value::List(vec![Value::Int32(2), Value::Int32(3)])]),
            ]
        );
    }

    #[test]
    fn printing_matches_yarp() {
        assert_eq!(round("1 2.5 hello [ok]"), "1 2.5 hello [ok]");
        assert_eq!(round("\"two words\" \"say \\\"hi\\\"\""), "\"two words\" \"say \\\"hi\\\"\"");
        assert_eq!(float_text(0.1), "0.100000000000000005551");
        assert_eq!(float_text(3.0), "3.0");
        assert_eq!(float_text(1e30), "1.00000000000000001988e+30");
        assert_eq!(float_text(1e-5), "1.0000000000000000818e-05");
        assert_eq!(float_text(123456.789), "123456.789000000004307");
        assert_eq!(float_text(1e20), "100000000000000000000.0");
        assert_eq!(float_text(1e21), "1e+21");
        assert_eq!(round("x2 2x _a -a 1a"), "x2 \"2x\" _a \"-a\" \"1a\"");
        assert_eq!(round("\"\" true \"true\""), "\"\" true \"true\"");
        assert_eq!(round("(a (b c)) {7 8}"), "(a (b c)) {7 8}");
    }

    #[test]
    fn non_ascii_and_escapes_survive() {
        let b = from_text("\"ünï cödé\" \"a\\nb\"").unwrap();
        assert_eq!(b.0, vec![Value::String("ünï cödé".into()), Value::String("a\nb".into())]);
        assert_eq!(from_text(&to_text(&b)).unwrap(), b);
    }

    #[test]
    fn commas_separate_and_empty_words_are_skipped() {
        // ",*" is the fuzzer's find: a word begun by a comma was empty, and read past its end
        assert_eq!(from_text(",*").unwrap().0, vec![Value::String("*".into())]);
        assert_eq!(from_text("1,,2, ,").unwrap().0, vec![Value::Int32(1), Value::Int32(2)]);
        assert_eq!(from_text("(,) {,}").unwrap().0, vec![Value::List(vec![]), Value::Blob(vec![])]);
        assert_eq!(from_text(",").unwrap().0, vec![]);
    }

    #[test]
    fn deep_nesting_is_an_error_not_a_stack_overflow() {
        let line = "(".repeat(10_000) + &")".repeat(10_000);
        assert!(matches!(from_text(&line), Err(WireError::TooDeep { .. })));
    }
}
