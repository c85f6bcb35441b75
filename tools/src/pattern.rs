//! The test pattern the fake camera paints: every byte a function of the frame's
//! sequence number and the byte's place, so that a subscriber can check a frame
//! arrived intact without a copy of it.

/// The byte at `index` of frame `sequence`.
pub fn byte(sequence: u64, index: usize) -> u8 {
    (index as u64).wrapping_mul(31).wrapping_add(sequence.wrapping_mul(7)) as u8
}

pub fn paint(sequence: u64, pixels: &mut [u8]) {
    for (i, b) in pixels.iter_mut().enumerate() {
        *b = byte(sequence, i);
    }
}

/// The first index whose byte is not the pattern's, if any.
pub fn first_wrong(sequence: u64, pixels: &[u8]) -> Option<usize> {
    pixels.iter().enumerate().position(|(i, &b)| b != byte(sequence, i))
}
