//! The validity and conditioning map of the visual Jacobian `J_X` over a plane slice of frame 0
//! (the paper's fig. 2b region, for any rig; docs/method.md §2.4, §10).
//!
//! Every cell of a regular grid on the slice is classified exactly as the controller would treat
//! a point there ([`VccModel::jacobian_checked`] with the default [`Limits`]): behind or too close
//! to a real camera (`Z < 0.05` m, left checked first), at or beyond the virtual focal plane
//! (`D <= 0`) or inside its margin (`0 < D < 0.02` m), refused as singular (`cond(J_X) > 1e6`),
//! near-singular (`1e3 < cond <= 1e6`) or valid. Each cell also records whether the point is
//! inside the left and right images, so that [`MapStats`] can report the share of the left
//! camera's view (of this slice) that lies at or beyond the virtual focal plane (docs/method.md §10).
//!
//! Units: m for positions and depths; `cond` is dimensionless (2-norm, `J_X` in px/m).

use std::io::Write;
use std::path::Path;
use std::str::FromStr;

use plotters::prelude::*;
use vcc_core::camera::Camera;
use vcc_core::rigs::RigSetup;
use vcc_core::vcc::{Limits, VccModel};
use vcc_core::{Error as CoreError, Vec3};

use crate::error::{Error, Result};
use crate::plot::{Area, DrawResult, Ink, plot_error, render_png};
use crate::plot_common::label_mesh;

/// A coordinate axis of frame 0.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Axis {
    /// x.
    X,
    /// y.
    Y,
    /// z.
    Z,
}

impl Axis {
    /// The index of the axis (x = 0, y = 1, z = 2).
    pub fn index(self) -> usize {
        match self {
            Axis::X => 0,
            Axis::Y => 1,
            Axis::Z => 2,
        }
    }

    /// The axis name, `x`, `y` or `z`.
    pub fn name(self) -> &'static str {
        match self {
            Axis::X => "x",
            Axis::Y => "y",
            Axis::Z => "z",
        }
    }
}

/// A plane of frame 0 on which one coordinate is constant, e.g. `y = 0` (m).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Slice {
    /// The constant coordinate.
    pub axis: Axis,
    /// Its value, m.
    pub value: f64,
}

impl Default for Slice {
    /// The plane `y = 0`, which contains both camera centres of the built-in rigs.
    fn default() -> Self {
        Self {
            axis: Axis::Y,
            value: 0.0,
        }
    }
}

impl Slice {
    /// The in-plane axes `(horizontal, vertical)` of the map: `y = c` gives `(x, z)`, `x = c`
    /// gives `(y, z)` and `z = c` gives `(x, y)`.
    pub fn in_plane(&self) -> (Axis, Axis) {
        match self.axis {
            Axis::X => (Axis::Y, Axis::Z),
            Axis::Y => (Axis::X, Axis::Z),
            Axis::Z => (Axis::X, Axis::Y),
        }
    }

    /// The frame-0 point with in-plane coordinates `(h, v)`.
    pub fn point(&self, h: f64, v: f64) -> Vec3 {
        let (a, b) = self.in_plane();
        let mut p = Vec3::zeros();
        p[self.axis.index()] = self.value;
        p[a.index()] = h;
        p[b.index()] = v;
        p
    }

    /// The in-plane coordinates `(h, v)` of a frame-0 point (its projection onto the slice).
    pub fn coords(&self, p: &Vec3) -> (f64, f64) {
        let (a, b) = self.in_plane();
        (p[a.index()], p[b.index()])
    }
}

impl std::fmt::Display for Slice {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}={}", self.axis.name(), self.value)
    }
}

impl FromStr for Slice {
    type Err = String;

    /// Parses `x=V`, `y=V` or `z=V` (V in m).
    fn from_str(s: &str) -> std::result::Result<Self, Self::Err> {
        let bad = || format!("expected `x=V`, `y=V` or `z=V` (V in m), got `{s}`");
        let (name, value) = s.split_once('=').ok_or_else(bad)?;
        let axis = match name.trim() {
            "x" | "X" => Axis::X,
            "y" | "Y" => Axis::Y,
            "z" | "Z" => Axis::Z,
            _ => return Err(bad()),
        };
        let value: f64 = value.trim().parse().map_err(|_| bad())?;
        if !value.is_finite() {
            return Err(bad());
        }
        Ok(Self { axis, value })
    }
}

/// What a point of the map is for the controller (docs/method.md §2.4). The checks run in this order,
/// the first that fails decides: left depth, right depth, virtual depth, conditioning.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum CellClass {
    /// Usable: both depths and `D` within their margins, `cond(J_X) <= 1e3`.
    Valid,
    /// Usable but flagged: `1e3 < cond(J_X) <= 1e6` (near the rank-loss plane).
    NearSingular,
    /// Refused: `cond(J_X) > 1e6` or `J_X` numerically singular.
    Singular,
    /// Behind or too close to the left camera: `Z_l < 0.05` m.
    BehindLeft,
    /// Behind or too close to the right camera: `Z_r < 0.05` m.
    BehindRight,
    /// At or beyond the virtual focal plane: `D <= 0` (`u_rv` has a pole at `D = 0`).
    BeyondVirtualPlane,
    /// In front of the virtual focal plane but inside its margin: `0 < D < 0.02` m.
    VirtualMargin,
}

impl CellClass {
    /// Every class, in the order of the legend.
    pub const ALL: [CellClass; 7] = [
        CellClass::Valid,
        CellClass::NearSingular,
        CellClass::Singular,
        CellClass::BehindLeft,
        CellClass::BehindRight,
        CellClass::BeyondVirtualPlane,
        CellClass::VirtualMargin,
    ];

