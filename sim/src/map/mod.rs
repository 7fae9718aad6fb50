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
//!
//! This module computes the map; `render` draws it ([`plot_map`]).

mod render;

pub use render::plot_map;

use std::io::Write;
use std::str::FromStr;

use vcc_core::camera::Camera;
use vcc_core::rigs::RigSetup;
use vcc_core::vcc::{Limits, VccModel};
use vcc_core::{Error as CoreError, Vec3};

use crate::error::{Error, Result};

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
