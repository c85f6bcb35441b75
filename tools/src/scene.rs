//! What the fake stereo camera sees: a scene in the robot's root frame (iCub:
//! x backwards, y right, z up, metres) of coloured spherical markers, boards
//! (a planar 3x3 grid with a marker at each outer corner) and the hand's marker,
//! rendered through two pinhole cameras with the iCub's lens distortion
//! (`k1 k2 p1 p2`, the radial-tangential model of `icubEyes.ini`). Pure: the
//! binary publishes what this renders.
//!
//! The projection is written here, apart from `mimic::vision`, so that a test
//! of mimic's undistortion and triangulation against it checks two codes, not
//! one against itself.

use nalgebra::{Matrix3, Point3, Rotation3, Vector3};

/// One camera's intrinsics, in `icubEyes.ini`'s terms.
#[derive(Clone, Copy, Debug, PartialEq, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Lens {
    pub fx: f64,
    pub fy: f64,
    pub cx: f64,
    pub cy: f64,
    pub k1: f64,
    pub k2: f64,
    pub p1: f64,
    pub p2: f64,
}

impl Lens {
    /// The iCub's left and right cameras at 320x240 (icub-main's icubEyes.ini), scaled
    /// to `width` (640 doubles every figure but the distortion).
    pub fn icub(width: u32) -> (Lens, Lens) {
        let s = f64::from(width) / 320.0;
        let left = Lens { fx: 215.622 * s, fy: 215.056 * s, cx: 163.367 * s, cy: 111.212 * s, k1: -0.367522, k2: 0.132343, p1: -0.000399841, p2: -0.00016906 };
        let right = Lens { fx: 215.483 * s, fy: 214.935 * s, cx: 174.868 * s, cy: 105.63 * s, k1: -0.343166, k2: 0.0987467, p1: -0.00180031, p2: -0.000303536 };
        (left, right)
    }

    /// Where a point in the camera's frame (x right, y down, z forward) lands, in
    /// pixels; `None` behind the camera.
    pub fn project(&self, p: &Vector3<f64>) -> Option<(f64, f64)> {
        if p.z <= 1e-6 {
            return None;
        }
        let (x, y) = (p.x / p.z, p.y / p.z);
        let r2 = x * x + y * y;
        let radial = 1.0 + self.k1 * r2 + self.k2 * r2 * r2;
        let xd = x * radial + 2.0 * self.p1 * x * y + self.p2 * (r2 + 2.0 * x * x);
        let yd = y * radial + self.p1 * (r2 + 2.0 * y * y) + 2.0 * self.p2 * x * y;
        Some((self.fx * xd + self.cx, self.fy * yd + self.cy))
    }
}

/// A camera: its lens and its pose in the root frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Camera {
    pub lens: Lens,
    /// Root from camera: `p_root = r * p_cam + t`.
    pub r: Matrix3<f64>,
    pub t: Vector3<f64>,
}

impl Camera {
    pub fn to_camera(&self, p: &Point3<f64>) -> Vector3<f64> {
        self.r.transpose() * (p.coords - self.t)
    }
}

/// The two cameras of the rig: parallel, `baseline` apart along the left one's x.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Rig {
    pub width: u32,
    pub height: u32,
    pub left: Camera,
    pub right: Camera,
    pub baseline: f64,
}

impl Rig {
    /// The left eye at `eye`, looking at `target`, the right eye `baseline` to its right.
    pub fn looking_at(width: u32, height: u32, eye: Point3<f64>, target: Point3<f64>, baseline: f64) -> Rig {
        let (ll, rl) = Lens::icub(width);
        let z = (target - eye).normalize();
        let x = z.cross(&Vector3::z()).normalize();
        let y = z.cross(&x);
        let r = Matrix3::from_columns(&[x, y, z]);
        let left = Camera { lens: ll, r, t: eye.coords };
        let right = Camera { lens: rl, r, t: eye.coords + x * baseline };
        Rig { width, height, left, right, baseline }
    }

