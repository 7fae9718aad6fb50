//! Drawing of a [`Map`]: cells coloured by class and conditioning (viridis), the traces of the
//! virtual focal plane and of the cameras' views, axes and legend (PNG).

use std::path::Path;

use plotters::prelude::*;
use vcc_core::Vec3;
use vcc_core::camera::Camera;
use vcc_core::rigs::RigSetup;
use vcc_core::vcc::VccModel;

use super::{Cell, CellClass, Map};
use crate::error::Result;
use crate::plot::{Area, DrawResult, Ink, plot_error, render_png};
use crate::plot_common::label_mesh;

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
    use crate::map::MapConfig;
    use vcc_core::rigs::rig_tripod;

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
}
