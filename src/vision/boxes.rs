//! Box tests on interleaved 3-byte pixels (rgb8, bgr8) in SIMD lanes: which of
//! 64 pixels (AVX-512BW) or 32 (AVX2) lie in some class's box, one bit a pixel.
//! Exact, not a pre-filter: a bit is set exactly when the colour tables give the
//! pixel a class, so the tracker looks a class up only where a bit is set. The
//! kind is chosen at run time; without AVX2 the tracker keeps its table scan.
//!
//! A byte `v` lies in `lo..=hi` exactly when `v - lo` (wrapping) is at most
//! `hi - lo`: one subtraction and one unsigned compare a byte. The three bytes
//! of a pixel are then joined on the bit masks: a pixel is in a box when the bits
//! of its three bytes are all set, and every third bit gathered: by `pext`
//! where it is fast, by shifts and masks on AMD's Zen 1 and 2, which run `pext`
//! in microcode (there it made the whole-frame search three times slower).

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Kind {
    Scalar,
    /// AVX2, the bits gathered by shifts and masks.
    Avx2,
    /// AVX2, the bits gathered by `pext`.
    Avx2Pext,
    Avx512,
}

impl Kind {
    pub const ALL: [Kind; 4] = [Kind::Scalar, Kind::Avx2, Kind::Avx2Pext, Kind::Avx512];

    /// The best this CPU runs.
    pub fn detect() -> Kind {
        #[cfg(target_arch = "x86_64")]
        {
            let fast = !pext_in_microcode();
            if Kind::Avx512.runs_here() && fast {
                return Kind::Avx512;
            }
            if Kind::Avx2.runs_here() {
                return if fast { Kind::Avx2Pext } else { Kind::Avx2 };
            }
        }
        Kind::Scalar
    }

    /// Whether this CPU can run `self` (fast or not).
    pub fn runs_here(self) -> bool {
        #[cfg(target_arch = "x86_64")]
        {
            let bmi2 = is_x86_feature_detected!("bmi2");
            match self {
                Kind::Scalar => true,
                Kind::Avx2 | Kind::Avx2Pext => is_x86_feature_detected!("avx2") && bmi2,
                Kind::Avx512 => is_x86_feature_detected!("avx512bw") && bmi2,
            }
        }
        #[cfg(not(target_arch = "x86_64"))]
        {
            self == Kind::Scalar
        }
    }

    /// Pixels one test covers (0: none, the table scan).
    pub fn block(self) -> usize {
        match self {
            Kind::Scalar => 0,
            Kind::Avx2 | Kind::Avx2Pext => 32,
            Kind::Avx512 => 64,
        }
    }
}

/// Whether this CPU runs `pext` in microcode.
#[cfg(target_arch = "x86_64")]
fn pext_in_microcode() -> bool {
    use std::arch::x86_64::__cpuid;
    let (vendor, id) = (__cpuid(0), __cpuid(1));
    let vendor: Vec<u8> = [vendor.ebx, vendor.edx, vendor.ecx].iter().flat_map(|r| r.to_le_bytes()).collect();
    microcoded_pext(&vendor, id.eax)
}

/// AMD's Zen 1 and 2 (family 17h, and Hygon's 18h) run `pext` in microcode, at
/// tens of cycles a word; later AMD parts and Intel's, in one. `signature` is
/// CPUID leaf 1's EAX.
#[cfg(any(test, target_arch = "x86_64"))]
fn microcoded_pext(vendor: &[u8], signature: u32) -> bool {
    let base = (signature >> 8) & 0xf;
    let family = if base == 0xf { base + ((signature >> 20) & 0xff) } else { base };
    matches!(vendor, b"AuthenticAMD" | b"HygonGenuine") && family < 0x19
}

/// One class's box, as byte patterns for each of the three phases a vector
/// load can start at (`phase` = the channel of its first byte).
#[derive(Clone, Debug)]
struct Pattern {
    lo: [[u8; 64]; 3],
    span: [[u8; 64]; 3],
}