    /// An `icubEyes.ini` with what the rig renders with: both lenses and the
    /// stereo `HN` (a point `X` of the left camera's frame is `R X + T` in the right's).
    pub fn icub_eyes_ini(&self) -> String {
        let lens = |name: &str, l: &Lens| {
            format!(
                "[CAMERA_CALIBRATION_{name}]\nprojection pinhole\nw {}\nh {}\nfx {}\nfy {}\ncx {}\ncy {}\nk1 {}\nk2 {}\np1 {}\np2 {}\n\n",
                self.width, self.height, l.fx, l.fy, l.cx, l.cy, l.k1, l.k2, l.p1, l.p2
            )
        };
        // both cameras share R: X_right = X_left - (baseline, 0, 0)
        format!(
            "// written by mimic-fake-camera --write-calibration: what it renders with\n{}{}[STEREO_DISPARITY]\nHN (1 0 0 {} 0 1 0 0 0 0 1 0 0 0 0 1)\n",
            lens("LEFT", &self.left.lens),
            lens("RIGHT", &self.right.lens),
            -self.baseline
        )
    }

    /// The left camera's frame to the root frame, as `[CAMERA_TO_ROOT] HN (16 numbers)`.
    pub fn camera_to_root_ini(&self) -> String {
        let (r, t) = (&self.left.r, &self.left.t);
        let v = [r[(0, 0)], r[(0, 1)], r[(0, 2)], t.x, r[(1, 0)], r[(1, 1)], r[(1, 2)], t.y, r[(2, 0)], r[(2, 1)], r[(2, 2)], t.z, 0.0, 0.0, 0.0, 1.0];
        let text: Vec<String> = v.iter().map(|x| format!("{x}")).collect();
        format!("// the left camera's frame to the robot's root frame (x back, y right, z up, m)\n[CAMERA_TO_ROOT]\nHN ({})\n", text.join(" "))
    }
}

/// A scene file, version 1 (docs/files.md): the rig, boards, loose markers and
/// an optional scripted demonstration. Every field but `version` has a default.
#[derive(Clone, Debug, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SceneFile {
    pub version: u64,
    #[serde(default = "default_width")]
    pub width: u32,
    #[serde(default = "default_height")]
    pub height: u32,
    /// The left eye in the root frame (m).
    #[serde(default = "default_eye")]
    pub eye: [f64; 3],
    /// The point both cameras look at (m).
    #[serde(default = "default_look_at")]
    pub look_at: [f64; 3],
    #[serde(default = "default_baseline")]
    pub baseline: f64,
    #[serde(default = "default_background")]
    pub background: [u8; 3],
    #[serde(default)]
    pub boards: Vec<NamedBoard>,
    #[serde(default)]
    pub markers: Vec<Marker>,
    #[serde(default)]
    pub demo: Option<Demo>,
    /// A scripted reach for a marker, started by the camera's `reach PERSON`.
    #[serde(default)]
    pub reach: Option<Reach>,
    /// The board the game of `mimic demo` is played on (the demonstration's is
    /// taught on): only one board is in view at a time.
    #[serde(default)]
    pub play: Option<String>,
    /// Forced waypoints of every robot move (root frame, m), for `mimic demo`.
    #[serde(default)]
    pub via: Vec<[f64; 3]>,
    /// The opponent's marks on the play board before the game starts.
    #[serde(default)]
    pub marks: Vec<usize>,
}

fn default_width() -> u32 {
    640
}
fn default_height() -> u32 {
    480
}
fn default_eye() -> [f64; 3] {
    [-0.07, -0.034, 0.32]
}
fn default_look_at() -> [f64; 3] {
    [-0.35, -0.05, 0.0]
}
fn default_baseline() -> f64 {
    0.068
}
fn default_background() -> [u8; 3] {
    [90, 90, 90]
}
fn default_radius() -> f64 {
    0.008
}

#[derive(Clone, Debug, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NamedBoard {
    pub name: String,
    pub center: [f64; 3],
    #[serde(default)]
    pub rotation_deg: [f64; 3],
    pub size: f64,
}

