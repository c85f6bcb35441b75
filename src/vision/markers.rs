//! Marker regions: each row is cut into runs of pixels of one class (a pixel's
//! class is the lowest bit of its mask), runs that touch the run above with the
//! same class are joined by union-find, and each region keeps its area,
//! bounding box and centroid. A class's marker is its largest region of at
//! least `min_area` pixels.
//!
//! Every buffer is kept between frames: once warmed up, a frame allocates nothing.

use super::boxes::{Boxes, Kind};
use super::classes::{ClassError, ColorClass, Lut};
use super::image::{ImageView, Layout};

/// One class's marker in a frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Marker {
    pub class: usize,
    /// Centroid in pixel coordinates (pixel centres are whole numbers).
    pub x: f64,
    pub y: f64,
    pub area: u32,
    /// Bounding box, inclusive.
    pub min: (u16, u16),
    pub max: (u16, u16),
}

/// A connected region of one class.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Region {
    pub class: u8,
    pub area: u32,
    pub min: (u16, u16),
    pub max: (u16, u16),
    /// Sums of x and y over the region's pixels.
    sum_x: u64,
    sum_y: u64,
}

impl Region {
    fn marker(&self) -> Marker {
        let a = f64::from(self.area);
        Marker { class: self.class as usize, x: self.sum_x as f64 / a, y: self.sum_y as f64 / a, area: self.area, min: self.min, max: self.max }
    }
}

#[derive(Clone, Copy, Debug)]
struct Run {
    y: u16,
    x0: u16,
    /// One past the last pixel.
    x1: u16,
    class: u8,
}

/// A rectangle of the frame, half-open.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
struct Window {
    x0: usize,
    y0: usize,
    x1: usize,
    y1: usize,
}

impl Window {
    fn whole(img: &ImageView) -> Window {
        Window { x0: 0, y0: 0, x1: img.width(), y1: img.height() }
    }

    /// Whether `m` touches an edge of this window that is not an edge of the image.
    fn clips(&self, m: &Marker, img: &ImageView) -> bool {
        let (x0, y0, x1, y1) = (usize::from(m.min.0), usize::from(m.min.1), usize::from(m.max.0) + 1, usize::from(m.max.1) + 1);
        (x0 == self.x0 && self.x0 > 0)
            || (y0 == self.y0 && self.y0 > 0)
            || (x1 == self.x1 && self.x1 < img.width())
            || (y1 == self.y1 && self.y1 < img.height())
    }
}

#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum TrackError {
    #[error(transparent)]
    Classes(#[from] ClassError),
    #[error("the tracker was set up for {expected:?} images, this one is {got:?}")]
    Layout { expected: Layout, got: Layout },
}

pub struct Tracker {
    lut: Lut,
    boxes: Boxes,
    /// Whether class `k`'s box meets no box of a class before it: its pixels are
    /// then exactly those in its box, and a window searched for it alone tests that box alone.
    alone: Vec<bool>,
    /// A row's box-test words.
    words: Vec<u64>,
    min_area: Vec<u32>,
    /// The most pixels [`Tracker::track`] searches around a marker's predicted
    /// box; the margin it uses is [`MIN_MARGIN`] plus the marker's last move.
    pub margin: usize,
    /// Each class's move between the last two frames it was tracked in (px);
    /// `None` where that is not known.
    motion: Vec<Option<(i64, i64)>>,
    runs: Vec<Run>,
    parent: Vec<u32>,
    region_of: Vec<u32>,
    regions: Vec<Region>,
    markers: Vec<Option<Marker>>,
    previous: Vec<Option<Marker>>,
    found: Vec<Option<Marker>>,
    /// How many of the last [`Tracker::track`] calls searched the whole frame.
    pub full_searches: u64,
    /// Pixels the last search read (every window of a [`Tracker::track`] call).
    pub searched: u64,
}

/// The least margin around a marker's predicted box: room for it to speed up,
/// stop, or grow by this many pixels from one frame to the next.
pub const MIN_MARGIN: usize = 8;

const NO_REGION: u32 = u32::MAX;

impl Tracker {
    pub fn new(classes: &[ColorClass], layout: Layout) -> Result<Self, TrackError> {
        Tracker::with_kind(classes, layout, Kind::detect())
    }

    /// As [`Tracker::new`], with the box tests of `kind` (where this CPU runs them).
    pub fn with_kind(classes: &[ColorClass], layout: Layout, kind: Kind) -> Result<Self, TrackError> {
        let lut = Lut::compile(classes, layout)?;
        let kind = if layout == Layout::Mono8 { Kind::Scalar } else { kind };
        let alone = (0..classes.len()).map(|k| classes[..k].iter().all(|c| c.shared(&classes[k]).is_none())).collect();
        Ok(Tracker {
            boxes: Boxes::new(&lut.boxes, kind),
            alone,
            words: Vec::new(),
            lut,
            min_area: classes.iter().map(|c| c.min_area.max(1)).collect(),
            margin: 24,
            motion: vec![None; classes.len()],
            runs: Vec::new(),
            parent: Vec::new(),
            region_of: Vec::new(),
            regions: Vec::new(),
            markers: vec![None; classes.len()],
            previous: vec![None; classes.len()],
            found: vec![None; classes.len()],
            full_searches: 0,
            searched: 0,
        })
    }

