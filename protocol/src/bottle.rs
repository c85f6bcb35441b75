//! YARP Bottles: typed values and nested lists, in YARP's binary form.
//!
//! A Bottle on the wire is `[list tag] [count] items..`, each item `[tag]
//! [payload]`; when every item of a list has the same simple tag, the list
//! tag carries it (`LIST | tag`) and the items carry none. Numbers are
//! little-endian; a string is `[len] bytes` (YARP 3 writes no terminating NUL).

use bytes::{BufMut, BytesMut};

use crate::error::{Result, WireError};

pub mod tag {
    pub const INT8: i32 = 32;
    pub const INT16: i32 = 64;
    pub const INT32: i32 = 1;
    pub const INT64: i32 = 1 + 16;
    pub const VOCAB32: i32 = 1 + 8;
    pub const FLOAT32: i32 = 128;
    pub const FLOAT64: i32 = 2 + 8;
    pub const STRING: i32 = 4;
    pub const BLOB: i32 = 4 + 8;
    pub const LIST: i32 = 256;
    pub const DICT: i32 = 512;
    /// The bits of a list tag that name its items' common type.
    pub const UNIT_MASK: i32 = LIST - 1;
}

#[derive(Clone, Debug, PartialEq)]
pub enum Value {
    Int8(i8),
    Int16(i16),
    Int32(i32),
    Int64(i64),
    Float32(f32),
    Float64(f64),
    /// Up to four ASCII characters packed little-endian, printed `[abcd]`.
    Vocab(u32),
    String(String),
    Blob(Vec<u8>),
    List(Vec<Value>),
}

/// A Bottle is the top-level list.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Bottle(pub Vec<Value>);

/// Limits a decoder applies before it trusts a length.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Limits {
    /// Longest string or blob, and most items of one list.
    pub max_len: usize,
    /// Deepest nesting of lists.
    pub max_depth: usize,
}

impl Default for Limits {
    fn default() -> Self {
        Limits { max_len: 64 << 20, max_depth: 32 }
    }
}

/// Decoding `n` wire bytes may allocate at most `EXPANSION * n + FLOOR` bytes of
/// values. A decoded item takes [`VALUE_BYTES`] whatever it is, so most Bottles
/// stay within 4x of their wire size (a specialised list of int32 or float32 8x);
/// only specialised lists of int8 or int16, one or two wire bytes an item, can
/// exceed it, and they are refused before the list is allocated.
pub const EXPANSION: usize = 8;
pub const FLOOR: usize = 64 << 10;
/// What a heap allocation of `n` bytes takes from glibc's malloc: `n` and an
/// 8-byte header, rounded up to 16, and 32 at least. Strings, blobs and lists
/// are charged this, so that the bound holds in the memory the process really
/// uses (a one-byte string takes 32), not only in the sizes it asks for.
pub fn heap_bytes(n: usize) -> usize {
    (n.saturating_add(8 + 15) & !15).max(32)
}
/// What one decoded item takes in memory.
pub const VALUE_BYTES: usize = std::mem::size_of::<Value>();

/// Packs up to four characters the way YARP's `createVocab32` does.
pub fn vocab(s: &str) -> u32 {
    s.bytes().take(4).enumerate().fold(0, |v, (i, b)| v | (u32::from(b) << (8 * i)))
}

/// The characters of a vocab; zero bytes are skipped, as YARP does.
pub fn vocab_str(v: u32) -> String {
    v.to_le_bytes().iter().filter(|&&b| b != 0).map(|&b| b as char).collect()
}

impl Value {
    pub fn tag(&self) -> i32 {
        match self {
            Value::Int8(_) => tag::INT8,
            Value::Int16(_) => tag::INT16,
            Value::Int32(_) => tag::INT32,
            Value::Int64(_) => tag::INT64,
            Value::Float32(_) => tag::FLOAT32,
            Value::Float64(_) => tag::FLOAT64,
            Value::Vocab(_) => tag::VOCAB32,
            Value::String(_) => tag::STRING,
            Value::Blob(_) => tag::BLOB,
            Value::List(items) => tag::LIST | common_tag(items),
        }
    }