#[derive(Clone, Debug)]
pub struct Boxes {
    kind: Kind,
    patterns: Vec<Pattern>,
}

impl Boxes {
    /// `boxes`: each class's lowest and highest byte, in the pixels' byte order.
    pub fn new(boxes: &[([u8; 3], [u8; 3])], kind: Kind) -> Boxes {
        let kind = if kind.runs_here() { kind } else { Kind::Scalar };
        let patterns = boxes
            .iter()
            .map(|(lo, hi)| {
                let phase = |v: [u8; 3]| std::array::from_fn(|p| std::array::from_fn(|b| v[(p + b) % 3]));
                Pattern { lo: phase(*lo), span: phase(std::array::from_fn(|c| hi[c].wrapping_sub(lo[c]))) }
            })
            .collect();
        Boxes { kind, patterns }
    }

    pub fn kind(&self) -> Kind {
        self.kind
    }

    /// Appends one word a block of `px` (3-byte pixels), bit `j` set when pixel
    /// `j` of the block is in some box; a last part block is tested from a copy,
    /// its missing pixels out.
    pub fn row(&self, px: &[u8], out: &mut Vec<u64>) {
        let block = 3 * self.kind.block();
        if block == 0 {
            return;
        }
        self.blocks(px, out);
        let tail = px.chunks_exact(block).remainder();
        if !tail.is_empty() {
            let mut copy = [0u8; 192];
            copy[..tail.len()].copy_from_slice(tail);
            self.blocks(&copy[..block], out);
            if let Some(last) = out.last_mut() {
                *last &= (1u64 << (tail.len() / 3)) - 1;
            }
        }
    }

    fn blocks(&self, px: &[u8], out: &mut Vec<u64>) {
        match self.kind {
            // SAFETY: `runs_here` checked the CPU when the kind was chosen, and
            // `chunks_exact` hands each test a whole block to load from.
            #[cfg(target_arch = "x86_64")]
            Kind::Avx512 => unsafe { x86::row64(px, &self.patterns, out) },
            #[cfg(target_arch = "x86_64")]
            Kind::Avx2 => unsafe { x86::row32::<false>(px, &self.patterns, out) },
            #[cfg(target_arch = "x86_64")]
            Kind::Avx2Pext => unsafe { x86::row32::<true>(px, &self.patterns, out) },
            _ => {}
        }
    }
}

/// Bits `from, from + 3, ...`, `count` of them.
const fn every_third(from: u32, count: u32) -> u64 {
    let mut m = 0u64;
    let mut i = 0;
    while i < count {
        m |= 1 << (from + 3 * i);
        i += 1;
    }
    m
}

/// Bits `from, from + 3, ...` of `x`, `count` of them (at most 21), packed
/// low: what `pext` takes with [`every_third`], in shifts and masks (the steps
/// that undo a 3-D Morton code's spread).
#[inline(always)]
fn third_bits(x: u64, from: u32, count: u32) -> u64 {
    let mut x = (x >> from) & 0x1249_2492_4924_9249;
    x = (x ^ (x >> 2)) & 0x10c3_0c30_c30c_30c3;
    x = (x ^ (x >> 4)) & 0x100f_00f0_0f00_f00f;
    x = (x ^ (x >> 8)) & 0x001f_0000_ff00_00ff;
    x = (x ^ (x >> 16)) & 0x001f_0000_0000_ffff;
    x = (x ^ (x >> 32)) & 0x001f_ffff;
    x & ((1 << count) - 1)
}

#[cfg(target_arch = "x86_64")]
mod x86 {
    use super::{every_third, third_bits, Pattern};
    use std::arch::x86_64::*;

    #[target_feature(enable = "avx512bw,bmi2")]
    pub unsafe fn row64(px: &[u8], patterns: &[Pattern], out: &mut Vec<u64>) {
        for b in px.chunks_exact(192) {
            out.push(unsafe { bits64(b, patterns) });
        }
    }

