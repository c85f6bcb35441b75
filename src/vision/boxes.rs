//! Box tests on interleaved 3-byte pixels (rgb8, bgr8) in SIMD lanes: which of
//! 64 pixels (AVX-512BW) or 32 (AVX2) lie in some class's box, one bit a pixel.
//! Exact, not a pre-filter: a bit is set exactly when the colour tables give the
//! pixel a class, so the tracker looks a class up only where a bit is set. The
//! kind is chosen at run time; without AVX2 the tracker keeps its table scan.
//!
//! A byte `v` lies in `lo..=hi` exactly when `v - lo` (wrapping) is at most
//! `hi - lo`: one subtraction and one unsigned compare a byte.
//!
//! - AVX-512: each load is tested as it lies, on patterns phased to its first
//!   channel; the three bytes of a pixel are then joined on the bit masks, and
//!   every third bit gathered by `pext`.
//! - AVX-512 with VBMI: the 64 pixels are first taken apart into their
//!   channels by two-source byte permutes, so that a class is three compares
//!   whose masks are joined by `&`, in pixel order.
//! - AVX2: the 32 pixels are first taken apart into their channels by byte
//!   shuffles, so that the bits come out of one mask in pixel order. On AMD's
//!   Zen 1, which runs `pext` in microcode, a whole-frame search took 4.5x as
//!   long the first way.

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Kind {
    Scalar,
    Avx2,
    Avx512,
    /// AVX-512 with VBMI's byte permutes, which take the pixels apart first.
    Avx512Vbmi,
}

impl Kind {
    pub const ALL: [Kind; 4] = [Kind::Scalar, Kind::Avx2, Kind::Avx512, Kind::Avx512Vbmi];

    /// The best this CPU runs.
    pub fn detect() -> Kind {
        [Kind::Avx512Vbmi, Kind::Avx512, Kind::Avx2].into_iter().find(|k| k.runs_here()).unwrap_or(Kind::Scalar)
    }

    /// Whether this CPU can run `self`.
    pub fn runs_here(self) -> bool {
        match self {
            Kind::Scalar => true,
            #[cfg(target_arch = "x86_64")]
            Kind::Avx2 => is_x86_feature_detected!("avx2"),
            #[cfg(target_arch = "x86_64")]
            Kind::Avx512 => is_x86_feature_detected!("avx512bw") && is_x86_feature_detected!("bmi2"),
            #[cfg(target_arch = "x86_64")]
            Kind::Avx512Vbmi => is_x86_feature_detected!("avx512bw") && is_x86_feature_detected!("avx512vbmi"),
            #[cfg(not(target_arch = "x86_64"))]
            _ => false,
        }
    }

    /// Pixels one test covers (0: none, the table scan).
    pub fn block(self) -> usize {
        match self {
            Kind::Scalar => 0,
            Kind::Avx2 => 32,
            Kind::Avx512 | Kind::Avx512Vbmi => 64,
        }
    }
}