    pub fn as_f64(&self) -> Option<f64> {
        match *self {
            Value::Int8(v) => Some(v.into()),
            Value::Int16(v) => Some(v.into()),
            Value::Int32(v) => Some(v.into()),
            Value::Int64(v) => Some(v as f64),
            Value::Float32(v) => Some(v.into()),
            Value::Float64(v) => Some(v),
            _ => None,
        }
    }

    pub fn as_i64(&self) -> Option<i64> {
        match *self {
            Value::Int8(v) => Some(v.into()),
            Value::Int16(v) => Some(v.into()),
            Value::Int32(v) => Some(v.into()),
            Value::Int64(v) => Some(v),
            _ => None,
        }
    }

    pub fn as_str(&self) -> Option<&str> {
        match self {
            Value::String(s) => Some(s),
            _ => None,
        }
    }

    pub fn as_list(&self) -> Option<&[Value]> {
        match self {
            Value::List(items) => Some(items),
            _ => None,
        }
    }

    /// Whether this is the vocab `name` (YARP commands such as `[add]`).
    pub fn is_vocab(&self, name: &str) -> bool {
        matches!(self, Value::Vocab(v) if *v == vocab(name))
    }
}

/// The tag every item shares when it is a simple one, else 0 (YARP's specialisation).
fn common_tag(items: &[Value]) -> i32 {
    let Some(first) = items.first() else { return 0 };
    let t = first.tag();
    if t & (tag::LIST | tag::DICT) != 0 || items.iter().any(|v| v.tag() != t) {
        0
    } else {
        t
    }
}

impl Bottle {
    pub fn new(items: Vec<Value>) -> Self {
        Bottle(items)
    }

    /// The binary form, as YARP writes a Bottle.
    pub fn encode(&self, out: &mut BytesMut) {
        encode_list(&self.0, true, out);
    }

    pub fn to_bytes(&self) -> Vec<u8> {
        self.payload().to_vec()
    }

    /// The binary form as a message payload.
    pub fn payload(&self) -> bytes::Bytes {
        let mut out = BytesMut::new();
        self.encode(&mut out);
        out.freeze()
    }

    /// Parses one Bottle from exactly `bytes`.
    pub fn decode(bytes: &[u8], limits: &Limits) -> Result<Self> {
        let (b, used) = Self::decode_prefix(bytes, limits)?;
        if used != bytes.len() {
            return Err(WireError::Malformed { what: "bottle", detail: format!("{} bytes after the last item", bytes.len() - used) });
        }
        Ok(b)
    }

    /// Parses the Bottle at the start of `bytes` and says how many bytes it took;
    /// [`WireError::Truncated`] means more bytes are needed.
    pub fn decode_prefix(bytes: &[u8], limits: &Limits) -> Result<(Self, usize)> {
        let mut r = Reader::new(bytes, limits);
        let top = r.i32("list tag")?;
        if top & tag::LIST == 0 || top & tag::DICT != 0 {
            return Err(WireError::UnknownTag { what: "bottle", tag: top });
        }
        let items = r.list(top & tag::UNIT_MASK, 1)?;
        Ok((Bottle(items), bytes.len() - r.buf.len()))
    }
}

/// One top-level item of an encoded Bottle, not decoded: its tag and its payload bytes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct RawItem<'a> {
    pub tag: i32,
    pub payload: &'a [u8],
}

impl RawItem<'_> {
    pub fn value(&self, limits: &Limits) -> Result<Value> {
        Reader::new(self.payload, limits).value(self.tag, 1)
    }
}

/// The top-level items of the Bottle at the start of `bytes`, and how many bytes
/// it takes, with strings, blobs and lists checked but not decoded: for a reader
/// that wants a few numbers out of a large message.
pub fn skim<'a>(bytes: &'a [u8], limits: &Limits) -> Result<(Vec<RawItem<'a>>, usize)> {
    let mut r = Reader::new(bytes, limits);
    let top = r.i32("list tag")?;
    if top & tag::LIST == 0 || top & tag::DICT != 0 {
        return Err(WireError::UnknownTag { what: "bottle", tag: top });
    }
    let common = top & tag::UNIT_MASK;
    let n = r.len("list length", if common == 0 { 4 } else { payload_min(common) })?;
    r.charge(heap_bytes(n.saturating_mul(std::mem::size_of::<RawItem>())))?;
    let mut items = Vec::with_capacity(n);
    for _ in 0..n {
        let t = if common == 0 { r.i32("item tag")? } else { common };
        let start = r.buf;
        r.skip(t, 1)?;
        items.push(RawItem { tag: t, payload: &start[..start.len() - r.buf.len()] });
    }
    Ok((items, bytes.len() - r.buf.len()))
}

