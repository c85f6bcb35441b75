#![no_main]
//! Binary Bottles: any bytes give a Bottle or an error, and a decoded Bottle's
//! encoding decodes back to the same encoding (bytes, so that NaN compares).
use libfuzzer_sys::fuzz_target;
use mimic_protocol::bottle::{Bottle, Limits};

fuzz_target!(|data: &[u8]| {
    let limits = Limits { max_len: 1 << 20, max_depth: 32 };
    if let Ok(b) = Bottle::decode(data, &limits) {
        let bytes = b.to_bytes();
        let again = Bottle::decode(&bytes, &limits).expect("a decoded bottle re-encodes");
        assert_eq!(again.to_bytes(), bytes);
    }
});