    /// Every class's marker in the whole frame (`None`: not seen).
    pub fn find(&mut self, img: &ImageView) -> Result<&[Option<Marker>], TrackError> {
        self.check(img)?;
        // what comes before this frame is not known: the next track starts afresh
        self.motion.iter_mut().for_each(|m| *m = None);
        self.searched = 0;
        self.search_all(img);
        Ok(&self.markers)
    }

    fn search_all(&mut self, img: &ImageView) {
        self.search(img, Window::whole(img), None);
    }

    /// As [`Tracker::find`], but searching only around the markers of the last
    /// frame, and the whole frame only for the classes not found there.
    /// Each window is centred where the marker's last move takes it, with a margin
    /// of [`MIN_MARGIN`] plus that move (at most [`Tracker::margin`]): a marker
    /// standing still costs a small window, one moving fast is still found in it.
    /// A marker not wholly in its window (one that sets off, turns or speeds up
    /// past its margin) is looked for with the whole margin around the same centre
    /// before the whole frame is searched. When at most half the classes are not
    /// found, and each one's box meets no box of a class before it, they are
    /// looked for in the whole frame one by one, each its own box test alone (a
    /// marker out of view costs a search for its class, not for every class);
    /// otherwise the whole frame is searched for every class.
    pub fn track(&mut self, img: &ImageView) -> Result<&[Option<Marker>], TrackError> {
        self.check(img)?;
        // Each class in a window around its own box: two markers far apart
        // cost two small windows, not the rectangle that spans both.
        self.previous.clone_from(&self.markers);
        self.searched = 0;
        let (mut lost, mut all) = (0u32, false);
        for k in 0..self.previous.len() {
            if self.previous[k].is_some_and(|m| self.search_around(img, &m, k)) {
                continue;
            }
            lost |= 1 << k;
            if !self.searched_alone(img, k) {
                all = true;
                break;
            }
        }
        if lost != 0 {
            self.full_searches += 1;
        }
        // a class's box test alone costs more than half of every class's (the
        // channels are taken apart for each search): past half, one search for all
        if all || 2 * lost.count_ones() as usize > self.previous.len() {
            self.search_all(img);
        } else {
            for k in (0..self.previous.len()).filter(|k| lost & 1 << k != 0) {
                self.search(img, Window::whole(img), Some(k));
                self.found[k] = self.markers[k];
            }
            self.markers.clone_from(&self.found);
        }
        self.learn_motion();
        Ok(&self.markers)
    }

    /// Whether a search for class `k` alone tests its box alone: where the box
    /// meets no box of a class before it, and the box tests run on this image.
    fn searched_alone(&self, img: &ImageView, k: usize) -> bool {
        self.alone[k] && img.layout().bytes_per_pixel() == 3 && self.boxes.kind() != Kind::Scalar
    }

    /// Looks for class `k` around its last marker `m`: in the window its last move
    /// predicts, then with the whole margin. Whether it was found wholly inside one
    /// (into `found`).
    fn search_around(&mut self, img: &ImageView, m: &Marker, k: usize) -> bool {
        let (shift, least) = match self.motion[k] {
            Some(d) => (d, (MIN_MARGIN + d.0.unsigned_abs().max(d.1.unsigned_abs()) as usize).min(self.margin)),
            None => ((0, 0), self.margin),
        };
        let wide = (least < self.margin).then_some(self.margin);
        for margin in std::iter::once(least).chain(wide) {
            let w = self.window_around(img, m, shift, margin);
            if w.x0 < w.x1 && w.y0 < w.y1 {
                self.search(img, w, Some(k));
                self.found[k] = self.markers[k];
                // A marker that reaches the window's edge may go on beyond it:
                // its box and centroid would be clipped.
                if self.found[k].is_some_and(|f| !w.clips(&f, img)) {
                    return true;
                }
            }
        }
        false
    }

    /// Each class's move from the last frame to this one, rounded to whole pixels.
    /// (After a jump the next window is in the wrong place, and the whole frame,
    /// searched again, gives the move its true size.)
    fn learn_motion(&mut self) {
        for ((motion, before), now) in self.motion.iter_mut().zip(&self.previous).zip(&self.markers) {
            *motion = match (before, now) {
                (Some(a), Some(b)) => Some(((b.x - a.x).round() as i64, (b.y - a.y).round() as i64)),
                _ => None,
            };
        }
    }

    /// The box tests this tracker scans with.
    pub fn kind(&self) -> Kind {
        self.boxes.kind()
    }

    /// The pixel layout this tracker reads.
    pub fn layout(&self) -> Layout {
        self.lut.layout
    }

    /// The regions of the last search (any size): of all classes after
    /// [`Tracker::find`]; after [`Tracker::track`], of its last window, which may
    /// hold its own class's alone.
    pub fn regions(&self) -> &[Region] {
        &self.regions
    }