/// Appends the head of a mixed list of `count` items, to be followed by `count`
/// [`encode_item`]s: for messages built in pieces.
pub fn encode_mixed_head(count: usize, out: &mut BytesMut) {
    out.put_i32_le(tag::LIST);
    out.put_i32_le(count as i32);
}

/// Appends one item of a mixed list: its tag and its payload.
pub fn encode_item(v: &Value, out: &mut BytesMut) {
    out.put_i32_le(v.tag());
    encode_payload(v, out);
}

fn encode_list(items: &[Value], with_tag: bool, out: &mut BytesMut) {
    let common = common_tag(items);
    if with_tag {
        out.put_i32_le(tag::LIST | common);
    }
    out.put_i32_le(items.len() as i32);
    for v in items {
        if common == 0 {
            out.put_i32_le(v.tag());
        }
        encode_payload(v, out);
    }
}

fn encode_payload(v: &Value, out: &mut BytesMut) {
    match v {
        Value::Int8(x) => out.put_i8(*x),
        Value::Int16(x) => out.put_i16_le(*x),
        Value::Int32(x) => out.put_i32_le(*x),
        Value::Int64(x) => out.put_i64_le(*x),
        Value::Float32(x) => out.put_f32_le(*x),
        Value::Float64(x) => out.put_f64_le(*x),
        Value::Vocab(x) => out.put_u32_le(*x),
        Value::String(s) => {
            out.put_i32_le(s.len() as i32);
            out.put_slice(s.as_bytes());
        }
        Value::Blob(b) => {
            out.put_i32_le(b.len() as i32);
            out.put_slice(b);
        }
        Value::List(items) => encode_list(items, false, out),
    }
}

struct Reader<'a> {
    buf: &'a [u8],
    limits: Limits,
    budget: Budget,
}

/// What the values decoded from `size` bytes may still hold: [`EXPANSION`]
/// times the size plus [`FLOOR`], charged as they are made.
pub(crate) struct Budget {
    left: usize,
    size: usize,
    what: &'static str,
}

impl Budget {
    pub(crate) fn new(size: usize, what: &'static str) -> Self {
        Budget { left: size.saturating_mul(EXPANSION).saturating_add(FLOOR), size, what }
    }

    pub(crate) fn charge(&mut self, bytes: usize) -> Result<()> {
        if bytes > self.left {
            let limit = self.size.saturating_mul(EXPANSION).saturating_add(FLOOR);
            return Err(WireError::TooLong { what: self.what, len: (limit - self.left).saturating_add(bytes) as u64, limit: limit as u64 });
        }
        self.left -= bytes;
        Ok(())
    }
}

impl<'a> Reader<'a> {
    fn new(buf: &'a [u8], limits: &Limits) -> Self {
        Reader { buf, limits: *limits, budget: Budget::new(buf.len(), "decoded bottle") }
    }

    /// Takes `bytes` from the budget before they are allocated.
    fn charge(&mut self, bytes: usize) -> Result<()> {
        self.budget.charge(bytes)
    }