    /// A short machine-readable name (used in the CSV).
    pub fn name(self) -> &'static str {
        match self {
            CellClass::Valid => "valid",
            CellClass::NearSingular => "near_singular",
            CellClass::Singular => "singular",
            CellClass::BehindLeft => "behind_left",
            CellClass::BehindRight => "behind_right",
            CellClass::BeyondVirtualPlane => "beyond_virtual_plane",
            CellClass::VirtualMargin => "virtual_margin",
        }
    }

    /// True for the classes the controller accepts (valid and near-singular).
    pub fn usable(self) -> bool {
        matches!(self, CellClass::Valid | CellClass::NearSingular)
    }
}

/// One classified point.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Cell {
    /// The point, frame 0, m.
    pub p: Vec3,
    /// Its class.
    pub class: CellClass,
    /// Left depth `Z_l`, m.
    pub z_left: f64,
    /// Right depth `Z_r`, m.
    pub z_right: f64,
    /// Virtual depth `D`, m.
    pub d: f64,
    /// `cond(J_X)`: for usable and singular points (infinite if `J_X` is numerically singular);
    /// NaN where the depth checks failed first.
    pub cond: f64,
    /// The point is in front of the left camera and projects inside its image.
    pub in_left_image: bool,
    /// The point is in front of the right camera and projects inside its image.
    pub in_right_image: bool,
}

fn in_image(cam: &Camera, p: &Vec3) -> bool {
    cam.project(p).is_ok_and(|px| cam.in_image(&px, 0.0))
}

/// Classifies one frame-0 point with [`VccModel::jacobian_checked`] (docs/method.md §2.4).
pub fn classify_point(model: &VccModel, p: &Vec3) -> Cell {
    let rig = model.rig();
    let d = model.virtual_depth(p);
    let (class, cond) = match model.jacobian_checked(p) {
        Ok((_, check)) if check.near_singular => (CellClass::NearSingular, check.cond),
        Ok((_, check)) => (CellClass::Valid, check.cond),
        Err(CoreError::BehindCamera { camera: 0, .. }) => (CellClass::BehindLeft, f64::NAN),
        Err(CoreError::BehindCamera { .. }) => (CellClass::BehindRight, f64::NAN),
        Err(CoreError::BeyondVirtualFocalPlane { .. }) if d <= 0.0 => {
            (CellClass::BeyondVirtualPlane, f64::NAN)
        }
        Err(CoreError::BeyondVirtualFocalPlane { .. }) => (CellClass::VirtualMargin, f64::NAN),
        Err(CoreError::IllConditioned { cond }) => (CellClass::Singular, cond),
        Err(_) => (CellClass::Singular, f64::INFINITY),
    };
    Cell {
        p: *p,
        class,
        z_left: rig.left.depth(p),
        z_right: rig.right.depth(p),
        d,
        cond,
        in_left_image: in_image(&rig.left, p),
        in_right_image: in_image(&rig.right, p),
    }
}

/// Settings of a map.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MapConfig {
    /// The plane of frame 0 (default `y = 0`).
    pub slice: Slice,
    /// Range of the horizontal in-plane coordinate, m (`None`: [`default_ranges`]).
    pub h_range: Option<(f64, f64)>,
    /// Range of the vertical in-plane coordinate, m (`None`: [`default_ranges`]).
    pub v_range: Option<(f64, f64)>,
    /// Number of cells along the longer side; the cells are (nearly) square.
    pub res: usize,
}

impl Default for MapConfig {
    /// The plane `y = 0`, automatic ranges, 200 cells along the longer side.
    fn default() -> Self {
        Self {
            slice: Slice::default(),
            h_range: None,
            v_range: None,
            res: 200,
        }
    }
}

/// Largest accepted [`MapConfig::res`].
pub const MAX_RES: usize = 4000;

/// Distance along the view edges used by [`default_ranges`]: `max(2.5 m, 1.5 |c_r - c_l|)`.
fn view_depth(setup: &RigSetup) -> f64 {
    (1.5 * (setup.rig.right.centre - setup.rig.left.centre).norm()).max(2.5)
}

/// The default in-plane ranges `(h, v)` of a slice: the bounding box of both camera centres and
/// of the points at depth `max(2.5 m, 1.5 x baseline)` along the rays through the four image
/// corners and the principal point of each camera, projected onto the slice and padded by 5 %.
pub fn default_ranges(setup: &RigSetup, slice: &Slice) -> ((f64, f64), (f64, f64)) {
    let depth = view_depth(setup);
    let mut pts = Vec::new();
    for cam in [&setup.rig.left, &setup.rig.right] {
        pts.push(cam.centre);
        let (w, h) = (f64::from(cam.width), f64::from(cam.height));
        let k = &cam.intrinsics;
        for (u, v) in [(0.0, 0.0), (w, 0.0), (0.0, h), (w, h), (k.cx, k.cy)] {
            let m = cam.ray(&vcc_core::Vec2::new(u, v));
            pts.push(cam.centre + m * depth);
        }
    }
    let (mut h0, mut h1, mut v0, mut v1) = (
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
    );
    for p in &pts {
        let (h, v) = slice.coords(p);
        h0 = h0.min(h);
        h1 = h1.max(h);
        v0 = v0.min(v);
        v1 = v1.max(v);
    }
    let ph = 0.05 * (h1 - h0).max(0.1);
    let pv = 0.05 * (v1 - v0).max(0.1);
    ((h0 - ph, h1 + ph), (v0 - pv, v1 + pv))
}