    fn check(&self, img: &ImageView) -> Result<(), TrackError> {
        if img.layout() != self.lut.layout {
            return Err(TrackError::Layout { expected: self.lut.layout, got: img.layout() });
        }
        Ok(())
    }

    /// The window around `m`'s box moved on by `shift`, `margin` wider on every
    /// side. Empty when it falls off the image.
    fn window_around(&self, img: &ImageView, m: &Marker, (dx, dy): (i64, i64), margin: usize) -> Window {
        let g = margin as i64;
        let at = |v: u16, d: i64, hi: usize| (i64::from(v) + d).clamp(0, hi as i64) as usize;
        Window {
            x0: at(m.min.0, dx - g, img.width()),
            y0: at(m.min.1, dy - g, img.height()),
            x1: at(m.max.0, dx + g + 1, img.width()),
            y1: at(m.max.1, dy + g + 1, img.height()),
        }
    }

    /// Finds the markers in `w`: of every class, or (where that is quicker) of class `only`
    /// alone, whose marker is then the only one found.
    fn search(&mut self, img: &ImageView, w: Window, only: Option<usize>) {
        self.searched += ((w.x1 - w.x0) * (w.y1 - w.y0)) as u64;
        self.runs.clear();
        let bpp = img.layout().bytes_per_pixel();
        // a window's rows are far apart in memory, and a frame that just came is in
        // no cache of this core: its rows ahead are asked for before they are read
        // (whole rows follow one another, which the hardware sees for itself)
        let window = w.x1 - w.x0 < img.width();
        let kind = self.boxes.kind();
        match only.filter(|&k| self.searched_alone(img, k)) {
            Some(k) => scan_class(img, &self.boxes, k, w, &mut self.words, &mut self.runs),
            None if bpp == 3 && kind != Kind::Scalar => scan_boxes(img, &self.lut, &self.boxes, w, &mut self.words, &mut self.runs),
            None => {
                for y in w.y0..w.y1 {
                    if window && y + PREFETCH_ROWS < w.y1 {
                        prefetch(&img.row(y + PREFETCH_ROWS)[w.x0 * bpp..w.x1 * bpp]);
                    }
                    match bpp {
                        1 => scan_row::<1>(&self.lut, img.row(y), y, w, &mut self.runs),
                        _ => scan_row::<3>(&self.lut, img.row(y), y, w, &mut self.runs),
                    }
                }
            }
        }
        self.join();
        self.collect();
        for (k, m) in self.markers.iter_mut().enumerate() {
            match m {
                Some(m) if only.is_none_or(|o| o == k) => refine(img, m),
                _ => *m = None,
            }
        }
    }

    /// Union-find over the runs: a run joins every run of the row above that it
    /// overlaps (4-connectivity) with the same class.
    fn join(&mut self) {
        let n = self.runs.len();
        self.parent.clear();
        self.parent.extend(0..n as u32);
        let mut above = 0..0;
        let mut i = 0;
        while i < n {
            let y = self.runs[i].y;
            let row_start = i;
            while i < n && self.runs[i].y == y {
                i += 1;
            }
            let row = row_start..i;
            if above.end > above.start && self.runs[above.start].y + 1 == y {
                let (mut a, mut b) = (above.start, row.start);
                while a < above.end && b < row.end {
                    let (ra, rb) = (self.runs[a], self.runs[b]);
                    if ra.x0 < rb.x1 && rb.x0 < ra.x1 && ra.class == rb.class {
                        union(&mut self.parent, a as u32, b as u32);
                    }
                    if ra.x1 <= rb.x1 {
                        a += 1;
                    } else {
                        b += 1;
                    }
                }
            }
            above = row;
        }
    }

    fn collect(&mut self) {
        self.regions.clear();
        self.region_of.clear();
        self.region_of.resize(self.runs.len(), NO_REGION);
        for i in 0..self.runs.len() {
            let root = find(&mut self.parent, i as u32) as usize;
            let r = self.runs[i];
            if self.region_of[root] == NO_REGION {
                self.region_of[root] = self.regions.len() as u32;
                self.regions.push(Region { class: r.class, area: 0, min: (r.x0, r.y), max: (r.x1 - 1, r.y), sum_x: 0, sum_y: 0 });
            }
            let g = &mut self.regions[self.region_of[root] as usize];
            let len = u32::from(r.x1 - r.x0);
            g.area += len;
            // x0 + (x0+1) + ... + (x1-1)
            g.sum_x += (u64::from(r.x0) + u64::from(r.x1) - 1) * u64::from(len) / 2;
            g.sum_y += u64::from(r.y) * u64::from(len);
            g.min = (g.min.0.min(r.x0), g.min.1.min(r.y));
            g.max = (g.max.0.max(r.x1 - 1), g.max.1.max(r.y));
        }
        self.markers.iter_mut().for_each(|m| *m = None);
        for g in &self.regions {
            let k = g.class as usize;
            if g.area >= self.min_area[k] && self.markers[k].is_none_or(|m| g.area > m.area) {
                self.markers[k] = Some(g.marker());
            }
        }
    }
}

/// How many rows ahead of the one being scanned a search asks for.
const PREFETCH_ROWS: usize = 4;

