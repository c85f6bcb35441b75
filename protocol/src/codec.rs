//! tokio-util codecs for YARP connections, each testable on byte slices:
//! [`HelloCodec`] for a connection's first bytes (carrier header and sender
//! name), [`MessageCodec`] for messages on the binary carriers (index, port
//! command, envelope, payload; acks), and [`BackCodec`] for what a receiver
//! sends back to a writer (acks and raw replies).

use bytes::{Buf, BufMut, Bytes, BytesMut};
use tokio_util::codec::{Decoder, Encoder};

use crate::bottle::Limits;
use crate::error::WireError;
use crate::wire::{parse_yarp_number, yarp_number, Carrier, ACK, INDEX_MARK};

/// Longest sender name; YARP clamps to the same.
pub const MAX_NAME: usize = 1000;

/// Who opened a connection, and how it will speak.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Hello {
    pub carrier: Carrier,
    pub sender: String,
}

impl Hello {
    /// What the opening side sends.
    pub fn encode(&self, out: &mut BytesMut) {
        out.put_slice(&self.carrier.header());
        if self.carrier.is_text() {
            out.put_slice(self.sender.as_bytes());
            out.put_slice(b"\r\n");
        } else {
            out.put_i32_le(self.sender.len() as i32 + 1);
            out.put_slice(self.sender.as_bytes());
            out.put_u8(0);
        }
    }
}

/// Decodes the first bytes of an incoming connection.
#[derive(Clone, Copy, Debug, Default)]
pub struct HelloCodec;

impl Decoder for HelloCodec {
    type Item = Hello;
    type Error = WireError;

    fn decode(&mut self, src: &mut BytesMut) -> Result<Option<Hello>, WireError> {
        if src.len() < 8 {
            return Ok(None);
        }
        let carrier = Carrier::from_header(&src[..8])
            .ok_or_else(|| WireError::Malformed { what: "connection header", detail: format!("{:02x?} names no carrier this port speaks", &src[..8]) })?;
        let sender = match carrier {
            Carrier::NameSer => return Err(WireError::Malformed { what: "connection header", detail: "name server protocol sent to a port".into() }),
            Carrier::Text | Carrier::TextAck => {
                // a name, a '\r' and the '\n': looked for no further, whatever came in one read
                let window = &src[8..src.len().min(8 + MAX_NAME + 2)];
                let Some(end) = window.iter().position(|&b| b == b'\n') else {
                    if window.len() == MAX_NAME + 2 {
                        return Err(WireError::TooLong { what: "sender name", len: src.len() as u64 - 8, limit: MAX_NAME as u64 });
                    }
                    return Ok(None);
                };
                let line = src.split_to(8 + end + 1);
                let name = text(&line[8..8 + end], "sender name")?.trim_end_matches('\r');
                if name.len() > MAX_NAME {
                    return Err(WireError::TooLong { what: "sender name", len: name.len() as u64, limit: MAX_NAME as u64 });
                }
                name.to_string()
            }
            Carrier::Tcp | Carrier::FastTcp => {
                if src.len() < 12 {
                    return Ok(None);
                }
                let len = i32::from_le_bytes([src[8], src[9], src[10], src[11]]);
                if len < 1 || len as usize > MAX_NAME {
                    return Err(WireError::Malformed { what: "sender name", detail: format!("length {len}") });
                }
                let len = len as usize;
                if src.len() < 12 + len {
                    return Ok(None);
                }
                let block = src.split_to(12 + len);
                let name = &block[12..];
                let name = &name[..name.iter().position(|&b| b == 0).unwrap_or(name.len())];
                text(name, "sender name")?.to_string()
            }
        };
        Ok(Some(Hello { carrier, sender }))
    }
}

fn text<'a>(b: &'a [u8], what: &'static str) -> Result<&'a str, WireError> {
    std::str::from_utf8(b).map_err(|_| WireError::NotUtf8 { what })
}

/// What a message asks of the receiving port (its port command).
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Command {
    /// Data for the port's owner; `reply` when the writer waits for an answer.
    Data { reply: bool, envelope: Option<String> },
    /// An administrative message (`yarp connect`, `yarp ping`, ...).
    Admin,
    /// The writer is closing the connection.
    Quit,
    /// Any other command letter or word, kept as sent.
    Other(String),
}