    /// # Safety
    /// The CPU must have AVX2 and BMI2.
    #[target_feature(enable = "avx2,bmi2")]
    pub unsafe fn row32<const PEXT: bool>(px: &[u8], patterns: &[Pattern], out: &mut Vec<u64>) {
        for b in px.chunks_exact(96) {
            out.push(unsafe { bits32::<PEXT>(b, patterns) });
        }
    }

    /// 64 pixels: three 64-byte loads starting at channels 0, 1 and 2.
    #[inline]
    #[target_feature(enable = "avx512bw,bmi2")]
    unsafe fn bits64(px: &[u8], patterns: &[Pattern]) -> u64 {
        let v: [__m512i; 3] = std::array::from_fn(|l| unsafe { _mm512_loadu_si512(px.as_ptr().add(64 * l).cast()) });
        let mut any = [0u64; 3];
        for p in patterns {
            let m: [u64; 3] = std::array::from_fn(|l| unsafe {
                let lo = _mm512_loadu_si512(p.lo[l].as_ptr().cast());
                let span = _mm512_loadu_si512(p.span[l].as_ptr().cast());
                _mm512_cmple_epu8_mask(_mm512_sub_epi8(v[l], lo), span)
            });
            // a pixel's bit where its first byte's is: that byte and the two after it
            any[0] |= m[0] & (m[0] >> 1 | m[1] << 63) & (m[0] >> 2 | m[1] << 62);
            any[1] |= m[1] & (m[1] >> 1 | m[2] << 63) & (m[1] >> 2 | m[2] << 62);
            any[2] |= m[2] & (m[2] >> 1) & (m[2] >> 2);
        }
        // pixels 0..22 start in the first load, 22..43 in the second, 43..64 in the third
        _pext_u64(any[0], every_third(0, 22)) | _pext_u64(any[1], every_third(2, 21)) << 22 | _pext_u64(any[2], every_third(1, 21)) << 43
    }