/// Asks for `bytes` to be brought into the cache, a line at a time.
#[inline(always)]
fn prefetch(bytes: &[u8]) {
    #[cfg(target_arch = "x86_64")]
    for line in bytes.chunks(64) {
        use std::arch::x86_64::{_mm_prefetch, _MM_HINT_T0};
        // SAFETY: SSE is part of x86_64, and a prefetch is a hint that never faults.
        unsafe { _mm_prefetch::<_MM_HINT_T0>(line.as_ptr().cast()) };
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = bytes;
}

/// Refines a marker's centroid from its thresholded pixels to the weighted mean of
/// every pixel around it, each weighted by how much of it is marker: its colour's
/// place between the background (the ring just outside the bounding box) and the
/// marker's own mean colour. An anti-aliased edge pixel then counts by its
/// coverage, which is what makes the centroid sub-pixel. Too little contrast
/// keeps the thresholded centroid.
fn refine(img: &ImageView, m: &mut Marker) {
    match img.layout().bytes_per_pixel() {
        1 => refine_px::<1>(img, m),
        _ => refine_px::<3>(img, m),
    }
}

// compiled for AVX2 and FMA too, where the CPU has them: the sums, and mono pixels'
// weights, in four lanes rather than two (3-byte pixels' weights are `x86::box_weights`)
#[multiversion::multiversion(targets("x86_64+avx512f+avx512vl+avx512dq", "x86_64+avx2+fma"))]
fn refine_px<const BPP: usize>(img: &ImageView, m: &mut Marker) {
    let (w, h) = (img.width() as i64, img.height() as i64);
    let (x0, y0, x1, y1) = (i64::from(m.min.0), i64::from(m.min.1), i64::from(m.max.0), i64::from(m.max.1));
    let pixel = |row: &[u8], x: i64| -> [u32; 3] {
        let p = &row[x as usize * BPP..x as usize * BPP + BPP];
        std::array::from_fn(|c| u32::from(p[c.min(BPP - 1)]))
    };
    // the background: the ring two pixels out; the marker: strictly inside its box
    let (mut bg, mut nbg) = ([0u64; 3], 0u64);
    let (mut fg, mut nfg) = ([0u64; 3], 0u64);
    let add = |acc: &mut [u64; 3], p: [u32; 3]| (0..3).for_each(|c| acc[c] += u64::from(p[c]));
    let (xa, xb) = ((x0 - 2).max(0), (x1 + 2).min(w - 1));
    for y in (y0 - 2).max(0)..=(y1 + 2).min(h - 1) {
        let row = img.row(y as usize);
        if y == y0 - 2 || y == y1 + 2 {
            add(&mut bg, channel_sums::<BPP>(&row[xa as usize * BPP..(xb as usize + 1) * BPP]));
            nbg += (xb - xa + 1) as u64;
            continue;
        }
        for x in [x0 - 2, x1 + 2].into_iter().filter(|x| (0..w).contains(x)) {
            add(&mut bg, pixel(row, x));
            nbg += 1;
        }
        if y > y0 && y < y1 && x1 > x0 + 1 {
            add(&mut fg, channel_sums::<BPP>(&row[(x0 as usize + 1) * BPP..x1 as usize * BPP]));
            nfg += (x1 - x0 - 1) as u64;
        }
    }
    if nbg == 0 || nfg == 0 {
        return;
    }
    let (bg, fg) = (bg.map(|v| v as f64 / nbg as f64), fg.map(|v| v as f64 / nfg as f64));
    let d = [0, 1, 2].map(|c| fg[c] - bg[c]);
    let dd: f64 = d.iter().map(|v| v * v).sum();
    if dd < 64.0 {
        return;
    }
    // a pixel's weight, (p - bg).d / dd clamped to 0..1, as p.e - k
    let e = d.map(|v| v / dd);
    let k = bg[0] * e[0] + bg[1] * e[1] + bg[2] * e[2];
    let weight = |p: &[u8]| (f64::from(p[0]) * e[0] + f64::from(p[1.min(BPP - 1)]) * e[1] + f64::from(p[2.min(BPP - 1)]) * e[2] - k).clamp(0.0, 1.0);
    let (xa, xb) = ((x0 - 1).max(0) as usize, (x1 + 1).min(w - 1) as usize);
    let (ya, yb) = ((y0 - 1).max(0) as usize, (y1 + 1).min(h - 1) as usize);
    #[cfg(target_arch = "x86_64")]
    if BPP == 3 && std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma") {
        // each row on to the image's right edge: its pixels past the box are read, not weighed
        let rows = (ya..=yb).map(|y| &img.row(y)[xa * BPP..]);
        // SAFETY: the CPU has AVX2 and FMA.
        let (sw, sx, sy) = unsafe { x86::box_weights(rows, (xb + 1 - xa) * BPP, ya as f64, e, k) };
        if sw > 0.0 {
            (m.x, m.y) = (xa as f64 + sx / sw, sy / sw);
        }
        return;
    }
    let (mut sw, mut sx, mut sy) = (0.0, 0.0, 0.0);
    for y in ya..=yb {
        let row = &img.row(y)[xa * BPP..(xb + 1) * BPP];
        // four pixels at a time in four sums each, which the compiler keeps in lanes;
        // their x carried along in floats (an integer's conversion cost more than the weight)
        let (mut lw, mut lx) = ([0.0f64; 4], [0.0f64; 4]);
        let mut xs: [f64; 4] = std::array::from_fn(|l| (xa + l) as f64);
        let mut quads = row.chunks_exact(4 * BPP);
        for px in &mut quads {
            for l in 0..4 {
                let a = weight(&px[l * BPP..]);
                lw[l] += a;
                lx[l] += a * xs[l];
                xs[l] += 4.0;
            }
        }
        for (i, px) in quads.remainder().chunks_exact(BPP).enumerate() {
            let a = weight(px);
            lw[i] += a;
            lx[i] += a * xs[i];
        }
        let rw = (lw[0] + lw[1]) + (lw[2] + lw[3]);
        sw += rw;
        sx += (lx[0] + lx[1]) + (lx[2] + lx[3]);
        sy += rw * y as f64;
    }
    if sw > 0.0 {
        (m.x, m.y) = (sx / sw, sy / sw);
    }
}