impl Command {
    /// Reads the command from its letter and, when the letter is 0, its string.
    pub fn parse(text: &str) -> Command {
        let mut chars = text.chars();
        match chars.next() {
            Some(c @ ('D' | 'd')) => {
                // "d <envelope>": whatever follows the letter and one separator
                let envelope = chars.as_str().get(1..).filter(|e| !e.is_empty()).map(str::to_string);
                Command::Data { reply: c == 'd', envelope }
            }
            Some('a') => Command::Admin,
            Some('q') => Command::Quit,
            _ => Command::Other(text.to_string()),
        }
    }

    /// The letter and string of the binary port command.
    fn wire(&self) -> (u8, Option<String>) {
        match self {
            Command::Data { reply, envelope: None } => (if *reply { b'd' } else { b'D' }, None),
            Command::Data { reply, envelope: Some(e) } => (0, Some(format!("{} {e}", if *reply { 'd' } else { 'D' }))),
            Command::Admin => (b'a', None),
            Command::Quit => (0, Some("q".into())),
            Command::Other(s) => (0, Some(s.clone())),
        }
    }
}

/// One message on a binary carrier.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Message {
    pub command: Command,
    pub payload: Bytes,
}

/// Messages on `tcp` / `fast_tcp`, both directions, with a cap on their length that is
/// checked before anything is allocated for them.
#[derive(Clone, Copy, Debug)]
pub struct MessageCodec {
    pub max_len: usize,
}

impl Default for MessageCodec {
    fn default() -> Self {
        MessageCodec { max_len: Limits::default().max_len }
    }
}

impl Decoder for MessageCodec {
    type Item = Message;
    type Error = WireError;

    fn decode(&mut self, src: &mut BytesMut) -> Result<Option<Message>, WireError> {
        // A wrong mark is refused as soon as its bytes are in, not when 18 are.
        let mark = src.len().min(8);
        if src[..mark] != INDEX_MARK[..mark] {
            return Err(WireError::Malformed { what: "message", detail: format!("index mark {:02x?}", &src[..mark]) });
        }
        if src.len() < 18 {
            return Ok(None);
        }
        let blocks = src[8] as usize + src[9] as usize;
        let index_end = 18 + 4 * blocks;
        if src.len() < index_end {
            return Ok(None);
        }
        let mut total: u64 = 0;
        for i in 0..blocks {
            let at = 18 + 4 * i;
            let n = i32::from_le_bytes([src[at], src[at + 1], src[at + 2], src[at + 3]]);
            if n < 0 {
                return Err(WireError::Negative { what: "block length", value: n.into() });
            }
            total += n as u64;
        }
        if total > self.max_len as u64 {
            return Err(WireError::TooLong { what: "message", len: total, limit: self.max_len as u64 });
        }
        let total = total as usize;
        if src.len() < index_end + total {
            reserve_as_it_arrives(src, index_end + total - src.len());
            return Ok(None);
        }
        src.advance(index_end);
        let mut body = src.split_to(total).freeze();
        if body.len() < 8 || body[4] != b'~' {
            return Err(WireError::Malformed { what: "port command", detail: format!("{:02x?}", &body[..body.len().min(8)]) });
        }
        let len = i32::from_le_bytes([body[0], body[1], body[2], body[3]]);
        let letter = body[5];
        body.advance(8);
        let command = if letter == 0 {
            if len < 1 || len as usize > body.len() {
                return Err(WireError::Malformed { what: "port command", detail: format!("string of {len} bytes") });
            }
            let s = body.split_to(len as usize);
            let s = &s[..s.iter().position(|&b| b == 0).unwrap_or(s.len())];
            Command::parse(text(s, "port command")?)
        } else {
            Command::parse(&(letter as char).to_string())
        };
        Ok(Some(Message { command, payload: body }))
    }
}

impl Encoder<Message> for MessageCodec {
    type Error = WireError;

    fn encode(&mut self, m: Message, dst: &mut BytesMut) -> Result<(), WireError> {
        dst.reserve(m.payload.len());
        encode_head(&m, dst);
        dst.put_slice(&m.payload);
        Ok(())
    }
}

/// Everything of a message that precedes its payload: a writer sends this and
/// then the payload as it is, without copying the payload in behind it.
pub fn encode_head(m: &Message, dst: &mut BytesMut) {
    let (letter, string) = m.command.wire();
    let head_len = 8 + string.as_ref().map_or(0, |s| s.len() + 1);
    let blocks: u8 = if m.payload.is_empty() { 1 } else { 2 };
    dst.reserve(18 + 4 * (blocks as usize + 1) + head_len);
    dst.put_slice(&INDEX_MARK);
    dst.put_u8(blocks);
    dst.put_u8(1);
    dst.put_slice(&[0xff; 8]);
    dst.put_i32_le(head_len as i32);
    if !m.payload.is_empty() {
        dst.put_i32_le(m.payload.len() as i32);
    }
    dst.put_i32_le(0);
    dst.put_i32_le(string.as_ref().map_or(0, |s| s.len() as i32 + 1));
    dst.put_slice(&[b'~', letter, 0, 1]);
    if let Some(s) = string {
        dst.put_slice(s.as_bytes());
        dst.put_u8(0);
    }
}

