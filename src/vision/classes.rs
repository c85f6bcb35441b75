//! Colour classes: a threshold box per class, compiled to one lookup table per
//! channel whose entries are bitmasks of the classes that admit that value. A
//! pixel's classes are the AND of its channels' masks: three loads, two ANDs,
//! whatever the number of classes (up to 32).

use super::image::Layout;

pub const MAX_CLASSES: usize = 32;

/// A box in RGB (for mono images only the first range counts).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ColorClass {
    pub name: String,
    pub min: [u8; 3],
    pub max: [u8; 3],
    /// Smallest region, in pixels, that counts as this class's marker.
    pub min_area: u32,
}

impl ColorClass {
    /// The colours both `self` and `other` admit, lowest and highest a channel, if
    /// any: a pixel there counts as whichever of the two classes comes first.
    pub fn shared(&self, other: &ColorClass) -> Option<([u8; 3], [u8; 3])> {
        let lo: [u8; 3] = std::array::from_fn(|c| self.min[c].max(other.min[c]));
        let hi: [u8; 3] = std::array::from_fn(|c| self.max[c].min(other.max[c]));
        (0..3).all(|c| lo[c] <= hi[c]).then_some((lo, hi))
    }
}

#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum ClassError {
    #[error("{0} colour classes; at most {MAX_CLASSES} fit one pass")]
    TooMany(usize),
    #[error("class {name:?}: min {min:?} is above max {max:?} on some channel")]
    Empty { name: String, min: [u8; 3], max: [u8; 3] },
    #[error("no colour classes")]
    None,
}

/// The compiled tables, in the channel order of one pixel layout.
#[derive(Clone, Debug)]
pub struct Lut {
    pub(crate) tables: [[u32; 256]; 3],
    pub(crate) layout: Layout,
    /// Each class's box, lowest and highest byte, in the layout's byte order.
    pub(crate) boxes: Vec<([u8; 3], [u8; 3])>,
}

impl Lut {
    pub fn compile(classes: &[ColorClass], layout: Layout) -> Result<Lut, ClassError> {
        if classes.is_empty() {
            return Err(ClassError::None);
        }
        if classes.len() > MAX_CLASSES {
            return Err(ClassError::TooMany(classes.len()));
        }
        let mut tables = [[0u32; 256]; 3];
        for (k, c) in classes.iter().enumerate() {
            let channels = if layout == Layout::Mono8 { 1 } else { 3 };
            if (0..channels).any(|i| c.min[i] > c.max[i]) {
                return Err(ClassError::Empty { name: c.name.clone(), min: c.min, max: c.max });
            }
            for (slot, table) in tables.iter_mut().enumerate() {
                // bgr8 stores blue first: its first table is the box's blue range.
                let channel = match layout {
                    Layout::Rgb8 => slot,
                    Layout::Bgr8 => 2 - slot,
                    Layout::Mono8 if slot == 0 => 0,
                    Layout::Mono8 => {
                        table.iter_mut().for_each(|m| *m |= 1 << k);
                        continue;
                    }
                };
                for v in c.min[channel]..=c.max[channel] {
                    table[v as usize] |= 1 << k;
                }
            }
        }
        let order = |v: [u8; 3]| if layout == Layout::Bgr8 { [v[2], v[1], v[0]] } else { v };
        let boxes = classes.iter().map(|c| (order(c.min), order(c.max))).collect();
        Ok(Lut { tables, layout, boxes })
    }

    /// The classes pixel `p` (its bytes, in the layout's order) belongs to.
    #[inline(always)]
    pub fn mask(&self, p: &[u8]) -> u32 {
        match self.layout {
            Layout::Mono8 => self.tables[0][p[0] as usize],
            _ => self.tables[0][p[0] as usize] & self.tables[1][p[1] as usize] & self.tables[2][p[2] as usize],
        }
    }
}