#[cfg(target_arch = "x86_64")]
mod x86 {
    use std::arch::x86_64::*;

    /// The bytes of channel `c` of four 3-byte pixels, each in the low byte of a
    /// 32-bit lane (0x80: a zero byte).
    const fn channel(c: usize) -> [u8; 16] {
        let mut m = [0x80u8; 16];
        let mut l = 0;
        while l < 4 {
            m[4 * l] = (3 * l + c) as u8;
            l += 1;
        }
        m
    }
    const CHANNELS: [[u8; 16]; 3] = [channel(0), channel(1), channel(2)];

    /// Refine's sums over a box of 3-byte pixels (the first `len` bytes of each of
    /// `rows`, the first row at `y0`): of the weights `(p.e - k)` clamped to 0..1,
    /// of the weights times x counted from the rows' first pixel, and of the
    /// weights times y. Eight pixels a step in single-precision lanes, each
    /// channel's bytes made floats by one shuffle and one conversion; a row's
    /// lanes (rounded to about 1e-7 of their sums) are then added into double
    /// ones, and those summed once, at the end. A step that passes the box's end
    /// reads on in its row, its lanes past the box left out; only where the row
    /// itself ends does it read from a copy (a load from bytes just copied waits
    /// for the copy to be written).
    ///
    /// # Safety
    /// The CPU must have AVX2 and FMA.
    #[target_feature(enable = "avx2,fma")]
    pub unsafe fn box_weights<'a>(rows: impl Iterator<Item = &'a [u8]>, len: usize, y0: f64, e: [f64; 3], k: f64) -> (f64, f64, f64) {
        let pick: [__m256i; 3] = CHANNELS.map(|m| unsafe { _mm256_loadu2_m128i(m.as_ptr().cast(), m.as_ptr().cast()) });
        let [e0, e1, e2] = e.map(|v| _mm256_set1_ps(v as f32));
        let kk = _mm256_set1_ps(k as f32);
        let (zero, one, eight) = (_mm256_setzero_ps(), _mm256_set1_ps(1.0), _mm256_set1_ps(8.0));
        let lanes = _mm256_setr_ps(0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0);
        let (mut sw, mut sx, mut sy) = (_mm256_setzero_pd(), _mm256_setzero_pd(), _mm256_setzero_pd());
        let mut y = _mm256_set1_pd(y0);
        let mut tail = [0u8; 56];
        for row in rows {
            let (mut rw, mut rx, mut xs) = (zero, zero, lanes);
            // eight pixels from `p`: four from its first 16 bytes, four from 12 bytes on
            let mut step = |p: *const u8, have: f32| {
                // SAFETY: the callers hand a pointer with 28 bytes behind it.
                let v = unsafe { _mm256_loadu2_m128i(p.add(12).cast(), p.cast()) };
                let [p0, p1, p2] = pick.map(|m| _mm256_cvtepi32_ps(_mm256_shuffle_epi8(v, m)));
                let t = _mm256_fmadd_ps(p2, e2, _mm256_fmadd_ps(p1, e1, _mm256_fmsub_ps(p0, e0, kk)));
                let mut a = _mm256_min_ps(_mm256_max_ps(t, zero), one);
                if have < 8.0 {
                    a = _mm256_and_ps(a, _mm256_cmp_ps::<_CMP_LT_OQ>(lanes, _mm256_set1_ps(have)));
                }
                rw = _mm256_add_ps(rw, a);
                rx = _mm256_fmadd_ps(a, xs, rx);
                xs = _mm256_add_ps(xs, eight);
            };
            // in the row while 28 bytes are left in it; the rest (under 28 bytes) from a copy
            let len = len.min(row.len());
            let direct = len.min(row.len().saturating_sub(27).next_multiple_of(24));
            for at in (0..direct).step_by(24) {
                step(row[at..].as_ptr(), ((len - at) / 3).min(8) as f32);
            }
            let rest = len - direct;
            if rest > 0 {
                tail[..rest].copy_from_slice(&row[direct..len]);
                for at in (0..rest).step_by(24) {
                    step(tail[at..].as_ptr(), ((rest - at) / 3) as f32);
                }
            }
            let wide = |v: __m256| _mm256_add_pd(_mm256_cvtps_pd(_mm256_castps256_ps128(v)), _mm256_cvtps_pd(_mm256_extractf128_ps::<1>(v)));
            let w = wide(rw);
            sw = _mm256_add_pd(sw, w);
            sx = _mm256_add_pd(sx, wide(rx));
            sy = _mm256_fmadd_pd(w, y, sy);
            y = _mm256_add_pd(y, _mm256_set1_pd(1.0));
        }
        let sum = |v: __m256d| {
            let mut l = [0.0f64; 4];
            // SAFETY: four lanes into four floats.
            unsafe { _mm256_storeu_pd(l.as_mut_ptr(), v) };
            (l[0] + l[1]) + (l[2] + l[3])
        };
        (sum(sw), sum(sx), sum(sy))
    }
}

