#![no_main]
//! Text Bottles: any line parses or fails without a panic, and so does the
//! printed form of whatever parsed. (Printing is not a perfect inverse for
//! pathological words, such as a vocab holding quotes or brackets: YARP's text
//! form cannot say those either.)
use libfuzzer_sys::fuzz_target;
use mimic_protocol::text::{from_text, to_text};

fuzz_target!(|data: &[u8]| {
    if let Ok(line) = std::str::from_utf8(data) {
        if let Ok(b) = from_text(line) {
            let _ = from_text(&to_text(&b));
        }
    }
});