/// A classified grid over a slice.
#[derive(Debug, Clone, PartialEq)]
pub struct Map {
    /// The plane.
    pub slice: Slice,
    /// Range of the horizontal in-plane coordinate, m.
    pub h_range: (f64, f64),
    /// Range of the vertical in-plane coordinate, m.
    pub v_range: (f64, f64),
    /// Number of cells along h.
    pub nh: usize,
    /// Number of cells along v.
    pub nv: usize,
    /// The cells, row by row from the lowest v: cell `(i, j)` (h index i, v index j) is
    /// `cells[j * nh + i]`, sampled at its centre.
    pub cells: Vec<Cell>,
    /// The limits used for the classification.
    pub limits: Limits,
}

fn check_range(name: &str, r: (f64, f64)) -> Result<()> {
    if r.0.is_finite() && r.1.is_finite() && r.0 < r.1 {
        Ok(())
    } else {
        Err(Error::invalid(
            name,
            format!("expected finite min < max (m), got {}:{}", r.0, r.1),
        ))
    }
}

impl Map {
    /// Classifies every cell of the grid described by `cfg` on the rig `setup`.
    ///
    /// Errors: [`Error::InvalidField`] for an empty or non-finite range or a resolution outside
    /// `2..=MAX_RES`; [`Error::Core`] if `vcc-core` refuses the rig.
    pub fn compute(setup: &RigSetup, cfg: &MapConfig) -> Result<Map> {
        let model = VccModel::from_setup(setup)?;
        if !(2..=MAX_RES).contains(&cfg.res) {
            return Err(Error::invalid(
                "res",
                format!("expected 2 to {MAX_RES} cells, got {}", cfg.res),
            ));
        }
        if !cfg.slice.value.is_finite() {
            return Err(Error::invalid("slice", "the slice value must be finite"));
        }
        let (dh, dv) = default_ranges(setup, &cfg.slice);
        let (a, b) = cfg.slice.in_plane();
        let h_range = cfg.h_range.unwrap_or(dh);
        let v_range = cfg.v_range.unwrap_or(dv);
        check_range(a.name(), h_range)?;
        check_range(b.name(), v_range)?;
        let (sh, sv) = (h_range.1 - h_range.0, v_range.1 - v_range.0);
        let step = sh.max(sv) / cfg.res as f64;
        let nh = ((sh / step).round() as usize).clamp(1, cfg.res);
        let nv = ((sv / step).round() as usize).clamp(1, cfg.res);
        let mut cells = Vec::with_capacity(nh * nv);
        for j in 0..nv {
            let v = v_range.0 + (j as f64 + 0.5) * sv / nv as f64;
            for i in 0..nh {
                let h = h_range.0 + (i as f64 + 0.5) * sh / nh as f64;
                cells.push(classify_point(&model, &cfg.slice.point(h, v)));
            }
        }
        Ok(Map {
            slice: cfg.slice,
            h_range,
            v_range,
            nh,
            nv,
            cells,
            limits: *model.limits(),
        })
    }

    /// Cell `(i, j)`: h index `i`, v index `j` (from the lowest v).
    pub fn cell(&self, i: usize, j: usize) -> Option<&Cell> {
        if i < self.nh && j < self.nv {
            self.cells.get(j * self.nh + i)
        } else {
            None
        }
    }

    /// Counts and shares over the map.
    pub fn stats(&self) -> MapStats {
        let mut counts = [0usize; 7];
        let mut left_view = 0;
        let mut left_view_d_nonpos = 0;
        let mut both_views = 0;
        let mut both_views_usable = 0;
        let mut conds = Vec::new();
        for c in &self.cells {
            if let Some(k) = CellClass::ALL.iter().position(|x| *x == c.class)
                && let Some(n) = counts.get_mut(k)
            {
                *n += 1;
            }
            if c.in_left_image {
                left_view += 1;
                if c.d <= 0.0 {
                    left_view_d_nonpos += 1;
                }
            }
            if c.in_left_image && c.in_right_image {
                both_views += 1;
                if c.class.usable() {
                    both_views_usable += 1;
                    conds.push(c.cond);
                }
            }
        }
        conds.sort_by(f64::total_cmp);
        let ratio = |a: usize, b: usize| {
            if b > 0 { a as f64 / b as f64 } else { f64::NAN }
        };
        MapStats {
            cells: self.cells.len(),
            counts: CellClass::ALL.into_iter().zip(counts).collect(),
            left_view,
            left_view_d_nonpos,
            left_view_d_nonpos_share: ratio(left_view_d_nonpos, left_view),
            both_views,
            both_views_usable,
            cond_min: conds.first().copied().unwrap_or(f64::NAN),
            cond_median: conds.get(conds.len() / 2).copied().unwrap_or(f64::NAN),
            cond_max: conds.last().copied().unwrap_or(f64::NAN),
        }
    }

    /// Writes one CSV row per cell: `i, j, x_m, y_m, z_m, class, z_left_m, z_right_m, d_m, cond,
    /// in_left_image, in_right_image` (cond empty where it was not computed).
    pub fn write_csv<W: Write>(&self, out: W) -> Result<()> {
        let mut w = csv::Writer::from_writer(out);
        w.write_record([
            "i",
            "j",
            "x_m",
            "y_m",
            "z_m",
            "class",
            "z_left_m",
            "z_right_m",
            "d_m",
            "cond",
            "in_left_image",
            "in_right_image",
        ])?;
        for j in 0..self.nv {
            for i in 0..self.nh {
                let Some(c) = self.cell(i, j) else { continue };
                let cond = if c.cond.is_nan() {
                    String::new()
                } else {
                    format!("{:.6e}", c.cond)
                };
                w.write_record([
                    i.to_string(),
                    j.to_string(),
                    format!("{:.6}", c.p.x),
                    format!("{:.6}", c.p.y),
                    format!("{:.6}", c.p.z),
                    c.class.name().to_owned(),
                    format!("{:.6}", c.z_left),
                    format!("{:.6}", c.z_right),
                    format!("{:.6}", c.d),
                    cond,
                    c.in_left_image.to_string(),
                    c.in_right_image.to_string(),
                ])?;
            }
        }
        w.flush().map_err(csv::Error::from)?;
        Ok(())
    }
}

