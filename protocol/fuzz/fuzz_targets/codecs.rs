#![no_main]
//! Connection codecs fed arbitrary bytes in arbitrary chunks: no panic, and no
//! buffer grows past the message cap.
use bytes::BytesMut;
use libfuzzer_sys::fuzz_target;
use mimic_protocol::codec::{BackCodec, HelloCodec, MessageCodec};
use tokio_util::codec::Decoder;

fn feed<D: Decoder>(mut d: D, data: &[u8], chunk: usize) {
    let mut buf = BytesMut::new();
    for piece in data.chunks(chunk.max(1)) {
        buf.extend_from_slice(piece);
        loop {
            match d.decode(&mut buf) {
                Ok(Some(_)) => continue,
                Ok(None) => break,
                Err(_) => return,
            }
        }
        assert!(buf.capacity() <= (1 << 20) + data.len() + 4096);
    }
}

fuzz_target!(|data: &[u8]| {
    let Some((&chunk, rest)) = data.split_first() else { return };
    feed(HelloCodec, rest, chunk as usize);
    feed(MessageCodec { max_len: 1 << 20 }, rest, chunk as usize);
    feed(BackCodec { expect_reply: chunk & 1 == 1, limits: mimic_protocol::bottle::Limits { max_len: 1 << 20, max_depth: 32 } }, rest, chunk as usize);
});