    fn take(&mut self, n: usize, what: &'static str) -> Result<&'a [u8]> {
        if self.buf.len() < n {
            return Err(WireError::Truncated { what, need: n - self.buf.len() });
        }
        let (head, rest) = self.buf.split_at(n);
        self.buf = rest;
        Ok(head)
    }

    fn array<const N: usize>(&mut self, what: &'static str) -> Result<[u8; N]> {
        let mut a = [0; N];
        a.copy_from_slice(self.take(N, what)?);
        Ok(a)
    }

    fn i32(&mut self, what: &'static str) -> Result<i32> {
        Ok(i32::from_le_bytes(self.array(what)?))
    }

    /// A length or count: non-negative, within the limit and within what is left.
    fn len(&mut self, what: &'static str, min_item: usize) -> Result<usize> {
        let n = self.i32(what)?;
        if n < 0 {
            return Err(WireError::Negative { what, value: n.into() });
        }
        let n = n as usize;
        if n > self.limits.max_len {
            return Err(WireError::TooLong { what, len: n as u64, limit: self.limits.max_len as u64 });
        }
        if n.saturating_mul(min_item) > self.buf.len() {
            return Err(WireError::Truncated { what, need: n * min_item - self.buf.len() });
        }
        Ok(n)
    }

    fn list(&mut self, common: i32, depth: usize) -> Result<Vec<Value>> {
        if depth > self.limits.max_depth {
            return Err(WireError::TooDeep { limit: self.limits.max_depth });
        }
        let min_item = if common == 0 { 4 } else { payload_min(common) };
        let n = self.len("list length", min_item)?;
        self.charge(heap_bytes(n.saturating_mul(VALUE_BYTES)))?;
        let mut items = Vec::with_capacity(n);
        for _ in 0..n {
            let t = if common == 0 { self.i32("item tag")? } else { common };
            items.push(self.value(t, depth)?);
        }
        Ok(items)
    }

    /// Walks over one item as [`Reader::value`] would read it, keeping nothing.
    fn skip(&mut self, t: i32, depth: usize) -> Result<()> {
        match t {
            tag::STRING | tag::BLOB => {
                let n = self.len("string length", 1)?;
                self.take(n, "string")?;
            }
            t if t & tag::LIST != 0 && t & tag::DICT == 0 => {
                if depth + 1 > self.limits.max_depth {
                    return Err(WireError::TooDeep { limit: self.limits.max_depth });
                }
                let common = t & tag::UNIT_MASK;
                let n = self.len("list length", if common == 0 { 4 } else { payload_min(common) })?;
                for _ in 0..n {
                    let t = if common == 0 { self.i32("item tag")? } else { common };
                    self.skip(t, depth + 1)?;
                }
            }
            t => {
                self.value(t, depth)?;
            }
        }
        Ok(())
    }

    fn value(&mut self, t: i32, depth: usize) -> Result<Value> {
        Ok(match t {
            tag::INT8 => Value::Int8(i8::from_le_bytes(self.array("int8")?)),
            tag::INT16 => Value::Int16(i16::from_le_bytes(self.array("int16")?)),
            tag::INT32 => Value::Int32(self.i32("int32")?),
            tag::INT64 => Value::Int64(i64::from_le_bytes(self.array("int64")?)),
            tag::FLOAT32 => Value::Float32(f32::from_le_bytes(self.array("float32")?)),
            tag::FLOAT64 => Value::Float64(f64::from_le_bytes(self.array("float64")?)),
            tag::VOCAB32 => Value::Vocab(u32::from_le_bytes(self.array("vocab")?)),
            tag::STRING => {
                let n = self.len("string length", 1)?;
                let bytes = self.take(n, "string")?;
                self.charge(heap_bytes(n))?;
                Value::String(std::str::from_utf8(bytes).map_err(|_| WireError::NotUtf8 { what: "string" })?.to_string())
            }
            tag::BLOB => {
                let n = self.len("blob length", 1)?;
                let bytes = self.take(n, "blob")?;
                self.charge(heap_bytes(n))?;
                Value::Blob(bytes.to_vec())
            }
            t if t & tag::LIST != 0 && t & tag::DICT == 0 => Value::List(self.list(t & tag::UNIT_MASK, depth + 1)?),
            t => return Err(WireError::UnknownTag { what: "item", tag: t }),
        })
    }
}

/// The fewest payload bytes an item of simple tag `t` takes.
fn payload_min(t: i32) -> usize {
    match t {
        tag::INT8 => 1,
        tag::INT16 => 2,
        tag::INT64 | tag::FLOAT64 => 8,
        _ => 4,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Decodes `b`'s bytes both ways, in full and skimmed, and checks they agree.
    fn round_trip(b: &Bottle) {
        let limits = Limits::default();
        let mut bytes = b.to_bytes();
        assert_eq!(&Bottle::decode(&bytes, &limits).unwrap(), b);
        let len = bytes.len();
        bytes.extend_from_slice(b"next");
        let (items, used) = skim(&bytes, &limits).unwrap();
        assert_eq!(used, len);
        let values: Vec<Value> = items.iter().map(|i| i.value(&limits).unwrap()).collect();
        assert_eq!(&values, &b.0);
    }

    #[test]
    fn mixed_and_specialised_lists_have_yarps_layout() {
        let b = Bottle(vec![Value::Int32(1), Value::Int32(2), Value::Int32(3)]);
        assert_eq!(b.to_bytes(), [0x01, 0x01, 0, 0, 3, 0, 0, 0, 1, 0, 0, 0, 2, 0, 0, 0, 3, 0, 0, 0]);
        let v = Bottle(vec![Value::Float64(1.5)]);
        assert_eq!(&v.to_bytes()[..4], &[0x0a, 0x01, 0, 0], "a yarp::sig::Vector");
        let s = Bottle(vec![Value::Int32(7), Value::String("hi".into())]);
        assert_eq!(s.to_bytes(), [0, 1, 0, 0, 2, 0, 0, 0, 1, 0, 0, 0, 7, 0, 0, 0, 4, 0, 0, 0, 2, 0, 0, 0, b'h', b'i']);
        round_trip(&b);
        round_trip(&v);
        round_trip(&s);
    }

    #[test]
    fn every_type_and_nesting_round_trips() {
        let b = Bottle(vec![
            Value::Int8(-3),
            Value::Int16(300),
            Value::Int32(-7),
            Value::Int64(1 << 40),
            Value::Float32(0.25),
            Value::Float64(-1e-300),
            Value::Vocab(vocab("add")),
            Value::String("with spaces, \"quotes\" and ünïcödé".into()),
            Value::Blob(vec![0, 1, 2, 255]),
            Value::List(vec![Value::List(vec![]), Value::List(vec![Value::Float64(1.0), Value::Float64(2.0)])]),
        ]);
        round_trip(&b);
        assert_eq!(vocab_str(vocab("add")), "add");
    }

    #[test]
    fn hostile_lengths_are_refused_before_allocating() {
        let limits = Limits { max_len: 1000, max_depth: 4 };
        // a list that claims 2^31-1 items
        let bytes = [0, 1, 0, 0, 0xff, 0xff, 0xff, 0x7f];
        assert!(matches!(Bottle::decode(&bytes, &limits), Err(WireError::TooLong { .. })));
        // a list that claims more items than bytes remain
        let bytes = [1, 1, 0, 0, 100, 0, 0, 0, 1, 0, 0, 0];
        assert!(matches!(Bottle::decode(&bytes, &limits), Err(WireError::Truncated { .. })));
        // a negative string length
        let bytes = [0, 1, 0, 0, 1, 0, 0, 0, 4, 0, 0, 0, 0xff, 0xff, 0xff, 0xff];
        assert!(matches!(Bottle::decode(&bytes, &limits), Err(WireError::Negative { .. })));
        // nesting deeper than the cap
        let mut deep = Value::List(vec![]);
        for _ in 0..10 {
            deep = Value::List(vec![deep]);
        }
        let bytes = Bottle(vec![deep.clone()]).to_bytes();
        assert!(matches!(Bottle::decode(&bytes, &limits), Err(WireError::TooDeep { .. })));
        // invalid UTF-8 in a string
        let bytes = [0, 1, 0, 0, 1, 0, 0, 0, 4, 0, 0, 0, 2, 0, 0, 0, 0xc3, 0x28];
        assert!(matches!(Bottle::decode(&bytes, &limits), Err(WireError::NotUtf8 { .. })));
        // unknown tags and a truncated header
        assert!(matches!(Bottle::decode(&[0, 1, 0, 0, 1, 0, 0, 0, 99, 0, 0, 0], &limits), Err(WireError::UnknownTag { .. })));
        assert!(matches!(Bottle::decode(&[0, 1], &limits), Err(WireError::Truncated { .. })));
        assert!(matches!(skim(&bytes[..6], &limits), Err(WireError::Truncated { .. })));
        assert!(matches!(skim(&Bottle(vec![Value::List(vec![deep])]).to_bytes(), &limits), Err(WireError::TooDeep { .. })));
    }

    #[test]
    fn a_bottle_built_in_pieces_is_a_bottle() {
        let items = [Value::Int32(4), Value::String("big".into()), Value::Float64(0.5)];
        let mut out = BytesMut::new();
        encode_mixed_head(items.len(), &mut out);
        for v in &items {
            encode_item(v, &mut out);
        }
        assert_eq!(Bottle::decode(&out, &Limits::default()).unwrap().0, items);
    }
}
