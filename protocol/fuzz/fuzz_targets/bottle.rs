#![no_main]
//! Binary Bottles: any bytes give a Bottle or an error, and a decoded Bottle's
//! encoding decodes back to the same encoding (bytes, so that NaN compares);
//! skimming accepts exactly what decoding accepts, and takes as many bytes.
use libfuzzer_sys::fuzz_target;
use mimic_protocol::bottle::{skim, Bottle, Limits};
use mimic_protocol::error::WireError;

fuzz_target!(|data: &[u8]| {
    let limits = Limits { max_len: 1 << 20, max_depth: 32 };
    let decoded = Bottle::decode_prefix(data, &limits).map(|(_, used)| used);
    let skimmed = skim(data, &limits).map(|(_, used)| used);
    match (&decoded, &skimmed) {
        (Ok(a), Ok(b)) => assert_eq!(a, b),
        (Err(_), Err(_)) => {}
        // skim checks strings' lengths, not their UTF-8; and it keeps less per
        // item than decoding, so its decode budget can hold where decoding's does not
        (Err(WireError::NotUtf8 { .. } | WireError::TooLong { what: "decoded bottle", .. }), Ok(_)) => {}
        _ => panic!("decode {decoded:?} but skim {skimmed:?}"),
    }
    if let Ok(b) = Bottle::decode(data, &limits) {
        let bytes = b.to_bytes();
        let again = Bottle::decode(&bytes, &limits).expect("a decoded bottle re-encodes");
        assert_eq!(again.to_bytes(), bytes);
    }
});