/// Each channel's sum over `px` (a row's pixels), in sums the loop keeps in
/// registers: one in memory, added to for each pixel, made refine wait on it.
/// Mono pixels give their one channel three times. No row overflows a sum:
/// 255 x `MAX_SIDE` < `u32::MAX`.
#[inline(always)]
fn channel_sums<const BPP: usize>(px: &[u8]) -> [u32; 3] {
    let (mut a, mut b, mut c) = (0u32, 0u32, 0u32);
    for p in px.chunks_exact(BPP) {
        a += u32::from(p[0]);
        b += u32::from(p[1.min(BPP - 1)]);
        c += u32::from(p[2.min(BPP - 1)]);
    }
    [a, b, c]
}

/// Cuts row `y` (within the window) into runs of one class. The class is worked
/// out only where the mask changes, and stretches of eight background pixels are
/// passed over in one test.
#[inline(always)]
fn scan_row<const BPP: usize>(lut: &Lut, row: &[u8], y: usize, w: Window, runs: &mut Vec<Run>) {
    let [t0, t1, t2] = &lut.tables;
    let mask = |p: &[u8]| if BPP == 1 { t0[p[0] as usize] } else { t0[p[0] as usize] & t1[p[1] as usize] & t2[p[2] as usize] };
    let pixels = &row[w.x0 * BPP..w.x1 * BPP];
    let mut run = Runs { y: y as u16, x0: w.x0, current: 0, current_mask: 0, start: 0 };
    let n = pixels.len() / BPP;
    let mut i = 0usize;
    while i < n {
        if run.current == 0 && i + 8 <= n && block_mask::<BPP>(&lut.tables, &pixels[i * BPP..(i + 8) * BPP]) == 0 {
            i += 8;
            continue;
        }
        run.pixel(runs, mask(&pixels[i * BPP..i * BPP + BPP]), i);
        i += 1;
    }
    run.end(runs, n);
}

/// As [`scan_row`] for 3-byte pixels in window `w`, with the box tests telling in
/// one go which pixels of a block have a class: stretches of background are passed
/// over a block or a bit run at a time, and tables are looked at only where a bit
/// is set.
fn scan_boxes(img: &ImageView, lut: &Lut, boxes: &Boxes, w: Window, words: &mut Vec<u64>, runs: &mut Vec<Run>) {
    let block = boxes.kind().block();
    by_rows(
        img,
        block,
        w,
        words,
        |px, rows, len, words| boxes.rows(px, img.stride(), rows, len, words),
        |y, row| cut_row(lut, &img.row(y)[w.x0 * 3..w.x1 * 3], row, block, y, w, runs),
    );
}

/// Window `w`'s rows box-tested by `test` a few at a time (the tests' constants
/// set once for them; once a row cost a whole frame a sixth more), the next few
/// asked for from memory meanwhile, and each row's words handed to `cut`.
fn by_rows(
    img: &ImageView,
    block: usize,
    w: Window,
    words: &mut Vec<u64>,
    test: impl Fn(&[u8], usize, usize, &mut Vec<u64>),
    mut cut: impl FnMut(usize, &[u64]),
) {
    // whole blocks, on the row's own pixels past the window where it has them
    // (their bits are not looked at); at the image's right edge a part block
    let whole = ((w.x1 - w.x0).div_ceil(block) * block).min(img.width() - w.x0);
    let per_row = whole.div_ceil(block);
    // whole rows follow one another, which the hardware sees for itself
    let window = w.x1 - w.x0 < img.width();
    let mut y = w.y0;
    while y < w.y1 {
        let to = (y + PREFETCH_ROWS).min(w.y1);
        for ahead in (to..(to + PREFETCH_ROWS).min(w.y1)).filter(|_| window) {
            prefetch(&img.row(ahead)[w.x0 * 3..w.x1 * 3]);
        }
        words.clear();
        test(img.rows(w.x0, w.x0 + whole, y, to), to - y, whole * 3, words);
        for (r, row) in words.chunks(per_row).enumerate() {
            cut(y + r, row);
        }
        y = to;
    }
}