#[derive(Clone, Debug, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Marker {
    pub name: String,
    pub pos: [f64; 3],
    pub color: [u8; 3],
    #[serde(default = "default_radius")]
    pub radius: f64,
}

#[derive(Clone, Debug, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Demo {
    /// `circle`, the one mark there is so far.
    pub mark: String,
    pub cell: usize,
    /// The board it is drawn on; the first when absent.
    #[serde(default)]
    pub board: Option<String>,
}

/// A reach for a marker (the paper's Experiment A: a grasp of a cup).
#[derive(Clone, Debug, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Reach {
    /// Where the hand rests before it moves (m).
    pub from: [f64; 3],
    /// The marker reached for: the hand stops `short` of its centre, on the side it came from.
    pub to: String,
    #[serde(default = "default_short")]
    pub short: f64,
    /// A point the hand must pass (the waypoint patch), half-way in time.
    #[serde(default)]
    pub via: Option<[f64; 3]>,
}

fn default_short() -> f64 {
    0.03
}

impl SceneFile {
    pub fn parse(text: &str) -> Result<SceneFile, String> {
        let s: SceneFile = serde_json::from_str(text).map_err(|e| e.to_string())?;
        if s.version != 1 {
            return Err(format!("version {}: this mimic reads scene files of version 1", s.version));
        }
        if !(1..=mimic_ipc::header::MAX_SIDE).contains(&s.width) || !(1..=mimic_ipc::header::MAX_SIDE).contains(&s.height) {
            return Err(format!("{}x{}: width and height must be 1 to {}", s.width, s.height, mimic_ipc::header::MAX_SIDE));
        }
        let finite = |v: &[f64]| v.iter().all(|x| x.is_finite());
        if !(finite(&s.eye) && finite(&s.look_at) && s.baseline > 0.0 && s.baseline < 1.0) {
            return Err("eye and look_at must be finite, baseline between 0 and 1 m".into());
        }
        for b in &s.boards {
            if !(finite(&b.center) && finite(&b.rotation_deg) && b.size > 0.0 && b.size < 5.0) {
                return Err(format!("board {:?}: a finite centre and rotation, a size between 0 and 5 m", b.name));
            }
        }
        for m in &s.markers {
            if !(finite(&m.pos) && m.radius > 0.0 && m.radius < 1.0) {
                return Err(format!("marker {:?}: a finite position, a radius between 0 and 1 m", m.name));
            }
        }
        if let Some(d) = &s.demo {
            if d.mark != "circle" || d.cell > 8 {
                return Err(format!("demo: mark {:?} in cell {}: the marks are circle, the cells 0 to 8", d.mark, d.cell));
            }
            if s.board_named(d.board.as_deref()).is_none() {
                return Err(format!("demo: no board {:?}", d.board.as_deref().unwrap_or("(the first)")));
            }
        }
        if let Some(r) = &s.reach {
            if !(finite(&r.from) && r.via.as_ref().is_none_or(|v| finite(v)) && r.short >= 0.0 && r.short < 1.0) {
                return Err("reach: a finite from and via, and short between 0 and 1 m".into());
            }
            if !s.markers.iter().any(|m| m.name == r.to) {
                return Err(format!("reach: no marker {:?} to reach for", r.to));
            }
        }
        if let Some(p) = &s.play {
            if s.board_named(Some(p)).is_none() {
                return Err(format!("play: no board {p:?}"));
            }
        }
        if let Some(k) = s.marks.iter().find(|k| **k > 8) {
            return Err(format!("marks: cell {k}: the cells are 0 to 8"));
        }
        if s.via.iter().any(|v| !finite(v)) {
            return Err("via: waypoints must be finite".into());
        }
        Ok(s)
    }

    pub fn rig(&self) -> Rig {
        Rig::looking_at(self.width, self.height, Point3::from(self.eye), Point3::from(self.look_at), self.baseline)
    }