/// Counts and shares of a [`Map`].
#[derive(Debug, Clone, PartialEq)]
pub struct MapStats {
    /// Number of cells.
    pub cells: usize,
    /// Cells per class, in the order of [`CellClass::ALL`].
    pub counts: Vec<(CellClass, usize)>,
    /// Cells inside the left image (the left camera's view of this slice).
    pub left_view: usize,
    /// Of those, the cells with `D <= 0` (at or beyond the virtual focal plane).
    pub left_view_d_nonpos: usize,
    /// `left_view_d_nonpos / left_view` (NaN if the left view misses the map). It depends on the
    /// slice and its ranges: it is the share of the drawn part of the view.
    pub left_view_d_nonpos_share: f64,
    /// Cells inside both images.
    pub both_views: usize,
    /// Of those, the cells the controller accepts (valid or near-singular).
    pub both_views_usable: usize,
    /// Smallest `cond(J_X)` over the usable cells inside both images.
    pub cond_min: f64,
    /// Median `cond(J_X)` over the usable cells inside both images.
    pub cond_median: f64,
    /// Largest `cond(J_X)` over the usable cells inside both images.
    pub cond_max: f64,
}

impl MapStats {
    /// The number of cells of a class.
    pub fn count(&self, class: CellClass) -> usize {
        self.counts
            .iter()
            .find(|(c, _)| *c == class)
            .map_or(0, |(_, n)| *n)
    }
}

// ---------------------------------------------------------------------------------------------
// Plot

/// Upper end of the colour scale of `cond(J_X)`: the near-singular threshold (docs/method.md §2.4).
const COND_TOP: f64 = 1e3;

/// Viridis, sampled at nine points.
const VIRIDIS: [(u8, u8, u8); 9] = [
    (68, 1, 84),
    (71, 44, 122),
    (59, 81, 139),
    (44, 113, 142),
    (33, 144, 141),
    (39, 173, 129),
    (92, 200, 99),
    (170, 220, 50),
    (253, 231, 37),
];

/// Viridis at `x` in `[0, 1]` (clamped), linearly interpolated.
fn viridis(x: f64) -> RGBColor {
    let x = if x.is_finite() {
        x.clamp(0.0, 1.0)
    } else {
        1.0
    };
    let f = x * (VIRIDIS.len() - 1) as f64;
    let k = (f.floor() as usize).min(VIRIDIS.len() - 2);
    let a = f - k as f64;
    let (c0, c1) = (VIRIDIS[k], VIRIDIS[k + 1]);
    let mix = |p: u8, q: u8| (f64::from(p) + a * (f64::from(q) - f64::from(p))).round() as u8;
    RGBColor(mix(c0.0, c1.0), mix(c0.1, c1.1), mix(c0.2, c1.2))
}

/// Colour of `cond` on the log scale `[1, COND_TOP]`.
fn cond_color(cond: f64) -> RGBColor {
    viridis(cond.max(1.0).log10() / COND_TOP.log10())
}

/// Flat colour of each non-valid class.
fn class_color(class: CellClass) -> RGBColor {
    match class {
        CellClass::Valid => RGBColor(0, 0, 0),
        CellClass::NearSingular => RGBColor(230, 60, 200),
        CellClass::Singular => RGBColor(20, 20, 20),
        CellClass::BehindLeft => RGBColor(150, 150, 150),
        CellClass::BehindRight => RGBColor(195, 195, 195),
        CellClass::BeyondVirtualPlane => RGBColor(245, 170, 160),
        CellClass::VirtualMargin => RGBColor(250, 120, 40),
    }
}

/// Blends a colour towards white (`amount` in `[0, 1]`).
fn fade(c: RGBColor, amount: f64) -> RGBColor {
    let f = |v: u8| (f64::from(v) + amount * (255.0 - f64::from(v))).round() as u8;
    RGBColor(f(c.0), f(c.1), f(c.2))
}

/// How much cells outside the left or right image are faded.
const FADE: f64 = 0.55;

/// The colour of a cell on the map.
fn cell_color(c: &Cell) -> RGBColor {
    let base = match c.class {
        CellClass::Valid => cond_color(c.cond),
        k => class_color(k),
    };
    if c.in_left_image && c.in_right_image {
        base
    } else {
        fade(base, FADE)
    }
}

/// The segment of the line `{(h, v): n.(h, v) = rhs}` inside the rectangle, if any.
fn clip_line(
    n: (f64, f64),
    rhs: f64,
    hr: (f64, f64),
    vr: (f64, f64),
) -> Option<((f64, f64), (f64, f64))> {
    let nn = n.0 * n.0 + n.1 * n.1;
    if !(nn > 1e-18) {
        return None;
    }
    let p0 = (n.0 * rhs / nn, n.1 * rhs / nn);
    let d = (-n.1, n.0);
    let (mut t0, mut t1) = (f64::NEG_INFINITY, f64::INFINITY);
    for (p, dd, (lo, hi)) in [(p0.0, d.0, hr), (p0.1, d.1, vr)] {
        if dd.abs() < 1e-15 {
            if p < lo || p > hi {
                return None;
            }
        } else {
            let (a, b) = ((lo - p) / dd, (hi - p) / dd);
            t0 = t0.max(a.min(b));
            t1 = t1.min(a.max(b));
        }
    }
    (t0 < t1).then_some((
        (p0.0 + t0 * d.0, p0.1 + t0 * d.1),
        (p0.0 + t1 * d.0, p0.1 + t1 * d.1),
    ))
}