/// The runs of one row of window `w` (its `pixels`), from its box test's words.
fn cut_row(lut: &Lut, pixels: &[u8], words: &[u64], block: usize, y: usize, w: Window, runs: &mut Vec<Run>) {
    let n = pixels.len() / 3;
    let mut run = Runs { y: y as u16, x0: w.x0, current: 0, current_mask: 0, start: 0 };
    let mut k = 0;
    while k < words.len() {
        let (bits, i) = (words[k], k * block);
        if bits == 0 {
            // background, the commonest case by far: to the next block that is not,
            // in a loop of its own (in this one's, its counters lived on the stack)
            run.pixel(runs, 0, i);
            k += words[k..].iter().position(|&b| b != 0).unwrap_or(words.len() - k);
            continue;
        }
        k += 1;
        let len = block.min(n - i);
        let mut j = 0;
        while j < len {
            let rest = bits >> j;
            if rest & 1 == 0 {
                run.pixel(runs, 0, i + j);
                if rest == 0 {
                    break;
                }
                j += rest.trailing_zeros() as usize;
                continue;
            }
            let at = (i + j) * 3;
            run.pixel(runs, lut.mask(&pixels[at..at + 3]), i + j);
            j += 1;
        }
    }
    run.end(runs, n);
}

/// The runs of class `k` alone in window `w` of a 3-byte image, where its box holds
/// exactly its pixels: a run is a stretch of set bits, found a word at a time; no
/// table is looked at.
fn scan_class(img: &ImageView, boxes: &Boxes, k: usize, w: Window, words: &mut Vec<u64>, runs: &mut Vec<Run>) {
    let block = boxes.kind().block();
    by_rows(img, block, w, words, |px, rows, len, words| boxes.rows_of(px, img.stride(), rows, len, k, words), |y, row| cut_runs(row, block, y, w, k, runs));
}

/// Class `k`'s runs in row `y` of window `w`, from its box test's words.
fn cut_runs(words: &[u64], block: usize, y: usize, w: Window, k: usize, runs: &mut Vec<Run>) {
    // a row of background, the commonest by far in a whole frame: in one test
    // (its bits past the window's end, set or not, make no run)
    if words.iter().fold(0, |a, &w| a | w) == 0 {
        return;
    }
    let n = w.x1 - w.x0;
    let run = |from: usize, to: usize| Run { y: y as u16, x0: (w.x0 + from) as u16, x1: (w.x0 + to) as u16, class: k as u8 };
    // where the run being cut began, if one is
    let mut open = None;
    for (i, &word) in words.iter().enumerate() {
        let (at, len) = (i * block, block.min(n - i * block));
        // bits past the window's end are not looked at
        let bits = if len == 64 { word } else { word & ((1 << len) - 1) };
        let mut j = 0;
        while j < len {
            let rest = bits >> j;
            match open {
                None if rest == 0 => break,
                None => {
                    j += rest.trailing_zeros() as usize;
                    open = Some(at + j);
                }
                Some(from) => {
                    j = (j + rest.trailing_ones() as usize).min(len);
                    if j < len {
                        runs.push(run(from, at + j));
                        open = None;
                    }
                }
            }
        }
    }
    if let Some(from) = open {
        runs.push(run(from, n));
    }
}

/// The run being cut from a row: what each pixel's class mask does to it.
struct Runs {
    y: u16,
    x0: usize,
    /// class + 1, 0 for none
    current: u32,
    current_mask: u32,
    start: usize,
}

impl Runs {
    #[inline(always)]
    fn pixel(&mut self, runs: &mut Vec<Run>, m: u32, i: usize) {
        if m == self.current_mask {
            return;
        }
        self.current_mask = m;
        let class = if m == 0 { 0 } else { m.trailing_zeros() + 1 };
        if class != self.current {
            self.end(runs, i);
            self.current = class;
            self.start = i;
        }
    }

    fn end(&mut self, runs: &mut Vec<Run>, i: usize) {
        if self.current != 0 {
            runs.push(Run { y: self.y, x0: (self.x0 + self.start) as u16, x1: (self.x0 + i) as u16, class: (self.current - 1) as u8 });
        }
    }
}

/// The OR of eight pixels' masks. The bytes come out of word loads by shifts,
/// which leaves the load ports to the table lookups.
#[inline(always)]
fn block_mask<const BPP: usize>(t: &[[u32; 256]; 3], block: &[u8]) -> u32 {
    let mut words = [0u64; 3];
    for (w, chunk) in words.iter_mut().zip(block.chunks_exact(8)) {
        *w = u64::from_le_bytes(chunk.try_into().unwrap_or_default());
    }
    let byte = |k: usize| ((words[k / 8] >> (8 * (k % 8))) & 0xff) as usize;
    if BPP == 1 {
        return (0..8).fold(0, |m, j| m | t[0][byte(j)]);
    }
    // Channel by channel, stopping as soon as no pixel of the block is left in any
    // class: most background fails on its first channel already.
    let mut m = [0u32; 8];
    let mut any = 0;
    for (j, v) in m.iter_mut().enumerate() {
        *v = t[0][byte(3 * j)];
        any |= *v;
    }
    for c in 1..3 {
        if any == 0 {
            return 0;
        }
        any = 0;
        for (j, v) in m.iter_mut().enumerate() {
            *v &= t[c][byte(3 * j + c)];
            any |= *v;
        }
    }
    any
}