/// What a receiver sends back on a binary connection.
#[derive(Clone, Debug, PartialEq)]
pub enum Back {
    Ack,
    /// A reply's bytes, checked to hold exactly one whole Bottle.
    Reply(Bytes),
}

/// Decodes acks and raw reply Bottles; which comes next is set in `expect_reply`.
#[derive(Clone, Copy, Debug, Default)]
pub struct BackCodec {
    pub expect_reply: bool,
    pub limits: Limits,
}

impl Decoder for BackCodec {
    type Item = Back;
    type Error = WireError;

    fn decode(&mut self, src: &mut BytesMut) -> Result<Option<Back>, WireError> {
        // A server that acknowledges without replying (one closing its port does)
        // sends an ack where the reply should be: it is not a Bottle.
        let ack_next = src.len() >= 8 && parse_yarp_number(&src[..8]).is_some();
        if self.expect_reply && !ack_next {
            return match crate::bottle::skim(src, &self.limits) {
                Ok((_, used)) => {
                    self.expect_reply = false;
                    Ok(Some(Back::Reply(src.split_to(used).freeze())))
                }
                Err(WireError::Truncated { need, .. }) if src.len() <= self.limits.max_len => {
                    // Never reserve past the cap: a hostile length passes skim's
                    // check item by item, not in total.
                    reserve_as_it_arrives(src, need.min(self.limits.max_len.saturating_sub(src.len())));
                    Ok(None)
                }
                Err(e) => Err(e),
            };
        }
        if src.len() < 8 {
            return Ok(None);
        }
        let n = parse_yarp_number(&src[..8]).ok_or_else(|| WireError::Malformed { what: "acknowledgement", detail: format!("{:02x?}", &src[..8]) })?;
        if n < 0 || n as usize > MAX_NAME {
            return Err(WireError::Malformed { what: "acknowledgement", detail: format!("length {n}") });
        }
        if src.len() < 8 + n as usize {
            return Ok(None);
        }
        src.advance(8 + n as usize);
        self.expect_reply = false;
        Ok(Some(Back::Ack))
    }
}

/// Bytes reserved ahead of what has arrived, at least.
pub const RESERVE_STEP: usize = 64 << 10;

/// Makes room for the `need` bytes a length announced, but never more than has
/// already arrived (plus [`RESERVE_STEP`]): a peer that claims 64 MiB and sends
/// nothing more holds 64 KiB, and a real large message still grows in a few
/// doublings, not byte by byte.
fn reserve_as_it_arrives(src: &mut BytesMut, need: usize) {
    src.reserve(need.min(src.len().max(RESERVE_STEP)));
}

/// The ack a `tcp` receiver sends after each message.
pub fn put_ack(dst: &mut BytesMut) {
    dst.put_slice(&ACK);
}

