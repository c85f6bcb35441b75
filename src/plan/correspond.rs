//! Scene correspondence by descriptor: here a feature's descriptor is its name
//! (a coloured marker or a user's label), so equal names make a control pair.

use super::error::Label;
use super::warp::{Control, Point};

#[derive(Clone, Debug, PartialEq)]
pub struct Feature<const D: usize> {
    pub name: String,
    pub pos: Point<D>,
}

/// The control pairs (template feature -> task feature) of equal names, in the
/// task's order, and the indices of the task features no template feature carries.
pub fn correspond<const D: usize>(template: &[Feature<D>], task: &[Feature<D>]) -> (Vec<Control<D>>, Vec<usize>) {
    let mut controls = Vec::with_capacity(task.len());
    let mut unmatched = Vec::new();
    for (index, f) in task.iter().enumerate() {
        match template.iter().find(|t| t.name == f.name) {
            Some(t) => controls.push(Control { from: t.pos, to: f.pos, label: Label::Feature(f.name.clone()) }),
            None => unmatched.push(index),
        }
    }
    (controls, unmatched)
}