fn find(parent: &mut [u32], mut i: u32) -> u32 {
    while parent[i as usize] != i {
        let up = parent[parent[i as usize] as usize];
        parent[i as usize] = up; // path halving
        i = up;
    }
    i
}

fn union(parent: &mut [u32], a: u32, b: u32) {
    let (ra, rb) = (find(parent, a), find(parent, b));
    if ra != rb {
        // the older run stays the root: regions then come out in scan order
        let (lo, hi) = if ra < rb { (ra, rb) } else { (rb, ra) };
        parent[hi as usize] = lo;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// The refinement as first written, pixel by pixel in floating point.
    fn reference(img: &ImageView, m: &mut Marker) {
        let bpp = img.layout().bytes_per_pixel();
        let (w, h) = (img.width() as i64, img.height() as i64);
        let (x0, y0, x1, y1) = (i64::from(m.min.0), i64::from(m.min.1), i64::from(m.max.0), i64::from(m.max.1));
        let inside = |x: i64, y: i64, g: i64| x >= x0 - g && x <= x1 + g && y >= y0 - g && y <= y1 + g;
        let pixel = |x: i64, y: i64| -> [f64; 3] {
            let p = &img.row(y as usize)[x as usize * bpp..x as usize * bpp + bpp];
            [0, 1, 2].map(|c| f64::from(p[c.min(bpp - 1)]))
        };
        let mut bg = ([0.0; 3], 0.0);
        let mut fg = ([0.0; 3], 0.0);
        for y in (y0 - 2).max(0)..=(y1 + 2).min(h - 1) {
            for x in (x0 - 2).max(0)..=(x1 + 2).min(w - 1) {
                let p = pixel(x, y);
                let acc = if !inside(x, y, 1) {
                    &mut bg
                } else if x > x0 && x < x1 && y > y0 && y < y1 && inside(x, y, 0) {
                    &mut fg
                } else {
                    continue;
                };
                (0..3).for_each(|c| acc.0[c] += p[c]);
                acc.1 += 1.0;
            }
        }
        if bg.1 == 0.0 || fg.1 == 0.0 {
            return;
        }
        let (bg, fg) = (bg.0.map(|v| v / bg.1), fg.0.map(|v| v / fg.1));
        let d = [0, 1, 2].map(|c| fg[c] - bg[c]);
        let dd: f64 = d.iter().map(|v| v * v).sum();
        if dd < 64.0 {
            return;
        }
        let (mut sw, mut sx, mut sy) = (0.0, 0.0, 0.0);
        for y in (y0 - 1).max(0)..=(y1 + 1).min(h - 1) {
            for x in (x0 - 1).max(0)..=(x1 + 1).min(w - 1) {
                let p = pixel(x, y);
                let a = ((0..3).map(|c| (p[c] - bg[c]) * d[c]).sum::<f64>() / dd).clamp(0.0, 1.0);
                sw += a;
                sx += a * x as f64;
                sy += a * y as f64;
            }
        }
        if sw > 0.0 {
            (m.x, m.y) = (sx / sw, sy / sw);
        }
    }

    proptest! {
        #[test]
        fn the_refined_centroid_is_the_plain_weighted_mean(
            seed in any::<u64>(), mono in any::<bool>(), dark in any::<bool>(), w in 1usize..40, h in 1usize..40,
            bx in (0usize..40, 0usize..40), bw in (0usize..12, 0usize..12),
        ) {
            let layout = if mono { Layout::Mono8 } else { Layout::Rgb8 };
            let bpp = layout.bytes_per_pixel();
            let mut state = seed | 1;
            let mut px = vec![0u8; w * h * bpp];
            let (x0, y0) = (bx.0.min(w - 1), bx.1.min(h - 1));
            let (x1, y1) = ((x0 + bw.0).min(w - 1), (y0 + bw.1).min(h - 1));
            for (i, p) in px.iter_mut().enumerate() {
                state ^= state << 13;
                state ^= state >> 7;
                state ^= state << 17;
                let (x, y) = ((i / bpp) % w, i / bpp / w);
                let inside = (x0..=x1).contains(&x) && (y0..=y1).contains(&y);
                // a bright marker on a dark ground, or a dark one on a bright ground
                *p = if inside != dark { 200 } else { 40 } + (state % 40) as u8;
            }
            let img = ImageView::new(&px, w, h, w * bpp, layout).unwrap();
            let m = Marker { class: 0, x: 0.5, y: 0.5, area: 1, min: (x0 as u16, y0 as u16), max: (x1 as u16, y1 as u16) };
            let (mut got, mut want) = (m, m);
            refine(&img, &mut got);
            reference(&img, &mut want);
            // the same sums, added in another order, a row's in single precision
            // (where the CPU has AVX2); a lane left unmasked or channels swapped are far past 1e-5
            prop_assert!((got.x - want.x).abs() < 1e-5 && (got.y - want.y).abs() < 1e-5, "{:?} vs {:?}", got, want);
        }
    }
}
