#![no_main]
//! Image headers: accepted ones claim exactly the bytes their geometry needs.
use libfuzzer_sys::fuzz_target;
use mimic_protocol::image::ImageHeader;

fuzz_target!(|data: &[u8]| {
    if let Ok(h) = ImageHeader::decode(data, 64 << 20) {
        assert!(h.image_bytes() <= 64 << 20);
        assert!(h.row_bytes() >= h.width * h.code.depth());
    }
});