/// The trace on the slice of the frame-0 plane `{p: n.p = c}`, clipped to the map.
fn plane_trace(map: &Map, n: &Vec3, c: f64) -> Option<((f64, f64), (f64, f64))> {
    let (a, b) = map.slice.in_plane();
    let k = map.slice.axis.index();
    clip_line(
        (n[a.index()], n[b.index()]),
        c - n[k] * map.slice.value,
        map.h_range,
        map.v_range,
    )
}

/// Keeps the part of a segment where the affine function `f` (evaluated on the slice) is >= 0.
fn keep_front(
    map: &Map,
    seg: ((f64, f64), (f64, f64)),
    f: impl Fn(&Vec3) -> f64,
) -> Option<((f64, f64), (f64, f64))> {
    let (a, b) = seg;
    let fa = f(&map.slice.point(a.0, a.1));
    let fb = f(&map.slice.point(b.0, b.1));
    match (fa >= 0.0, fb >= 0.0) {
        (true, true) => Some(seg),
        (false, false) => None,
        _ => {
            let s = fa / (fa - fb);
            let m = (a.0 + s * (b.0 - a.0), a.1 + s * (b.1 - a.1));
            Some(if fa >= 0.0 { (a, m) } else { (m, b) })
        }
    }
}

/// The traces on the slice of the side planes of a camera's view (image columns 0 and W, rows 0
/// and H), in front of the camera only.
fn view_edges(map: &Map, cam: &Camera) -> Vec<((f64, f64), (f64, f64))> {
    let k = &cam.intrinsics;
    let (w, h) = (f64::from(cam.width), f64::from(cam.height));
    // A pixel column u0 is the plane fx x + s y + (cx - u0) z = 0 in camera coordinates; a row v0
    // is fy y + (cy - v0) z = 0.
    let normals = [
        Vec3::new(k.fx, k.skew, k.cx),
        Vec3::new(k.fx, k.skew, k.cx - w),
        Vec3::new(0.0, k.fy, k.cy),
        Vec3::new(0.0, k.fy, k.cy - h),
    ];
    let mut slice_normal = Vec3::zeros();
    slice_normal[map.slice.axis.index()] = 1.0;
    normals
        .iter()
        .filter_map(|nc| {
            let n = cam.r_c0.transpose() * nc;
            // A side plane within 45 deg of the slice (the rows, on a slice y = c through the
            // camera) cuts it along a line that is no edge of the view as seen on the slice.
            if n.normalize().dot(&slice_normal).abs() > std::f64::consts::FRAC_1_SQRT_2 {
                return None;
            }
            let seg = plane_trace(map, &n, n.dot(&cam.centre))?;
            keep_front(map, seg, |p| cam.depth(p))
        })
        .collect()
}

/// Size of the map image's plot region (the longer side), px.
const MAP_PLOT_PX: f64 = 820.0;
/// Label areas and margin of the map chart, px.
const MAP_LEFT: u32 = 70;
const MAP_BOTTOM: u32 = 50;
const MAP_TOP: u32 = 56;
const MAP_MARGIN: u32 = 12;

/// Plots a map as a PNG: `cond(J_X)` of the usable cells as a colour map on a log scale from 1 to
/// 1e3 (with a colour bar), near-singular, singular and invalid cells in distinct flat colours,
/// cells outside the left or right image faded, the camera centres with their optical axes and
/// view edges (a centre off the slice is projected onto it and drawn as a ring), the virtual
/// focal plane `D = 0` (red) and the rank-loss plane (black, dashed), axes in m. The plot keeps
/// the aspect ratio of the slice; the image is at most about 1240 x 950 px.
pub fn plot_map(path: &Path, map: &Map, setup: &RigSetup) -> Result<()> {
    plot_map_with(path, map, setup, Ink::detect())
}

pub(crate) fn plot_map_with(path: &Path, map: &Map, setup: &RigSetup, ink: Ink) -> Result<()> {
    let model = VccModel::from_setup(setup)?;
    draw_map(path, map, &model, ink).map_err(|e| plot_error(path, &e))
}

fn draw_map(path: &Path, map: &Map, model: &VccModel, ink: Ink) -> DrawResult {
    let (sh, sv) = (map.h_range.1 - map.h_range.0, map.v_range.1 - map.v_range.0);
    let scale = MAP_PLOT_PX / sh.max(sv);
    let (pw, ph) = ((sh * scale).round() as u32, (sv * scale).round() as u32);
    let (left, bottom, top, margin) = (MAP_LEFT, MAP_BOTTOM, MAP_TOP, MAP_MARGIN);
    let legend_w = 330u32;
    let map_w = left + pw + 2 * margin;
    let size = (map_w + legend_w, (top + ph + bottom + 2 * margin).max(560));
    render_png(path, size, |root| {
        draw_map_on(root, map, model, ink, map_w, ph)
    })
}