    /// 32 pixels: three 32-byte loads starting at channels 0, 2 and 1.
    #[inline]
    #[target_feature(enable = "avx2,bmi2")]
    unsafe fn bits32<const PEXT: bool>(px: &[u8], patterns: &[Pattern]) -> u64 {
        let v: [__m256i; 3] = std::array::from_fn(|l| unsafe { _mm256_loadu_si256(px.as_ptr().add(32 * l).cast()) });
        let mut any = [0u64; 2];
        // pixel 21's bytes are 63..66, across the words: its bit apart
        let mut across = 0u64;
        for p in patterns {
            let m: [u32; 3] = std::array::from_fn(|l| unsafe {
                let phase = (32 * l) % 3;
                let lo = _mm256_loadu_si256(p.lo[phase].as_ptr().cast());
                let span = _mm256_loadu_si256(p.span[phase].as_ptr().cast());
                let d = _mm256_sub_epi8(v[l], lo);
                _mm256_movemask_epi8(_mm256_cmpeq_epi8(_mm256_min_epu8(d, span), d)) as u32
            });
            // in words, not one u128: its shifts are `shld`, which Zen 1 runs slowly
            let (low, high) = (u64::from(m[0]) | u64::from(m[1]) << 32, u64::from(m[2]));
            any[0] |= low & (low >> 1) & (low >> 2);
            any[1] |= high & (high >> 1) & (high >> 2);
            across |= low >> 63 & high & high >> 1;
        }
        // pixels 0..21 start in the low word, 22..32 in the high one
        let (first, last) = if PEXT {
            (_pext_u64(any[0], every_third(0, 21)), _pext_u64(any[1], every_third(2, 10)))
        } else {
            (third_bits(any[0], 0, 21), third_bits(any[1], 2, 10))
        };
        first | (across & 1) << 21 | last << 22
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn reference(px: &[u8], boxes: &[([u8; 3], [u8; 3])]) -> u64 {
        px.chunks_exact(3)
            .enumerate()
            .filter(|(_, p)| boxes.iter().any(|(lo, hi)| (0..3).all(|c| lo[c] <= p[c] && p[c] <= hi[c])))
            .fold(0, |m, (j, _)| m | 1 << j)
    }

    proptest! {
        #[test]
        fn every_kind_that_runs_here_agrees_with_the_plain_test(
            seed in any::<u64>(),
            raw in prop::collection::vec((any::<[u8; 3]>(), any::<[u8; 3]>()), 1..5),
        ) {
            let boxes: Vec<([u8; 3], [u8; 3])> = raw.iter().map(|(a, b)| (std::array::from_fn(|c| a[c].min(b[c])), std::array::from_fn(|c| a[c].max(b[c])))).collect();
            // pixels drawn near the boxes' edges, where an off-by-one shows
            let mut s = seed | 1;
            let mut next = || { s ^= s << 13; s ^= s >> 7; s ^= s << 17; s };
            let px: Vec<u8> = (0..192).map(|b| {
                let (lo, hi) = boxes[(next() % boxes.len() as u64) as usize];
                let c = b % 3;
                match next() % 5 { 0 => lo[c], 1 => hi[c], 2 => lo[c].wrapping_sub(1), 3 => hi[c].wrapping_add(1), _ => next() as u8 }
            }).collect();
            for kind in Kind::ALL.into_iter().filter(|k| k.block() > 0 && k.runs_here()) {
                let b = Boxes::new(&boxes, kind);
                let n = 3 * kind.block();
                // whole blocks and a part one
                for len in [192, 3 * (seed % 64) as usize] {
                    let mut words = Vec::new();
                    b.row(&px[..len], &mut words);
                    prop_assert_eq!(words.len(), len.div_ceil(n));
                    for (k, w) in words.iter().enumerate() {
                        prop_assert_eq!(*w, reference(&px[k * n..((k + 1) * n).min(len)], &boxes), "{:?}", kind);
                    }
                }
            }
        }
    }

    proptest! {
        #[test]
        fn third_bits_gathers_every_third_bit(x in any::<u64>(), from in 0u32..3, count in 0u32..=21) {
            let want = (0..count).filter(|i| x >> (from + 3 * i) & 1 == 1).fold(0u64, |m, i| m | 1 << i);
            prop_assert_eq!(third_bits(x, from, count), want);
        }
    }

    #[test]
    fn pext_is_taken_as_slow_only_on_zen_1_and_2() {
        // CPUID signatures: EPYC 7001 (Zen 1), 7002 (Zen 2), 7003 (Zen 3), 9004 (Zen 4), Xeon Skylake-SP
        assert!(microcoded_pext(b"AuthenticAMD", 0x0080_0f12));
        assert!(microcoded_pext(b"AuthenticAMD", 0x0083_0f10));
        assert!(!microcoded_pext(b"AuthenticAMD", 0x00a0_0f11));
        assert!(!microcoded_pext(b"AuthenticAMD", 0x00a1_0f11));
        assert!(!microcoded_pext(b"GenuineIntel", 0x0005_0654));
    }

    #[test]
    fn a_box_of_every_colour_takes_every_pixel_and_an_empty_one_none() {
        let bits = |b: Boxes, px: &[u8]| {
            let mut w = Vec::new();
            b.row(px, &mut w);
            w[0]
        };
        for kind in Kind::ALL.into_iter().filter(|k| k.block() > 0 && k.runs_here()) {
            let n = kind.block();
            let all = if n == 64 { u64::MAX } else { (1 << n) - 1 };
            let px = vec![7u8; 3 * n];
            assert_eq!(bits(Boxes::new(&[([0; 3], [255; 3])], kind), &px), all, "{kind:?}");
            assert_eq!(bits(Boxes::new(&[([8; 3], [255; 3])], kind), &px), 0, "{kind:?}");
            // a part block: the pixels it lacks are out, though black is in the box
            assert_eq!(bits(Boxes::new(&[([0; 3], [255; 3])], kind), &px[..15]), 0b11111, "{kind:?}");
            // one pixel in, its neighbours each one byte out
            let mut px = vec![9u8; 3 * n];
            px[3 * 5..3 * 6].copy_from_slice(&[7, 7, 7]);
            assert_eq!(bits(Boxes::new(&[([7; 3], [8; 3])], kind), &px), 1 << 5, "{kind:?}");
        }
    }
}