    pub fn board_named(&self, name: Option<&str>) -> Option<Board> {
        let b = match name {
            Some(n) => self.boards.iter().find(|b| b.name == n)?,
            None => self.boards.first()?,
        };
        Some(Board { center: b.center, rotation_deg: b.rotation_deg, size: b.size })
    }

    /// Every board, as a board.
    pub fn all_boards(&self) -> Vec<Board> {
        self.boards.iter().map(|b| Board { center: b.center, rotation_deg: b.rotation_deg, size: b.size }).collect()
    }

    /// What is always in view: every board's corner markers and the loose markers.
    pub fn still(&self) -> Vec<Ball> {
        self.still_of(None)
    }

    /// As [`SceneFile::still`], with only the board named `shown` when one is.
    pub fn still_of(&self, shown: Option<&str>) -> Vec<Ball> {
        let mut balls = Vec::new();
        for b in self.boards.iter().filter(|b| shown.is_none_or(|s| s == b.name)) {
            let board = Board { center: b.center, rotation_deg: b.rotation_deg, size: b.size };
            for (corner, (_, color)) in board.corners().into_iter().zip(CORNERS) {
                balls.push(Ball { center: corner, radius: (b.size * 0.05).max(0.004), color });
            }
        }
        balls.extend(self.markers.iter().map(|m| Ball { center: Point3::from(m.pos), radius: m.radius, color: m.color }));
        balls
    }
}

/// A coloured sphere.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Ball {
    pub center: Point3<f64>,
    pub radius: f64,
    pub color: [u8; 3],
}

/// A planar 3x3 board: its centre, orientation (roll, pitch, yaw in degrees about
/// the root's x, y, z) and side; its plane's local x and y span the grid.
#[derive(Clone, Copy, Debug, PartialEq, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Board {
    pub center: [f64; 3],
    #[serde(default)]
    pub rotation_deg: [f64; 3],
    pub size: f64,
}

impl Board {
    pub fn rotation(&self) -> Rotation3<f64> {
        let [r, p, y] = self.rotation_deg.map(f64::to_radians);
        Rotation3::from_euler_angles(r, p, y)
    }

    /// A point of the board's plane at `(u, v)`, from -0.5 to 0.5 of its side.
    pub fn at(&self, u: f64, v: f64) -> Point3<f64> {
        Point3::from(Vector3::from(self.center) + self.rotation() * Vector3::new(u * self.size, v * self.size, 0.0))
    }

    /// Where `p` is on the board: (u, v) in sides from its centre, and its height
    /// above the plane (m, along the normal).
    pub fn local(&self, p: &Point3<f64>) -> (f64, f64, f64) {
        let d = self.rotation().transpose() * (p - Point3::from(self.center));
        (d.x / self.size, d.y / self.size, d.z)
    }

    /// An opponent's cross in cell `k`: its two diagonals, a point every half millimetre.
    pub fn cross(&self, k: usize) -> Vec<Point3<f64>> {
        let (i, j) = ((k % 3) as f64, (k / 3) as f64);
        let (cu, cv) = ((i - 1.0) / 3.0, (j - 1.0) / 3.0);
        let half = 0.3 / 3.0;
        let n = ((2.0 * half * self.size * 2f64.sqrt()) / 0.0005).ceil() as usize;
        (0..=n)
            .flat_map(|s| {
                let t = -half + 2.0 * half * s as f64 / n as f64;
                [self.at(cu + t, cv + t), self.at(cu + t, cv - t)]
            })
            .collect()
    }

    /// The outer corners, in the order of `CORNERS`.
    pub fn corners(&self) -> [Point3<f64>; 4] {
        [self.at(-0.5, -0.5), self.at(0.5, -0.5), self.at(0.5, 0.5), self.at(-0.5, 0.5)]
    }

    /// The centre of cell `k` (0..9, row by row from the first corner).
    pub fn cell(&self, k: usize) -> Point3<f64> {
        let (i, j) = ((k % 3) as f64, (k / 3) as f64);
        self.at((i - 1.0) / 3.0, (j - 1.0) / 3.0)
    }