/// The receiver's answer to a binary hello: its own port number.
pub fn hello_reply(port: u16) -> [u8; 8] {
    yarp_number(i32::from(port))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::bottle::{Bottle, Value};

    #[test]
    fn hello_round_trips_for_every_carrier() {
        for carrier in [Carrier::Tcp, Carrier::FastTcp, Carrier::Text, Carrier::TextAck] {
            let hello = Hello { carrier, sender: "/a".into() };
            let mut buf = BytesMut::new();
            hello.encode(&mut buf);
            buf.put_slice(b"rest");
            // byte by byte: never a premature answer
            let mut partial = BytesMut::new();
            let mut got = None;
            for b in buf.iter() {
                partial.put_u8(*b);
                if let Some(h) = HelloCodec.decode(&mut partial).unwrap() {
                    got = Some(h);
                    break;
                }
            }
            assert_eq!(got, Some(hello));
        }
        let mut tcp = BytesMut::from(&[0x59, 0x41, 0xE4, 0x1E, 0, 0, 0x52, 0x50, 3, 0, 0, 0, b'/', b'a', 0][..]);
        assert_eq!(HelloCodec.decode(&mut tcp).unwrap().unwrap().sender, "/a");
        assert!(tcp.is_empty());
    }

    #[test]
    fn bad_hellos_are_errors() {
        let mut junk = BytesMut::from(&b"GET / HTTP/1.1\r\n"[..]);
        assert!(HelloCodec.decode(&mut junk).is_err());
        let mut long = BytesMut::from(&Carrier::Tcp.header()[..]);
        long.put_i32_le(1 << 30);
        assert!(HelloCodec.decode(&mut long).is_err());
        let mut line = BytesMut::from(&b"CONNECT "[..]);
        line.put_slice(&vec![b'x'; 2000]);
        assert!(HelloCodec.decode(&mut line).is_err());
        // a name too long, its end in the same read; and one just short enough
        for (n, end, ok) in
            [(5000, &b"\r\n"[..], false), (MAX_NAME + 1, b"\n", false), (MAX_NAME + 1, b"\r\n", false), (MAX_NAME, b"\r\n", true), (MAX_NAME, b"\n", true)]
        {
            let mut line = BytesMut::from(&b"CONNECT "[..]);
            line.put_slice(&vec![b'x'; n]);
            line.put_slice(end);
            let got = HelloCodec.decode(&mut line);
            assert_eq!(got.as_ref().is_ok_and(|h| h.as_ref().is_some_and(|h| h.sender.len() == n)), ok, "{n} bytes and {end:?}: {got:?}");
        }
    }

    #[test]
    fn yarp_write_hello_bytes_decode_as_yarp_sends_them() {
        // `yarp write /w` sending "hello" to a port over tcp
        let wire: Vec<u8> = [
            &INDEX_MARK[..],
            &[2, 1, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff],
            &[8, 0, 0, 0, 0x11, 0, 0, 0, 0, 0, 0, 0],
            &[0, 0, 0, 0, 0x7e, 0x44, 0, 1],
            &[4, 1, 0, 0, 1, 0, 0, 0, 5, 0, 0, 0, b'h', b'e', b'l', b'l', b'o'],
        ]
        .concat();
        let mut buf = BytesMut::from(&wire[..]);
        let m = MessageCodec::default().decode(&mut buf).unwrap().unwrap();
        assert_eq!(m.command, Command::Data { reply: false, envelope: None });
        let b = Bottle::decode(&m.payload, &Limits::default()).unwrap();
        assert_eq!(b.0, vec![Value::String("hello".into())]);
    }

    #[test]
    fn messages_round_trip_with_envelopes() {
        for command in [
            Command::Data { reply: false, envelope: None },
            Command::Data { reply: true, envelope: None },
            Command::Data { reply: false, envelope: Some("5 1634567890.5".into()) },
            Command::Admin,
            Command::Quit,
        ] {
            let m = Message { command, payload: Bytes::from_static(b"\x00\x01\x00\x00\x00\x00\x00\x00") };
            let mut buf = BytesMut::new();
            MessageCodec::default().encode(m.clone(), &mut buf).unwrap();
            let len = buf.len();
            for cut in 0..len {
                let mut part = BytesMut::from(&buf[..cut]);
                assert_eq!(MessageCodec::default().decode(&mut part).unwrap(), None);
            }
            assert_eq!(MessageCodec::default().decode(&mut buf).unwrap(), Some(m));
        }
        // the envelope form is YARP's: "D <stamp>" behind a letter-0 command
        let mut buf = BytesMut::new();
        let m = Message { command: Command::Data { reply: false, envelope: Some("5 1634567890.5".into()) }, payload: Bytes::new() };
        MessageCodec::default().encode(m, &mut buf).unwrap();
        assert_eq!(&buf[18 + 8..18 + 8 + 8], &[0x11, 0, 0, 0, 0x7e, 0, 0, 1]);
    }

    #[test]
    fn absurd_lengths_are_refused_before_allocating() {
        let mut codec = MessageCodec { max_len: 1 << 20 };
        let mut buf = BytesMut::new();
        buf.put_slice(&INDEX_MARK);
        buf.put_slice(&[2, 1, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff]);
        buf.put_i32_le(8);
        buf.put_i32_le(i32::MAX);
        buf.put_i32_le(0);
        assert!(matches!(codec.decode(&mut buf), Err(WireError::TooLong { .. })));
        assert!(buf.capacity() < 1 << 20);
        let mut neg = BytesMut::new();
        neg.put_slice(&INDEX_MARK);
        neg.put_slice(&[1, 1, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff]);
        neg.put_i32_le(-5);
        neg.put_i32_le(0);
        assert!(matches!(codec.decode(&mut neg), Err(WireError::Negative { .. })));
        let mut wrong = BytesMut::from(&b"YA\x0b\x00\x00\x00RP0123456789"[..]);
        assert!(codec.decode(&mut wrong).is_err());
    }

    #[test]
    fn a_claimed_length_is_reserved_only_as_bytes_arrive() {
        let mut codec = MessageCodec::default();
        let mut buf = BytesMut::new();
        buf.put_slice(&INDEX_MARK);
        buf.put_slice(&[2, 1, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff]);
        buf.put_i32_le(8);
        buf.put_i32_le(60 << 20);
        buf.put_i32_le(0);
        assert_eq!(codec.decode(&mut buf).unwrap(), None);
        assert!(buf.capacity() <= 2 * RESERVE_STEP, "60 MiB claimed, {} reserved", buf.capacity());
        // a megabyte later, room for about twice that, not for 60 MiB
        buf.put_slice(&vec![0u8; 1 << 20]);
        assert_eq!(codec.decode(&mut buf).unwrap(), None);
        assert!(buf.capacity() <= 3 << 20, "{} reserved after 1 MiB", buf.capacity());
    }

    #[test]
    fn non_ascii_port_commands_are_data_or_errors_never_panics() {
        for text in ["dé", "Dé", "d", "D ", "dé 1 2", "é", "d\u{0}x"] {
            let _ = Command::parse(text);
        }
        assert_eq!(Command::parse("dé"), Command::Data { reply: true, envelope: None });
        assert_eq!(Command::parse("D 5 1.5"), Command::Data { reply: false, envelope: Some("5 1.5".into()) });
        assert_eq!(Command::parse("d ü"), Command::Data { reply: true, envelope: Some("ü".into()) });
        // the same through a binary message whose command string is "dé"
        let mut buf = BytesMut::new();
        let cmd = "dé".as_bytes();
        buf.put_slice(&INDEX_MARK);
        buf.put_slice(&[1, 1, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff]);
        buf.put_i32_le(8 + cmd.len() as i32 + 1);
        buf.put_i32_le(0);
        buf.put_i32_le(cmd.len() as i32 + 1);
        buf.put_slice(&[b'~', 0, 0, 1]);
        buf.put_slice(cmd);
        buf.put_u8(0);
        let m = MessageCodec::default().decode(&mut buf).unwrap().unwrap();
        assert_eq!(m.command, Command::Data { reply: true, envelope: None });
    }

    #[test]
    fn acks_and_replies_come_back_in_order() {
        let mut codec = BackCodec::default();
        let mut buf = BytesMut::new();
        let reply = Bottle(vec![Value::Int32(7)]);
        reply.encode(&mut buf);
        put_ack(&mut buf);
        codec.expect_reply = true;
        assert_eq!(codec.decode(&mut buf).unwrap(), Some(Back::Reply(reply.payload())));
        assert_eq!(codec.decode(&mut buf).unwrap(), Some(Back::Ack));
        assert!(buf.is_empty());
        // an ack where a reply was expected (a server closing its port) is an ack
        put_ack(&mut buf);
        codec.expect_reply = true;
        assert_eq!(codec.decode(&mut buf).unwrap(), Some(Back::Ack));
        assert!(!codec.expect_reply);
        // a large reply is reserved as it arrives: at most what came, or a step
        let big = Bottle(vec![Value::Blob(vec![7; 1_000_000])]);
        big.encode(&mut buf);
        let rest = buf.split_off(1000);
        codec.expect_reply = true;
        assert_eq!(codec.decode(&mut buf).unwrap(), None);
        assert!(buf.capacity() >= RESERVE_STEP && buf.capacity() <= 2 * RESERVE_STEP + 1000, "reserved {}", buf.capacity());
        buf.extend_from_slice(&rest);
        assert_eq!(codec.decode(&mut buf).unwrap(), Some(Back::Reply(big.payload())));
        // a list of float64s claiming the most items allowed reserves no more than the cap
        let mut codec = BackCodec { expect_reply: true, limits: Limits { max_len: 1 << 16, max_depth: 4 } };
        let mut hostile = BytesMut::from(&[0x0a, 0x01, 0, 0, 0, 0, 1, 0][..]);
        assert_eq!(codec.decode(&mut hostile).unwrap(), None);
        assert!(hostile.capacity() <= (1 << 16) + 64, "reserved {}", hostile.capacity());
    }
}
