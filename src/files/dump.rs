//! Recordings in yarpdatadumper's layout, which yarpdataplayer plays back: a
//! folder with `info.log` (what was recorded, and from which port) and
//! `data.log`, a line a message: `SEQ STAMP CONTENT`, the Bottle in YARP's text
//! form. SEQ is the sender's envelope count (-1 without one), STAMP its
//! envelope time, or the time it was received (s, 6 decimals).

use mimic_protocol::bottle::Bottle;
use mimic_protocol::text::{from_text, to_text};

/// What `info.log` says.
#[derive(Clone, Debug, PartialEq)]
pub struct Info {
    /// `Bottle`, `Image`, ...: only Bottles are replayed.
    pub kind: String,
    /// Stamp columns before the content: 2 for `tx+rx`, else 1.
    pub stamps: usize,
    /// The port the data came from, when a connection was logged.
    pub port: Option<String>,
}

/// One recorded message.
#[derive(Clone, Debug, PartialEq)]
pub struct Entry {
    pub seq: i64,
    /// The first stamp column (s): the one yarpdataplayer paces by.
    pub stamp: f64,
    pub bottle: Bottle,
}

/// The first lines of `info.log`, as yarpdatadumper writes them by default.
pub fn info_header() -> &'static str {
    "Type: Bottle;\nStamp: rx;\n"
}

/// The line `info.log` gets when `port` connects or goes.
pub fn info_source(at: f64, port: &str, connected: bool) -> String {
    format!("[{at:.6}] {port} [{}]\n", if connected { "connected" } else { "disconnected" })
}

/// One `data.log` line.
pub fn data_line(seq: i64, stamp: f64, b: &Bottle) -> String {
    format!("{seq} {stamp:.6} {}\n", to_text(b))
}

pub fn parse_info(text: &str) -> Result<Info, String> {
    let mut lines = text.lines();
    let kind = lines
        .next()
        .and_then(|l| l.strip_prefix("Type: "))
        .and_then(|t| t.split(';').next())
        .map(|t| t.trim().to_string())
        .filter(|t| !t.is_empty())
        .ok_or("the first line is not `Type: ...;`")?;
    let mut stamps = 1;
    let mut port = None;
    for l in lines {
        if let Some(s) = l.strip_prefix("Stamp: ") {
            stamps = if s.trim_end_matches(';').trim() == "tx+rx" { 2 } else { 1 };
        } else if let Some(rest) = l.strip_prefix('[') {
            // `[time] /port [connected]`
            if let Some(name) = rest.split_whitespace().nth(1) {
                port.get_or_insert_with(|| name.to_string());
            }
        }
    }
    Ok(Info { kind, stamps, port })
}

/// One `data.log` line, with `stamps` stamp columns after the sequence number.
pub fn parse_data_line(line: &str, stamps: usize) -> Result<Entry, String> {
    let b = from_text(line).map_err(|e| e.to_string())?;
    let seq = b.0.first().and_then(|v| v.as_i64()).ok_or("no sequence number first")?;
    let stamp = b.0.get(1).and_then(|v| v.as_f64()).filter(|t| t.is_finite()).ok_or("no time after the sequence number")?;
    if b.0.len() <= stamps + 1 {
        return Err("no content after the time".into());
    }
    Ok(Entry { seq, stamp, bottle: Bottle(b.0[stamps + 1..].to_vec()) })
}

#[cfg(test)]
mod tests {
    use super::*;
    use mimic_protocol::bottle::Value;

    #[test]
    fn a_line_reads_back_as_written() {
        let b = Bottle(vec![
            Value::String("left".into()),
            Value::Int64(12),
            Value::Float64(81234.000000123),
            Value::List(vec![Value::List(vec![Value::String("hand".into()), Value::Float64(320.25), Value::Float64(1.0 / 3.0)])]),
        ]);
        let line = data_line(-1, 1765760000.5, &b);
        assert!(line.starts_with("-1 1765760000.500000 left 12 81234.0000001"), "{line}");
        let e = parse_data_line(line.trim_end(), 1).unwrap();
        assert_eq!((e.seq, e.stamp), (-1, 1765760000.5));
        // what the daemon reads back: the same numbers, bit for bit
        assert_eq!(e.bottle.0[2].as_f64(), Some(81234.000000123));
        assert_eq!(to_text(&e.bottle), to_text(&b));
    }

    #[test]
    fn info_names_the_type_the_stamps_and_the_port() {
        let text = format!("{}{}", info_header(), info_source(12.5, "/mimic/tracks:o", true));
        assert_eq!(parse_info(&text).unwrap(), Info { kind: "Bottle".into(), stamps: 1, port: Some("/mimic/tracks:o".into()) });
        let both = "Type: Bottle;\nStamp: tx+rx;\n";
        assert_eq!(parse_info(both).unwrap().stamps, 2);
        assert_eq!(parse_data_line("3 10.5 11.25 a b", 2).unwrap().bottle, from_text("a b").unwrap());
    }

    #[test]
    fn broken_lines_say_what_is_wrong() {
        assert!(parse_info("").is_err());
        assert!(parse_info("Type: ;\n").is_err());
        for bad in ["", "left 1 2", "1", "1 nan x", "1 2", "1 2.5", "1 \"unterminated"] {
            assert!(parse_data_line(bad, 1).is_err(), "{bad:?}");
        }
    }
}