    /// The plane's normal.
    pub fn normal(&self) -> Vector3<f64> {
        self.rotation() * Vector3::z()
    }

    /// Whether a pen at `p` writes on the board: within `tol` of its plane and over it.
    pub fn touches(&self, p: &Point3<f64>, tol: f64) -> bool {
        let local = self.rotation().inverse() * (p.coords - Vector3::from(self.center));
        local.z.abs() <= tol && local.x.abs() <= self.size / 2.0 && local.y.abs() <= self.size / 2.0
    }
}

/// The corner markers' colours and names: a board is known by its four.
pub const CORNERS: [(&str, [u8; 3]); 4] = [("red", [220, 40, 40]), ("green", [40, 200, 60]), ("blue", [40, 70, 220]), ("yellow", [230, 210, 40])];
/// The hand marker's colour (magenta).
pub const HAND: [u8; 3] = [220, 40, 220];

/// What one frame shows.
#[derive(Clone, Debug, Default)]
pub struct View {
    pub balls: Vec<Ball>,
    /// Pen strokes already drawn: points in the root frame, drawn as dark dots.
    pub ink: Vec<Point3<f64>>,
}

/// Paints `view` through `camera` into an rgb8 image of `width` x `height` on
/// `background`, back to front; spheres are discs with anti-aliased edges
/// (4x4 samples a pixel), so that their centroids are sub-pixel.
pub fn render(camera: &Camera, width: u32, height: u32, view: &View, background: [u8; 3], px: &mut [u8]) {
    let (w, h) = (width as usize, height as usize);
    // the background: one row pixel by pixel, then whole rows copied (memcpy speed)
    let (row, len) = (w * 3, px.len());
    for p in px[..row.min(len)].chunks_exact_mut(3) {
        p.copy_from_slice(&background);
    }
    for y in 1..h.min(len / row.max(1)) {
        px.copy_within(0..row, y * row);
    }
    for q in &view.ink {
        if let Some((u, v)) = camera.lens.project(&camera.to_camera(q)) {
            let (x, y) = (u.round(), v.round());
            if x >= 0.0 && y >= 0.0 && (x as usize) < w && (y as usize) < h {
                let i = (y as usize * w + x as usize) * 3;
                px[i..i + 3].copy_from_slice(&[30, 30, 30]);
            }
        }
    }
    let mut balls: Vec<(f64, &Ball)> = view.balls.iter().map(|b| (camera.to_camera(&b.center).z, b)).collect();
    balls.sort_by(|a, b| b.0.total_cmp(&a.0));
    for (_, b) in balls {
        disc(camera, w, h, b, px);
    }
}

fn disc(camera: &Camera, w: usize, h: usize, b: &Ball, px: &mut [u8]) {
    let c = camera.to_camera(&b.center);
    let Some((u, v)) = camera.lens.project(&c) else { return };
    // the sphere's apparent radius: a point of its rim, projected through the lens
    let edge = c + Vector3::new(b.radius, 0.0, 0.0);
    let Some((ue, ve)) = camera.lens.project(&edge) else { return };
    let r = ((ue - u).powi(2) + (ve - v).powi(2)).sqrt();
    if !(r.is_finite() && r > 0.3 && r < 500.0) {
        return;
    }
    let (x0, x1) = (((u - r - 1.0).floor().max(0.0)) as usize, ((u + r + 2.0).max(0.0) as usize).min(w));
    let (y0, y1) = (((v - r - 1.0).floor().max(0.0)) as usize, ((v + r + 2.0).max(0.0) as usize).min(h));
    for y in y0..y1 {
        for x in x0..x1 {
            let mut inside = 0u32;
            for sy in 0..4 {
                for sx in 0..4 {
                    let (dx, dy) = (x as f64 - 0.5 + (sx as f64 + 0.5) / 4.0 - u, y as f64 - 0.5 + (sy as f64 + 0.5) / 4.0 - v);
                    inside += u32::from(dx * dx + dy * dy <= r * r);
                }
            }
            if inside == 0 {
                continue;
            }
            let a = f64::from(inside) / 16.0;
            let i = (y * w + x) * 3;
            for k in 0..3 {
                px[i + k] = (f64::from(px[i + k]) * (1.0 - a) + f64::from(b.color[k]) * a).round() as u8;
            }
        }
    }
}

