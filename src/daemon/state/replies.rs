//! What `status`, `show` and `set` answer: the daemon's figures as Bottles,
//! and the settings that may change while it runs.

use mimic_protocol::bottle::{Bottle, Value};

use super::{Daemon, Mode};
use crate::daemon::rpc::{ok, pair, text};
use crate::daemon::settings::Space;
use crate::daemon::store::Learnt;

impl Daemon {
    pub(super) fn set(&mut self, key: &str, value: &str) -> Result<(), String> {
        let number = || value.parse::<f64>().ok().filter(|v| v.is_finite() && *v > 0.0).ok_or_else(|| format!("set {key}: {value:?} is not a positive number"));
        // changed on a copy, kept only if every setting still holds
        let mut s = self.settings.clone();
        match key {
            "plan.space" => {
                s.space = match value {
                    "image" => Space::Image,
                    "3d" => Space::ThreeD,
                    _ => return Err(format!("set plan.space: {value:?}; image or 3d")),
                }
            }
            "plan.relax_radius_px" => s.image_cloud.0 = number()?,
            "plan.lattice_px" => s.image_cloud.1 = number()?,
            "plan.relax_radius_m" => s.metric_cloud.0 = number()?,
            "plan.lattice_m" => s.metric_cloud.1 = number()?,
            "plan.lambda" => s.lambda = value.parse::<f64>().ok().filter(|v| v.is_finite() && *v >= 0.0).ok_or("set plan.lambda: a number >= 0")?,
            "plan.stereo_limit_px" => s.stereo_limit_px = number()?,
            "safety.max_speed" => s.limits.max_speed = number()?,
            "arm.time" => s.arm_time = number()?,
            _ => return Err(format!("set: {key:?} cannot be changed while running")),
        }
        if let Err(e) = s.check() {
            return Err(format!("set {key} {value}: {e}"));
        }
        self.settings = s;
        tracing::info!("set {key} {value}");
        Ok(())
    }

    pub(super) fn status(&self, now: f64) -> Bottle {
        let age = |at: Option<f64>| at.map_or(Value::String("never".into()), |t| Value::Int32(((now - t) * 1000.0).round() as i32));
        let mut v = vec![
            pair("state", text(self.mode.name())),
            pair("templates", Value::Int32(self.templates.len() as i32)),
            pair("arm", text(if self.arm_up { self.settings.controller.clone() } else { "not connected".into() })),
            pair("arm_state_age_ms", age(self.arm.map(|a| a.1))),
            pair("pair_age_ms", age(self.latest.map(|l| l.2))),
            pair("space", text(if self.settings.space == Space::Image { "image" } else { "3d" })),
        ];
        if let Mode::Learning { rec, .. } = &self.mode {
            v.push(pair("recorded_frames", Value::Int32(rec.frames() as i32)));
            v.push(pair("demonstrating", text(if rec.moving() { "yes" } else { "not yet" })));
        }
        if let Mode::Moving { mv, next, .. } = &self.mode {
            v.push(pair("waypoint", Value::List(vec![Value::Int32(*next as i32), Value::Int32(mv.path.len() as i32)])));
        }
        if !self.last.is_empty() {
            v.push(pair("last", text(self.last.clone())));
        }
        v.extend(self.io.figures());
        ok(v)
    }
}

pub(super) fn show(t: &Learnt) -> Vec<Value> {
    let lo = |k: usize| t.root.path.iter().map(|p| p[k]).fold(f64::INFINITY, f64::min);
    let hi = |k: usize| t.root.path.iter().map(|p| p[k]).fold(f64::NEG_INFINITY, f64::max);
    vec![
        text(t.name.clone()),
        pair("points", Value::Int32(t.root.path.len() as i32)),
        pair("cell", t.cell.map_or(text("none"), |c| Value::Int32(c as i32))),
        pair("features", Value::List(t.root.features.iter().map(|f| text(f.name.clone())).collect())),
        pair("extent_mm", Value::List((0..3).map(|k| Value::Int32(((hi(k) - lo(k)) * 1000.0).round() as i32)).collect())),
    ]
}