/// One class's box: as byte patterns for each of the three phases a vector
/// load can start at (`phase` = the channel of its first byte), and channel by
/// channel.
#[derive(Clone, Debug)]
struct Pattern {
    lo: [[u8; 64]; 3],
    span: [[u8; 64]; 3],
    /// Channel `c`'s lowest byte and span in every byte of `[c]`.
    planar_lo: [[u8; 32]; 3],
    planar_span: [[u8; 32]; 3],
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
                let span = std::array::from_fn(|c| hi[c].wrapping_sub(lo[c]));
                Pattern { lo: phase(*lo), span: phase(span), planar_lo: lo.map(|v| [v; 32]), planar_span: span.map(|v| [v; 32]) }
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
        self.row_in(px, &self.patterns, out);
    }

    /// As [`Boxes::row`], on the box of class `k` alone.
    pub fn row_of(&self, px: &[u8], k: usize, out: &mut Vec<u64>) {
        self.row_in(px, &self.patterns[k..=k], out);
    }

    /// As [`Boxes::row`] on `rows` rows at once, row `r` being `px[r * stride..][..len]`
    /// with `len` whole blocks (a row that does not hold them is tested in part, as
    /// `row` tests a part block): the tests' constants are loaded once, not once a row.
    pub fn rows(&self, px: &[u8], stride: usize, rows: usize, len: usize, out: &mut Vec<u64>) {
        self.rows_in(px, stride, rows, len, &self.patterns, out);
    }

    /// As [`Boxes::rows`], on the box of class `k` alone.
    pub fn rows_of(&self, px: &[u8], stride: usize, rows: usize, len: usize, k: usize, out: &mut Vec<u64>) {
        self.rows_in(px, stride, rows, len, &self.patterns[k..=k], out);
    }

    fn rows_in(&self, px: &[u8], stride: usize, rows: usize, len: usize, patterns: &[Pattern], out: &mut Vec<u64>) {
        let block = 3 * self.kind.block();
        let fits = block > 0 && len.is_multiple_of(block) && (rows == 0 || (rows - 1) * stride + len <= px.len());
        match self.kind {
            // SAFETY: as in `blocks`; every row's `len` bytes lie in `px`, checked above.
            #[cfg(target_arch = "x86_64")]
            Kind::Avx512 if fits => unsafe { x86::rows64(px, stride, rows, len, patterns, out) },
            #[cfg(target_arch = "x86_64")]
            Kind::Avx512Vbmi if fits => unsafe { x86::rows64_vbmi(px, stride, rows, len, patterns, out) },
            #[cfg(target_arch = "x86_64")]
            Kind::Avx2 if fits => unsafe { x86::rows32(px, stride, rows, len, patterns, out) },
            _ => (0..rows).for_each(|r| self.row_in(px.get(r * stride..).map_or(&[], |p| &p[..len.min(p.len())]), patterns, out)),
        }
    }

    fn row_in(&self, px: &[u8], patterns: &[Pattern], out: &mut Vec<u64>) {
        let block = 3 * self.kind.block();
        if block == 0 {
            return;
        }
        self.blocks(px, patterns, out);
        let tail = px.chunks_exact(block).remainder();
        if !tail.is_empty() {
            let mut copy = [0u8; 192];
            copy[..tail.len()].copy_from_slice(tail);
            self.blocks(&copy[..block], patterns, out);
            if let Some(last) = out.last_mut() {
                *last &= (1u64 << (tail.len() / 3)) - 1;
            }
        }
    }

    fn blocks(&self, px: &[u8], patterns: &[Pattern], out: &mut Vec<u64>) {
        match self.kind {
            // SAFETY: `runs_here` checked the CPU when the kind was chosen, and
            // `chunks_exact` hands each test a whole block to load from.
            #[cfg(target_arch = "x86_64")]
            Kind::Avx512 => unsafe { x86::row64(px, patterns, out) },
            #[cfg(target_arch = "x86_64")]
            Kind::Avx512Vbmi => unsafe { x86::row64_vbmi(px, patterns, out) },
            #[cfg(target_arch = "x86_64")]
            Kind::Avx2 => unsafe { x86::row32(px, patterns, out) },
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

#[cfg(target_arch = "x86_64")]
mod x86 {
    use super::{every_third, Pattern};
    use std::arch::x86_64::*;

    #[target_feature(enable = "avx512bw,bmi2")]
    pub unsafe fn row64(px: &[u8], patterns: &[Pattern], out: &mut Vec<u64>) {
        for b in px.chunks_exact(192) {
            out.push(unsafe { bits64(b, patterns) });
        }
    }

    /// # Safety
    /// The CPU must have AVX-512BW and BMI2.
    #[target_feature(enable = "avx512bw,bmi2")]
    pub unsafe fn rows64(px: &[u8], stride: usize, rows: usize, len: usize, patterns: &[Pattern], out: &mut Vec<u64>) {
        for r in 0..rows {
            unsafe { row64(&px[r * stride..r * stride + len], patterns, out) };
        }
    }

    /// # Safety
    /// The CPU must have AVX-512BW and VBMI.
    #[target_feature(enable = "avx512bw,avx512vbmi")]
    pub unsafe fn row64_vbmi(px: &[u8], patterns: &[Pattern], out: &mut Vec<u64>) {
        let len = px.len() - px.len() % 192;
        unsafe { rows64_vbmi(px, 0, 1, len, patterns, out) }
    }

    /// # Safety
    /// The CPU must have AVX-512BW and VBMI; `len` must be a multiple of 192, and
    /// every row's `len` bytes must lie in `px`.
    #[target_feature(enable = "avx512bw,avx512vbmi")]
    pub unsafe fn rows64_vbmi(px: &[u8], stride: usize, rows: usize, len: usize, patterns: &[Pattern], out: &mut Vec<u64>) {
        // A test made for its count of classes loads their bounds once a call and
        // unrolls them; a loop over the classes, loading them each block, took 1.7x
        // as long a block for two. Its constants are set once for all the rows.
        match patterns.len() {
            1 => unsafe { rows64_vbmi_n::<1>(px, stride, rows, len, patterns, out) },
            2 => unsafe { rows64_vbmi_n::<2>(px, stride, rows, len, patterns, out) },
            3 => unsafe { rows64_vbmi_n::<3>(px, stride, rows, len, patterns, out) },
            4 => unsafe { rows64_vbmi_n::<4>(px, stride, rows, len, patterns, out) },
            _ => {
                let (first_two, third) = permutes();
                for r in 0..rows {
                    for b in px[r * stride..r * stride + len].chunks_exact(192) {
                        out.push(bits64_vbmi(&channels(b, &first_two, &third), patterns));
                    }
                }
            }
        }
    }

    /// A channel's bound in every byte.
    #[inline]
    #[target_feature(enable = "avx512bw,avx512vbmi")]
    fn bound(t: &[u8; 32]) -> __m512i {
        // SAFETY: `t` is the 32 bytes loaded.
        _mm512_broadcast_i64x4(unsafe { _mm256_loadu_si256(t.as_ptr().cast()) })
    }

    /// The permutes' indices that take a block apart into its channels.
    #[inline]
    #[target_feature(enable = "avx512bw,avx512vbmi")]
    fn permutes() -> ([__m512i; 3], [__m512i; 3]) {
        // SAFETY: each table row is 64 bytes, the bytes loaded.
        let load = |t: &[u8; 64]| unsafe { _mm512_loadu_si512(t.as_ptr().cast()) };
        (std::array::from_fn(|c| load(&FIRST_TWO[c])), std::array::from_fn(|c| load(&THIRD[c])))
    }

    /// 64 pixels (a block's 192 bytes) taken apart into their channels: two
    /// permutes a channel.
    #[inline]
    #[target_feature(enable = "avx512bw,avx512vbmi")]
    fn channels(b: &[u8], first_two: &[__m512i; 3], third: &[__m512i; 3]) -> [__m512i; 3] {
        let b = &b[..192];
        // SAFETY: `b` holds the three 64-byte loads.
        let v: [__m512i; 3] = std::array::from_fn(|l| unsafe { _mm512_loadu_si512(b.as_ptr().add(64 * l).cast()) });
        std::array::from_fn(|c| _mm512_mask_permutexvar_epi8(_mm512_permutex2var_epi8(v[0], first_two[c], v[1]), FROM_THIRD[c], third[c], v[2]))
    }

    /// [`rows64_vbmi`] for exactly `N` classes.
    #[target_feature(enable = "avx512bw,avx512vbmi")]
    unsafe fn rows64_vbmi_n<const N: usize>(px: &[u8], stride: usize, rows: usize, len: usize, patterns: &[Pattern], out: &mut Vec<u64>) {
        let lo: [[__m512i; 3]; N] = std::array::from_fn(|k| std::array::from_fn(|c| bound(&patterns[k].planar_lo[c])));
        let span: [[__m512i; 3]; N] = std::array::from_fn(|k| std::array::from_fn(|c| bound(&patterns[k].planar_span[c])));
        let (first_two, third) = permutes();
        // sized once and written in place: a push a block kept the length in memory
        let per_row = len / 192;
        let at = out.len();
        out.resize(at + rows * per_row, 0);
        for (r, words) in out[at..].chunks_exact_mut(per_row.max(1)).take(rows).enumerate() {
            for (word, b) in words.iter_mut().zip(px[r * stride..r * stride + len].chunks_exact(192)) {
                let ch = channels(b, &first_two, &third);
                let mut any = 0u64;
                for k in 0..N {
                    let m: [u64; 3] = std::array::from_fn(|c| _mm512_cmple_epu8_mask(_mm512_sub_epi8(ch[c], lo[k][c]), span[k][c]));
                    any |= m[0] & m[1] & m[2];
                }
                *word = any;
            }
        }
    }

    /// Channel `c` of pixel `j` is byte `3 j + c` of a block: `FIRST_TWO[c]`
    /// picks it from the first two loads (a 7-bit index), `FROM_THIRD[c]` marks
    /// the pixels whose byte lies in the third, and `THIRD[c]` indexes it there.
    const FIRST_TWO: [[u8; 64]; 3] = channel_bytes(128);
    const THIRD: [[u8; 64]; 3] = channel_bytes(64);

    /// Byte `3 j + c` modulo `wrap`, for each channel `c` and pixel `j`.
    const fn channel_bytes(wrap: usize) -> [[u8; 64]; 3] {
        let mut t = [[0u8; 64]; 3];
        let mut c = 0;
        while c < 3 {
            let mut j = 0;
            while j < 64 {
                t[c][j] = ((3 * j + c) % wrap) as u8;
                j += 1;
            }
            c += 1;
        }
        t
    }

    const FROM_THIRD: [u64; 3] = {
        let mut m = [0u64; 3];
        let mut c = 0;
        while c < 3 {
            let mut j = 0;
            while j < 64 {
                if 3 * j + c >= 128 {
                    m[c] |= 1 << j;
                }
                j += 1;
            }
            c += 1;
        }
        m
    };

    /// Each class's three byte tests on a block's channels, their masks joined.
    #[inline]
    #[target_feature(enable = "avx512bw,avx512vbmi")]
    fn bits64_vbmi(ch: &[__m512i; 3], patterns: &[Pattern]) -> u64 {
        let mut any = 0u64;
        for p in patterns {
            // made side by side, then joined: chained through a write mask, each compare waited on the one before
            let m: [u64; 3] = std::array::from_fn(|c| _mm512_cmple_epu8_mask(_mm512_sub_epi8(ch[c], bound(&p.planar_lo[c])), bound(&p.planar_span[c])));
            any |= m[0] & m[1] & m[2];
        }
        any
    }

    /// # Safety
    /// The CPU must have AVX2.
    #[target_feature(enable = "avx2")]
    pub unsafe fn rows32(px: &[u8], stride: usize, rows: usize, len: usize, patterns: &[Pattern], out: &mut Vec<u64>) {
        // row32 is inlined here, under the same features: its constants are loaded once
        for r in 0..rows {
            unsafe { row32(&px[r * stride..r * stride + len], patterns, out) };
        }
    }

    /// # Safety
    /// The CPU must have AVX2.
    #[target_feature(enable = "avx2")]
    pub unsafe fn row32(px: &[u8], patterns: &[Pattern], out: &mut Vec<u64>) {
        // grown by the exact count, with no zeroing first
        out.extend(px.chunks_exact(96).map(|b| unsafe { bits32(b, patterns) }));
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

    /// Byte `j` of channel `c`'s half from 16-byte load `k`: where pixel `j`'s
    /// channel `c` lies in that load, or none (0x80).
    const GATHER: [[[u8; 32]; 3]; 3] = {
        let mut t = [[[0x80u8; 32]; 3]; 3];
        let mut c = 0;
        while c < 3 {
            let mut k = 0;
            while k < 3 {
                let mut j = 0;
                while j < 16 {
                    let at = 3 * j + c;
                    if at >= 16 * k && at < 16 * k + 16 {
                        t[c][k][j] = (at - 16 * k) as u8;
                        t[c][k][j + 16] = (at - 16 * k) as u8;
                    }
                    j += 1;
                }
                k += 1;
            }
            c += 1;
        }
        t
    };

    /// 32 pixels taken apart into their channels first (pixels 0..16 in each
    /// vector's low half, 16..32 in its high one), so that a class costs byte
    /// operations only and the bits come out in pixel order.
    #[inline]
    #[target_feature(enable = "avx2")]
    unsafe fn bits32(px: &[u8], patterns: &[Pattern]) -> u64 {
        let p = px.as_ptr();
        let x: [__m256i; 3] = std::array::from_fn(|k| unsafe { _mm256_loadu2_m128i(p.add(48 + 16 * k).cast(), p.add(16 * k).cast()) });
        let ch: [__m256i; 3] = std::array::from_fn(|c| unsafe {
            let g = |k: usize| _mm256_shuffle_epi8(x[k], _mm256_loadu_si256(GATHER[c][k].as_ptr().cast()));
            _mm256_or_si256(_mm256_or_si256(g(0), g(1)), g(2))
        });
        // 0 where a pixel is in some box: the least over the classes of its bytes' distances out of the box
        let mut out = _mm256_set1_epi8(-1);
        for pat in patterns {
            let mut t = _mm256_setzero_si256();
            for (c, v) in ch.iter().enumerate() {
                let (lo, span) = unsafe { (_mm256_loadu_si256(pat.planar_lo[c].as_ptr().cast()), _mm256_loadu_si256(pat.planar_span[c].as_ptr().cast())) };
                t = _mm256_or_si256(t, _mm256_subs_epu8(_mm256_sub_epi8(*v, lo), span));
            }
            out = _mm256_min_epu8(out, t);
        }
        _mm256_movemask_epi8(_mm256_cmpeq_epi8(out, _mm256_setzero_si256())) as u32 as u64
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
            // up to six boxes: a test made for one to four, and the loop past them
            raw in prop::collection::vec((any::<[u8; 3]>(), any::<[u8; 3]>()), 1..7),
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
                // whole blocks and a part one; all boxes, and each alone
                for len in [192, 3 * (seed % 64) as usize] {
                    for alone in std::iter::once(None).chain((0..boxes.len()).map(Some)) {
                        let mut words = Vec::new();
                        let want = match alone {
                            None => { b.row(&px[..len], &mut words); &boxes[..] }
                            Some(c) => { b.row_of(&px[..len], c, &mut words); &boxes[c..=c] }
                        };
                        prop_assert_eq!(words.len(), len.div_ceil(n));
                        for (k, w) in words.iter().enumerate() {
                            prop_assert_eq!(*w, reference(&px[k * n..((k + 1) * n).min(len)], want), "{:?} {:?}", kind, alone);
                        }
                    }
                }
            }
        }
    }

    proptest! {
        #[test]
        fn rows_at_once_are_tested_as_row_after_row(
            px in prop::collection::vec(any::<u8>(), 600..1200),
            rows in 0usize..5,
            len in 0usize..80,
            pad in 0usize..40,
            classes in 1usize..7,
        ) {
            // one to six boxes: each count's own test, and the loop past four
            let all = [
                ([10, 20, 30], [200, 210, 220]),
                ([0, 0, 0], [90, 255, 90]),
                ([100, 0, 100], [255, 60, 255]),
                ([0, 128, 128], [127, 255, 255]),
                ([40, 40, 40], [60, 60, 60]),
                ([200, 0, 0], [255, 255, 30]),
            ];
            let boxes = &all[..classes];
            for kind in Kind::ALL.into_iter().filter(|k| k.block() > 0 && k.runs_here()) {
                let b = Boxes::new(boxes, kind);
                // whole blocks or not, rows in the slice or not
                for len in [3 * kind.block(), 3 * len] {
                    let stride = len + pad;
                    // each class alone, then all of them
                    for k in (0..boxes.len()).map(Some).chain([None]) {
                        let (mut at_once, mut each) = (Vec::new(), Vec::new());
                        let row = |r: usize| px.get(r * stride..).map_or(&[][..], |p| &p[..len.min(p.len())]);
                        match k {
                            Some(k) => {
                                b.rows_of(&px, stride, rows, len, k, &mut at_once);
                                (0..rows).for_each(|r| b.row_of(row(r), k, &mut each));
                            }
                            None => {
                                b.rows(&px, stride, rows, len, &mut at_once);
                                (0..rows).for_each(|r| b.row(row(r), &mut each));
                            }
                        }
                        prop_assert_eq!(&at_once, &each, "{:?}, class {:?}, {} rows of {} bytes, stride {}", kind, k, rows, len, stride);
                    }
                }
            }
        }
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