/// A scripted person drawing a circle in cell `cell` of `board`: an approach from
/// the far left above the board, a pause, the circle on the board's plane, and a
/// vertical lift, sampled at `rate` Hz with a human speed profile (minimum jerk
/// per stroke) and `noise` m of deterministic jitter. Returns each frame's hand
/// position and whether the pen is down (on the plane).
pub fn circle_demo(board: &Board, cell: usize, rate: f64, noise: f64) -> Vec<(Point3<f64>, bool)> {
    let centre = board.cell(cell);
    let radius = board.size / 3.0 * 0.3;
    let n = board.normal();
    let (ex, ey) = (board.rotation() * Vector3::x(), board.rotation() * Vector3::y());
    let on = |a: f64| Point3::from(centre.coords + (ex * a.cos() + ey * a.sin()) * radius);
    let start = Point3::from(centre.coords + n * 0.12 + Vector3::new(0.0, -0.25, 0.0));
    let above = Point3::from(on(0.0).coords + n * 0.03);
    let lift = Point3::from(on(std::f64::consts::TAU).coords + n * 0.12);
    let mj = |s: f64| s * s * s * (10.0 - 15.0 * s + 6.0 * s * s);
    let mut out = Vec::new();
    let mut stroke = |seconds: f64, f: &dyn Fn(f64) -> Point3<f64>, down: bool| {
        let frames = (seconds * rate).round().max(1.0) as usize;
        for i in 0..frames {
            out.push((f(mj(i as f64 / (frames - 1).max(1) as f64)), down));
        }
    };
    stroke(0.5, &|_| start, false);
    stroke(1.5, &|s| start + (above - start) * s, false);
    stroke(0.4, &|s| above + (on(0.0) - above) * s, false);
    stroke(0.3, &|_| on(0.0), true);
    stroke(2.0, &|s| on(s * std::f64::consts::TAU), true);
    stroke(1.0, &|s| on(std::f64::consts::TAU) + (lift - on(std::f64::consts::TAU)) * s, false);
    stroke(0.5, &|_| lift, false);
    // jitter of a human hand: a fixed sequence, so that runs repeat
    let mut seed: u64 = 0x9e3779b97f4a7c15;
    let mut rand = || {
        seed ^= seed << 13;
        seed ^= seed >> 7;
        seed ^= seed << 17;
        (seed >> 11) as f64 / (1u64 << 53) as f64 - 0.5
    };
    for (p, down) in &mut out {
        let j = Vector3::new(rand(), rand(), rand()) * (2.0 * noise);
        // pen-down points stay on the plane
        let j = if *down { j - n * n.dot(&j) } else { j };
        *p += j;
    }
    out
}