/// Draws the map (in a column `map_w` px wide whose plot region is `ph` px high) and its legend.
fn draw_map_on(
    root: &Area<'_>,
    map: &Map,
    model: &VccModel,
    ink: Ink,
    map_w: u32,
    ph: u32,
) -> DrawResult {
    let (sh, sv) = (map.h_range.1 - map.h_range.0, map.v_range.1 - map.v_range.0);
    let (left, bottom, top, margin) = (MAP_LEFT, MAP_BOTTOM, MAP_TOP, MAP_MARGIN);
    let (map_col, legend) = root.split_horizontally(map_w);
    // Exactly the plot region's aspect ratio: title, margins, label areas and the region itself.
    let (map_area, _) = map_col.split_vertically(top + ph + bottom + 2 * margin);
    let (title_area, map_area) = map_area.split_vertically(top);
    let (a, b) = map.slice.in_plane();
    let stats = map.stats();
    if ink.text {
        title_area.draw(&Text::new(
            format!(
                "J_X validity and conditioning on the slice {} of frame 0",
                map.slice
            ),
            (i32::try_from(left).unwrap_or(0), 18),
            ink.font(20.0),
        ))?;
    }

    let mut builder = ChartBuilder::on(&map_area);
    builder
        .margin(margin)
        .x_label_area_size(bottom)
        .y_label_area_size(left);
    let mut chart =
        builder.build_cartesian_2d(map.h_range.0..map.h_range.1, map.v_range.0..map.v_range.1)?;
    let (dh, dv) = (sh / map.nh as f64, sv / map.nv as f64);
    chart.draw_series(map.cells.iter().map(|c| {
        let (h, v) = map.slice.coords(&c.p);
        Rectangle::new(
            [(h - 0.5 * dh, v - 0.5 * dv), (h + 0.5 * dh, v + 0.5 * dv)],
            cell_color(c).filled(),
        )
    }))?;
    let mut mesh = chart.configure_mesh();
    mesh.disable_mesh();
    let (x_desc, y_desc) = (format!("{} (m)", a.name()), format!("{} (m)", b.name()));
    label_mesh(&mut mesh, ink, &x_desc, &y_desc, (13.0, 15.0));
    mesh.draw()?;

    let rig = model.rig();
    let seg_points = |s: ((f64, f64), (f64, f64))| vec![s.0, s.1];
    for (cam, color) in [
        (&rig.left, RGBColor(30, 90, 200)),
        (&rig.right, RGBColor(0, 140, 60)),
    ] {
        for s in view_edges(map, cam) {
            chart.draw_series(DashedLineSeries::new(
                seg_points(s),
                5,
                5,
                color.stroke_width(2),
            ))?;
        }
    }
    // Virtual focal plane D = 0: r3 . p = r3 . c_r.
    let r3 = model.r_v0().row(2).transpose();
    if let Some(s) = plane_trace(map, &r3, r3.dot(&rig.right.centre)) {
        chart.draw_series(LineSeries::new(
            seg_points(s),
            RGBColor(220, 20, 20).stroke_width(3),
        ))?;
    }
    // Rank loss: (p - c_l) . ((c_r - c_l) x r2) = 0.
    let r2 = model.r_v0().row(1).transpose();
    let nr = (rig.right.centre - rig.left.centre).cross(&r2);
    if let Some(s) = plane_trace(map, &nr, nr.dot(&rig.left.centre)) {
        chart.draw_series(DashedLineSeries::new(
            seg_points(s),
            10,
            6,
            BLACK.stroke_width(2),
        ))?;
    }
    let axis_len = 0.12 * sh.max(sv);
    for (cam, color, name) in [
        (&rig.left, RGBColor(30, 90, 200), "L"),
        (&rig.right, RGBColor(0, 140, 60), "R"),
    ] {
        let c = map.slice.coords(&cam.centre);
        let tip = map
            .slice
            .coords(&(cam.centre + cam.r_c0.row(2).transpose() * axis_len));
        chart.draw_series(std::iter::once(PathElement::new(
            vec![c, tip],
            color.stroke_width(3),
        )))?;
        // A centre off the slice is drawn at its projection, as a ring.
        let off = (cam.centre[map.slice.axis.index()] - map.slice.value).abs();
        let on_slice = off <= 1e-3 * sh.max(sv);
        let style = if on_slice {
            color.filled()
        } else {
            color.stroke_width(3)
        };
        chart.draw_series(std::iter::once(Circle::new(c, 7, style)))?;
        chart.draw_series(std::iter::once(Circle::new(tip, 3, color.filled())))?;
        if ink.text {
            let label = if on_slice {
                name.to_owned()
            } else {
                format!("{name} ({:.2} m off the slice)", off)
            };
            chart.draw_series(std::iter::once(Text::new(
                label,
                (c.0 + 0.012 * sh, c.1 + 0.012 * sv),
                ink.font(16.0).color(&color),
            )))?;
        }
    }

    // Colour bar and legend.
    let (bar_area, rest) = legend.split_vertically(top + 300);
    let mut bb = ChartBuilder::on(&bar_area);
    bb.margin_top(top + margin)
        .margin_bottom(16)
        .margin_left(16)
        .margin_right(210)
        .y_label_area_size(if ink.text { 50 } else { 0 });
    let mut bar = bb.build_cartesian_2d(0f64..1f64, (1f64..COND_TOP).log_scale())?;
    let steps = 120;
    bar.draw_series((0..steps).map(|k| {
        let e0 = 3.0 * k as f64 / steps as f64;
        let e1 = 3.0 * (k + 1) as f64 / steps as f64;
        Rectangle::new(
            [(0.0, 10f64.powf(e0)), (1.0, 10f64.powf(e1))],
            viridis((e0 + e1) / 6.0).filled(),
        )
    }))?;
    let fmt = |v: &f64| format!("{v:.0}");
    let mut bm = bar.configure_mesh();
    bm.disable_mesh().disable_x_axis();
    if ink.text {
        bm.y_labels(4)
            .y_label_formatter(&fmt)
            .y_desc("cond(J_X), valid")
            .label_style(ink.font(13.0))
            .axis_desc_style(ink.font(14.0));
    } else {
        bm.y_labels(0).label_style(ink.font(13.0));
    }
    bm.draw()?;

    if ink.text {
        let x0 = 16;
        let mut y = 6;
        let sw = 22;
        let entry = |y: i32, color: RGBColor, text: String| -> DrawResult {
            rest.draw(&Rectangle::new(
                [(x0, y), (x0 + sw, y + 14)],
                color.filled(),
            ))?;
            rest.draw(&Rectangle::new(
                [(x0, y), (x0 + sw, y + 14)],
                RGBColor(120, 120, 120),
            ))?;
            rest.draw(&Text::new(text, (x0 + sw + 8, y), ink.font(13.0)))?;
            Ok(())
        };
        let pct = |k: CellClass| 100.0 * stats.count(k) as f64 / stats.cells.max(1) as f64;
        let lim = &map.limits;
        let labels = [
            (
                CellClass::NearSingular,
                format!("near-singular, cond > {:.0e}", lim.warn_cond),
            ),
            (
                CellClass::Singular,
                format!("refused, cond > {:.0e}", lim.max_cond),
            ),
            (
                CellClass::BehindLeft,
                format!("behind left camera, Z_l < {} m", lim.min_depth),
            ),
            (
                CellClass::BehindRight,
                format!("behind right camera, Z_r < {} m", lim.min_depth),
            ),
            (
                CellClass::BeyondVirtualPlane,
                "beyond virtual focal plane, D <= 0".to_owned(),
            ),
            (
                CellClass::VirtualMargin,
                format!("virtual-plane margin, D < {} m", lim.min_virtual_depth),
            ),
        ];
        for (k, text) in labels {
            entry(y, class_color(k), format!("{text} ({:.1} %)", pct(k)))?;
            y += 22;
        }
        entry(
            y,
            fade(cond_color(10.0), FADE),
            "faded: outside the left or right image".to_owned(),
        )?;
        y += 30;
        let line = |y: i32, color: RGBColor, w: u32, text: &str| -> DrawResult {
            rest.draw(&PathElement::new(
                vec![(x0, y + 7), (x0 + sw, y + 7)],
                color.stroke_width(w),
            ))?;
            rest.draw(&Text::new(
                text.to_owned(),
                (x0 + sw + 8, y),
                ink.font(13.0),
            ))?;
            Ok(())
        };
        line(y, RGBColor(220, 20, 20), 3, "virtual focal plane D = 0")?;
        y += 22;
        line(y, BLACK, 2, "rank-loss plane (dashed)")?;
        y += 22;
        line(
            y,
            RGBColor(30, 90, 200),
            3,
            "left camera L: axis, view (dashed)",
        )?;
        y += 22;
        line(
            y,
            RGBColor(0, 140, 60),
            3,
            "right camera R: axis, view (dashed)",
        )?;
        y += 34;
        let share = stats.left_view_d_nonpos_share;
        for text in [
            format!("left view with D <= 0: {:.1} %", 100.0 * share),
            format!(
                "in both views: {:.1} % usable",
                100.0 * stats.both_views_usable as f64 / stats.both_views.max(1) as f64
            ),
            format!(
                "cond there: min {:.1}, median {:.1}, max {:.3e}",
                stats.cond_min, stats.cond_median, stats.cond_max
            ),
            format!("grid {} x {}", map.nh, map.nv),
        ] {
            rest.draw(&Text::new(text, (x0, y), ink.font(13.0)))?;
            y += 20;
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use vcc_core::rigs::{rig_a, rig_o, rig_tripod};

    #[test]
    fn slices_parse_and_round_trip() {
        let s: Slice = "y=0".parse().unwrap();
        assert_eq!(s, Slice::default());
        let s: Slice = "x = -0.5".parse().unwrap();
        assert_eq!(s.axis, Axis::X);
        assert_eq!(s.value, -0.5);
        assert_eq!(s.point(1.0, 2.0), Vec3::new(-0.5, 1.0, 2.0));
        assert_eq!(s.coords(&Vec3::new(9.0, 1.0, 2.0)), (1.0, 2.0));
        for bad in ["y", "w=0", "y=abc", "y=inf", "=1"] {
            assert!(bad.parse::<Slice>().is_err(), "{bad}");
        }
    }

    #[test]
    fn hand_picked_points_on_rig_o() {
        let s = rig_o().unwrap();
        let m = VccModel::from_setup(&s).unwrap();
        // Beyond the virtual focal plane x = 1.5, in front of both cameras and in the left image.
        let c = classify_point(&m, &Vec3::new(1.6, 0.0, 2.0));
        assert!(c.d < 0.0 && c.z_left > 0.05 && c.z_right > 0.05);
        assert!(c.in_left_image);
        assert_eq!(c.class, CellClass::BeyondVirtualPlane);
        // Inside the 0.02 m margin.
        let c = classify_point(&m, &Vec3::new(1.49, 0.0, 0.5));
        assert_eq!(c.class, CellClass::VirtualMargin);
        // Behind the left camera (z < -1.5), but in front of the virtual plane.
        let c = classify_point(&m, &Vec3::new(0.0, 0.0, -1.6));
        assert!(c.z_left < 0.0 && c.d > 0.0);
        assert_eq!(c.class, CellClass::BehindLeft);
        // Valid at the paper goal: cond as computed by jacobian_checked.
        let p = Vec3::new(-0.0353553391, 0.1, 0.3181980515);
        let c = classify_point(&m, &p);
        let (_, check) = m.jacobian_checked(&p).unwrap();
        assert_eq!(c.class, CellClass::Valid);
        assert_eq!(c.cond, check.cond);
        assert!(c.cond > 1.0 && c.cond < 2.0, "{}", c.cond);
        assert!(c.in_left_image && c.in_right_image);
        // On the rank-loss line through both centres (in the plane y = 0): singular.
        let p = Vec3::new(0.3, 0.0, -1.2);
        let c = classify_point(&m, &p);
        assert!(m.determinant(&p).abs() < 1e-6, "{}", m.determinant(&p));
        assert_eq!(c.class, CellClass::Singular);
        assert!(!c.in_left_image);
    }

    #[test]
    fn map_cells_match_classify_point() {
        let s = rig_o().unwrap();
        let m = VccModel::from_setup(&s).unwrap();
        let map = Map::compute(
            &s,
            &MapConfig {
                res: 40,
                ..MapConfig::default()
            },
        )
        .unwrap();
        assert_eq!(map.nh.max(map.nv), 40);
        assert_eq!(map.cells.len(), map.nh * map.nv);
        let c = map.cell(3, 7).unwrap();
        assert_eq!(*c, classify_point(&m, &c.p));
        assert!(map.cell(map.nh, 0).is_none());
        let st = map.stats();
        assert_eq!(st.counts.iter().map(|(_, n)| n).sum::<usize>(), st.cells);
        // The default ranges contain both camera centres.
        for cam in [&s.rig.left, &s.rig.right] {
            let (h, v) = map.slice.coords(&cam.centre);
            assert!(h > map.h_range.0 && h < map.h_range.1);
            assert!(v > map.v_range.0 && v < map.v_range.1);
        }
    }

    fn share(setup: &RigSetup) -> f64 {
        let map = Map::compute(setup, &MapConfig::default()).unwrap();
        map.stats().left_view_d_nonpos_share
    }

    #[test]
    fn tripod_loses_more_of_the_left_view_to_d_nonpos_than_rig_o() {
        let o = share(&rig_o().unwrap());
        let a = share(&rig_a().unwrap());
        let t = share(&rig_tripod().unwrap());
        // Measured with the default slice y = 0, ranges and resolution: o 0.036, a 0.113,
        // tripod 0.314. On the tripod the virtual focal plane x = 0.30 m runs through the middle
        // of the left view; on rig O it is 1.5 m to the side and cuts only the far corner.
        assert!(o > 0.02 && o < 0.06, "o {o}");
        assert!(a > 0.08 && a < 0.15, "a {a}");
        assert!(t > 0.25 && t < 0.40, "tripod {t}");
        assert!(t > 5.0 * o, "o {o}, a {a}, tripod {t}");
    }

    #[test]
    fn bad_configs_are_refused() {
        let s = rig_o().unwrap();
        for cfg in [
            MapConfig {
                res: 1,
                ..MapConfig::default()
            },
            MapConfig {
                h_range: Some((1.0, 1.0)),
                ..MapConfig::default()
            },
            MapConfig {
                v_range: Some((0.0, f64::NAN)),
                ..MapConfig::default()
            },
        ] {
            assert!(matches!(
                Map::compute(&s, &cfg),
                Err(Error::InvalidField { .. })
            ));
        }
    }

    #[test]
    fn clip_line_cuts_the_rectangle() {
        // x + z = 1 in [0,2]x[0,2]: from (1,0)... to (0,1).
        let (a, b) = clip_line((1.0, 1.0), 1.0, (0.0, 2.0), (0.0, 2.0)).unwrap();
        let mut e = [a, b];
        e.sort_by(|p, q| p.0.total_cmp(&q.0));
        assert!((e[0].0 - 0.0).abs() < 1e-12 && (e[0].1 - 1.0).abs() < 1e-12);
        assert!((e[1].0 - 1.0).abs() < 1e-12 && (e[1].1 - 0.0).abs() < 1e-12);
        assert!(clip_line((1.0, 0.0), 5.0, (0.0, 2.0), (0.0, 2.0)).is_none());
        assert!(clip_line((0.0, 0.0), 0.0, (0.0, 2.0), (0.0, 2.0)).is_none());
    }

    #[test]
    fn maps_plot_with_and_without_text() {
        let s = rig_tripod().unwrap();
        let map = Map::compute(
            &s,
            &MapConfig {
                res: 60,
                ..MapConfig::default()
            },
        )
        .unwrap();
        for text in [false, true] {
            if text && crate::plot::font_path().is_none() {
                continue;
            }
            let p = std::env::temp_dir().join(format!("vcc-map-{}-{text}.png", std::process::id()));
            plot_map_with(&p, &map, &s, Ink::new(text)).unwrap();
            let bytes = std::fs::read(&p).unwrap();
            assert!(bytes.starts_with(b"\x89PNG\r\n\x1a\n"));
            assert!(
                bytes.len() > 1000 && bytes.len() < 200_000,
                "{}",
                bytes.len()
            );
            std::fs::remove_file(&p).unwrap();
        }
    }

    #[test]
    fn csv_has_one_row_per_cell() {
        let s = rig_a().unwrap();
        let map = Map::compute(
            &s,
            &MapConfig {
                res: 10,
                ..MapConfig::default()
            },
        )
        .unwrap();
        let mut buf = Vec::new();
        map.write_csv(&mut buf).unwrap();
        let text = String::from_utf8(buf).unwrap();
        assert_eq!(text.lines().count(), map.cells.len() + 1);
        assert!(text.starts_with("i,j,x_m,y_m,z_m,class,"));
    }
}
