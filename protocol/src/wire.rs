//! The smallest pieces of the YARP wire: "YARP numbers" (`'Y' 'A' int32 'R' 'P'`)
//! and the carrier each 8-byte connection header names.

/// `'Y' 'A' <n> 'R' 'P'`: how YARP frames a lone integer (headers, indices, acks).
pub const fn yarp_number(n: i32) -> [u8; 8] {
    let b = n.to_le_bytes();
    [b'Y', b'A', b[0], b[1], b[2], b[3], b'R', b'P']
}

pub fn parse_yarp_number(b: &[u8]) -> Option<i32> {
    if b.len() == 8 && b[0] == b'Y' && b[1] == b'A' && b[6] == b'R' && b[7] == b'P' {
        Some(i32::from_le_bytes([b[2], b[3], b[4], b[5]]))
    } else {
        None
    }
}

/// The acknowledgement a `tcp` receiver sends after every message.
pub const ACK: [u8; 8] = yarp_number(0);
/// What precedes every message's index.
pub const INDEX_MARK: [u8; 8] = yarp_number(10);

/// Carrier headers are YARP numbers `7777 + specifier`.
const MAGIC: i32 = 7777;
const TCP_SPECIFIER: i32 = 3;
const ACK_FLAG: i32 = 128;

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Carrier {
    /// Binary, every message acknowledged.
    Tcp,
    /// Binary, no acknowledgements.
    FastTcp,
    /// Lines of text (`CONNECT name`), as a person types them.
    Text,
    /// Lines of text with acknowledgements (`CONNACK name`): what YARP's tools use for admin.
    TextAck,
    /// The name server's own text protocol (`NAME_SER`).
    NameSer,
}

impl Carrier {
    pub fn from_header(h: &[u8]) -> Option<Self> {
        match h {
            b"CONNECT " => return Some(Carrier::Text),
            b"CONNACK " => return Some(Carrier::TextAck),
            b"NAME_SER" => return Some(Carrier::NameSer),
            _ => {}
        }
        let spec = parse_yarp_number(h)?.checked_sub(MAGIC)?;
        if spec < 0 || spec % 16 != TCP_SPECIFIER {
            return None;
        }
        Some(if spec & ACK_FLAG != 0 { Carrier::Tcp } else { Carrier::FastTcp })
    }

    pub fn header(self) -> [u8; 8] {
        match self {
            Carrier::Tcp => yarp_number(MAGIC + TCP_SPECIFIER + ACK_FLAG),
            Carrier::FastTcp => yarp_number(MAGIC + TCP_SPECIFIER),
            Carrier::Text => *b"CONNECT ",
            Carrier::TextAck => *b"CONNACK ",
            Carrier::NameSer => *b"NAME_SER",
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            Carrier::Tcp => "tcp",
            Carrier::FastTcp => "fast_tcp",
            Carrier::Text => "text",
            Carrier::TextAck => "text_ack",
            Carrier::NameSer => "name_ser",
        }
    }

    pub fn from_name(name: &str) -> Option<Self> {
        [Carrier::Tcp, Carrier::FastTcp, Carrier::Text, Carrier::TextAck].into_iter().find(|c| c.name() == name)
    }

    pub fn is_text(self) -> bool {
        matches!(self, Carrier::Text | Carrier::TextAck | Carrier::NameSer)
    }

    pub fn acknowledges(self) -> bool {
        matches!(self, Carrier::Tcp | Carrier::TextAck)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn headers_are_yarps() {
        assert_eq!(Carrier::Tcp.header(), [0x59, 0x41, 0xE4, 0x1E, 0, 0, 0x52, 0x50]);
        assert_eq!(Carrier::FastTcp.header(), [0x59, 0x41, 0x64, 0x1E, 0, 0, 0x52, 0x50]);
        for c in [Carrier::Tcp, Carrier::FastTcp, Carrier::Text, Carrier::TextAck, Carrier::NameSer] {
            assert_eq!(Carrier::from_header(&c.header()), Some(c));
        }
        assert_eq!(Carrier::from_header(b"GET / HT"), None);
        assert_eq!(Carrier::from_header(&yarp_number(5)), None);
        // numbers near the ends of i32 are no carrier, and no overflow
        for n in [i32::MIN, i32::MIN + 1, i32::MIN + 7776, i32::MAX, -1] {
            assert_eq!(Carrier::from_header(&yarp_number(n)), None, "{n}");
        }
        assert_eq!(ACK, [0x59, 0x41, 0, 0, 0, 0, 0x52, 0x50]);
    }
}