/// Person `person`'s reach from `from` to `to`, through `via` if given: a
/// rest, the movement along a curved path (lifted, and bowed to one side unless
/// it must pass `via`) with a minimum-jerk speed profile, a rest at the end. Each
/// person has a speed, a curve and a tremor of their own, fixed by the number,
/// so that a set of demonstrations repeats.
pub fn reach_demo(from: Point3<f64>, to: Point3<f64>, via: Option<Point3<f64>>, person: u32, rate: f64) -> Vec<Point3<f64>> {
    // low-discrepancy draws in [0, 1): people spread evenly over the ranges
    let draw = |k: f64| (f64::from(person) * k + 0.5 * k).fract();
    let seconds = 1.2 + 1.0 * draw(0.618_033_988_75);
    let lift = 0.03 + 0.015 * draw(0.414_213_562_37);
    let bow = 0.012 * (2.0 * draw(0.732_050_807_57) - 1.0);
    let tremor = 0.0003 + 0.0007 * draw(0.236_067_977_5);
    let chord = to - from;
    let side = Vector3::z().cross(&chord).try_normalize(1e-9).unwrap_or_else(Vector3::y);
    let at = |s: f64| -> Point3<f64> {
        let hump = 4.0 * s * (1.0 - s);
        match via {
            // a smooth curve through via at s = 1/2
            Some(v) => {
                let c = v.coords * 2.0 - (from.coords + to.coords) * 0.5;
                Point3::from(from.coords * (1.0 - s) * (1.0 - s) + c * 2.0 * s * (1.0 - s) + to.coords * s * s)
            }
            None => from + chord * s + (Vector3::z() * lift + side * bow) * hump,
        }
    };
    let mj = |s: f64| s * s * s * (10.0 - 15.0 * s + 6.0 * s * s);
    let moving = (seconds * rate).round().max(2.0) as usize;
    let rest = (0.6 * rate).round().max(1.0) as usize;
    let mut out: Vec<Point3<f64>> = std::iter::repeat_n(from, rest).collect();
    out.extend((0..moving).map(|i| at(mj(i as f64 / (moving - 1) as f64))));
    out.extend(std::iter::repeat_n(to, rest));
    // a tremor is slow and smooth (a few hertz), not noise from frame to frame: at
    // rest it stays under the speed that counts as moving
    let mut seed = 0x9e37_79b9_7f4a_7c15u64 ^ u64::from(person).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    let mut rand = || {
        seed ^= seed << 13;
        seed ^= seed >> 7;
        seed ^= seed << 17;
        (seed >> 11) as f64 / (1u64 << 53) as f64
    };
    let phases: [f64; 6] = std::array::from_fn(|_| rand() * std::f64::consts::TAU);
    for (i, p) in out.iter_mut().enumerate() {
        let t = i as f64 / rate;
        let wave = |a: usize| 0.6 * (1.3 * std::f64::consts::TAU * t + phases[a]).sin() + 0.4 * (2.1 * std::f64::consts::TAU * t + phases[a + 3]).sin();
        *p += Vector3::new(wave(0), wave(1), wave(2)) * tremor;
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_lens_is_the_icub_model_and_the_rig_looks_where_it_is_told() {
        let rig = Rig::looking_at(640, 480, Point3::new(-0.07, -0.034, 0.32), Point3::new(-0.4, 0.0, 0.0), 0.068);
        let target = Point3::new(-0.4, -0.034, 0.0);
        let (u, v) = rig.left.lens.project(&rig.left.to_camera(&target)).expect("in front");
        assert!((u - rig.left.lens.cx).abs() < 40.0 && (v - rig.left.lens.cy).abs() < 60.0, "{u} {v}");
        // the right camera sees the same point further left
        let (ur, _) = rig.right.lens.project(&rig.right.to_camera(&target)).expect("in front");
        assert!(ur - rig.right.lens.cx < u - rig.left.lens.cx);
        assert!(rig.left.lens.project(&Vector3::new(0.0, 0.0, -1.0)).is_none(), "behind is not seen");
    }

    #[test]
    fn a_board_has_its_corners_and_cells_on_its_plane() {
        let b = Board { center: [-0.3, -0.1, 0.0], rotation_deg: [0.0, 0.0, 30.0], size: 0.15 };
        let c = b.corners();
        assert!(((c[0] - c[2]).norm() - 0.15 * 2f64.sqrt()).abs() < 1e-12);
        assert!((b.cell(4) - Point3::new(-0.3, -0.1, 0.0)).norm() < 1e-12);
        let demo = circle_demo(&b, 4, 20.0, 0.001);
        let down: Vec<&Point3<f64>> = demo.iter().filter(|d| d.1).map(|d| &d.0).collect();
        assert!(down.len() > 30);
        assert!(down.iter().all(|p| p.z.abs() < 1e-12), "the pen stays on the plane");
        assert!(down.iter().all(|p| (*p - b.cell(4)).norm() < 0.15 / 6.0), "the circle stays in its cell");
    }
}
