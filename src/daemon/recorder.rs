//! The recorder: the stereo pairs of one `learn`, cut by the incremental
//! segmenter on the left camera's hand, turned into a [`Learnt`] template when
//! the demonstration ends (or when `stop` ends it). Both cameras' templates
//! come from the same frames, so their paths pair index by index.

use super::scene::SceneReader;
use super::store::Learnt;
use super::tracking::Observation;
use crate::files::Template;
use crate::plan::{Feature, Point, Units};
use crate::vision::demo::{template_from_segment, DemoParams};
use crate::vision::segment::{Segment, Segmenter};
use crate::vision::track::Stamped;

pub struct Recorder {
    pub name: String,
    pub cell: Option<usize>,
    params: DemoParams,
    segmenter: Segmenter,
    left: Vec<Stamped>,
    right: Vec<Stamped>,
    /// The scene as last seen before the hand began to move.
    scene: Option<(Vec<Feature<2>>, Vec<Feature<2>>)>,
    /// Why the scene could not be read, if it never could.
    scene_error: Option<String>,
    pub started_ns: Option<u64>,
}

/// How a recording ended.
pub type Outcome = Result<Learnt, String>;

impl Recorder {
    pub fn new(name: &str, cell: Option<usize>, params: DemoParams) -> Self {
        Recorder {
            name: name.into(),
            cell,
            params,
            segmenter: Segmenter::new(params.segment),
            left: Vec::with_capacity(4096),
            right: Vec::with_capacity(4096),
            scene: None,
            scene_error: None,
            started_ns: None,
        }
    }

    pub fn frames(&self) -> usize {
        self.left.len()
    }

    pub fn moving(&self) -> bool {
        self.segmenter.moving_since().is_some()
    }

    /// One stereo pair; the template when this pair ends the demonstration.
    pub fn push(&mut self, pair: &(Observation, Observation), reader: &SceneReader, limit_px: f64) -> Option<Outcome> {
        self.started_ns.get_or_insert(pair.0.stamp_ns);
        if !self.moving() {
            match reader.features(pair, self.cell) {
                Ok(f) => self.scene = Some(f),
                Err(e) => self.scene_error = Some(e),
            }
        }
        let at = |o: &Observation| Stamped { stamp_ns: o.stamp_ns, point: o.point(0) };
        self.left.push(at(&pair.0));
        self.right.push(at(&pair.1));
        let seg = self.segmenter.push(&at(&pair.0))?;
        Some(self.finish_with(seg, reader, limit_px))
    }

    /// Ends the recording now (`stop`): the demonstration so far, if one began.
    pub fn finish(&mut self, reader: &SceneReader, limit_px: f64) -> Outcome {
        match self.segmenter.finish() {
            Some(seg) => self.finish_with(seg, reader, limit_px),
            None => Err(format!("no demonstration in {} frames: the hand never moved for long enough", self.left.len())),
        }
    }

    fn finish_with(&self, seg: Segment, reader: &SceneReader, limit_px: f64) -> Outcome {
        let Some((lf, rf)) = self.scene.clone() else {
            return Err(self.scene_error.clone().unwrap_or_else(|| "the scene was never seen before the hand moved".into()));
        };
        let left = template_from_segment(&self.name, &self.left, lf, seg, &self.params).map_err(|e| format!("left camera: {e}"))?;
        let right = template_from_segment(&self.name, &self.right, rf, seg, &self.params).map_err(|e| format!("right camera: {e}"))?;
        let to_points = |t: &Template<2>| t.path.iter().map(|p| nalgebra::Point2::new(p.x, p.y)).collect::<Vec<_>>();
        let path = reader
            .stereo
            .triangulate_path(reader.root, &to_points(&left), &to_points(&right), limit_px)
            .map_err(|e| format!("triangulating the demonstration: {e}"))?;
        let features = reader.triangulate(&left.features, &right.features, limit_px)?;
        let root = Template {
            name: self.name.clone(),
            units: Units::M,
            frame: Some("root".into()),
            timing: left.timing.clone(),
            path: path.iter().map(|p| Point::<3>::new(p.x, p.y, p.z)).collect(),
            features,
        };
        let frame = |mut t: Template<2>, side: &str| {
            t.frame = Some(side.into());
            t
        };
        Ok(Learnt { name: self.name.clone(), cell: self.cell, left: frame(left, "left"), right: frame(right, "right"), root })
    }
}
