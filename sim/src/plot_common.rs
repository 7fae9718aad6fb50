//! Drawing helpers shared by the figures of [`crate::plot`], [`crate::ur5_plot`] and
//! [`crate::map`]: curves against time ([`Curve`], [`Stroke`]), one time-series panel
//! ([`time_panel`]: linear or log y, optional vertical marker, legend) and the axis labelling of a
//! chart with or without text ([`label_mesh`]).
//!
//! Units: time in s; y values in whatever unit the panel's description names.

use plotters::chart::{ChartContext, MeshStyle};
use plotters::coord::ranged1d::{Ranged, ValueFormatter};
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;

use crate::plot::{Area, DrawResult, Ink};

/// Colours of the x, y, z components (red, green, blue).
pub(crate) const XYZ: [RGBColor; 3] = [
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(31, 119, 180),
];

/// How a curve is stroked: solid or dashed, with a line width in px.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Stroke {
    Solid(u32),
    Dashed(u32),
}

/// One curve against time: its times (s), values (one per time; NaN breaks the line), colour,
/// stroke and legend name (empty: no legend entry).
pub(crate) struct Curve<'a> {
    pub t: &'a [f64],
    pub y: Vec<f64>,
    pub name: String,
    pub color: RGBColor,
    pub stroke: Stroke,
}

/// Three curves against `t`, the x, y, z components of `f` of each record (one record per time)
/// in the [`XYZ`] colours, named `names[k]` followed by `suffix`.
pub(crate) fn xyz_curves<'a, R>(
    t: &'a [f64],
    records: &[R],
    f: impl Fn(&R) -> [f64; 3],
    names: [&str; 3],
    suffix: &str,
    stroke: Stroke,
) -> Vec<Curve<'a>> {
    let vals: Vec<[f64; 3]> = records.iter().map(f).collect();
    (0..3)
        .map(|k| Curve {
            t,
            y: vals.iter().map(|v| v[k]).collect(),
            name: format!("{}{suffix}", names[k]),
            color: XYZ[k],
            stroke,
        })
        .collect()
}

/// How a panel's y axis is scaled.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum YScale {
    /// Linear, padded around the finite values, with a zero line when 0 is inside.
    Linear,
    /// Logarithmic over at most nine decades below the top; smaller values are drawn at the
    /// floor.
    Log,
}

/// One time-series panel: caption, y-axis description, y scale, optional vertical marker (s) and
/// its curves.
pub(crate) struct Panel<'a> {
    pub caption: String,
    pub y_desc: String,
    pub scale: YScale,
    pub mark: Option<f64>,
    pub curves: Vec<Curve<'a>>,
}

impl<'a> Panel<'a> {
    /// A linear panel without marker.
    pub fn linear(
        caption: impl Into<String>,
        y_desc: impl Into<String>,
        curves: Vec<Curve<'a>>,
    ) -> Self {
        Self {
            caption: caption.into(),
            y_desc: y_desc.into(),
            scale: YScale::Linear,
            mark: None,
            curves,
        }
    }
}

/// What the panels of one figure have in common: text sizes (px) and point budget.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Look {
    /// Caption text size, px.
    pub caption: f64,
    /// Legend text size, px.
    pub legend: f64,
    /// Largest number of points drawn per curve (about one per horizontal pixel, or more where
    /// the dashes of dashed curves are cut from the points).
    pub max_points: usize,
}

/// Keeps every k-th point of `seg` (and the last one) so that at most about `max` remain.
fn thin(seg: Vec<(f64, f64)>, max: usize) -> Vec<(f64, f64)> {
    if seg.len() <= max.max(2) {
        return seg;
    }
    let k = seg.len().div_ceil(max.max(2));
    let last = seg.last().copied();
    let mut out: Vec<(f64, f64)> = seg.into_iter().step_by(k).collect();
    if let Some(l) = last
        && out.last() != Some(&l)
    {
        out.push(l);
    }
    out
}

/// Splits `(t, y)` into runs of finite points, each thinned to about `max_points` per full
/// series length.
pub(crate) fn segments(t: &[f64], y: &[f64], max_points: usize) -> Vec<Vec<(f64, f64)>> {
    let max_per = |len: usize| (max_points * len).div_ceil(t.len().max(1)).max(2);
    raw_segments(t, y)
        .into_iter()
        .map(|s| {
            let m = max_per(s.len());
            thin(s, m)
        })
        .collect()
}

/// Splits `(t, y)` into runs of finite points.
fn raw_segments(t: &[f64], y: &[f64]) -> Vec<Vec<(f64, f64)>> {
    let mut out: Vec<Vec<(f64, f64)>> = Vec::new();
    let mut cur = Vec::new();
    for (&a, &b) in t.iter().zip(y) {
        if a.is_finite() && b.is_finite() {
            cur.push((a, b));
        } else if !cur.is_empty() {
            out.push(std::mem::take(&mut cur));
        }
    }
    if !cur.is_empty() {
        out.push(cur);
    }
    out
}

/// A polyline as separate two-point lines; `dashed` leaves out every third piece. plotters joins
/// thick polylines with unbounded miters, which shoot far outside the chart at sharp reversals
/// (chattering); separate pieces have no joins.
fn pieces(seg: &[(f64, f64)], style: ShapeStyle, dashed: bool) -> Vec<PathElement<(f64, f64)>> {
    if let [p] = seg {
        return vec![PathElement::new(vec![*p, *p], style)];
    }
    seg.windows(2)
        .enumerate()
        .filter(|(i, _)| !dashed || i % 3 != 2)
        .map(|(_, w)| PathElement::new(w.to_vec(), style))
        .collect()
}

/// A padded linear range covering the finite values (`-1..1` if there are none).
pub(crate) fn linear_range<'a>(values: impl IntoIterator<Item = &'a f64>) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for &v in values {
        if v.is_finite() {
            lo = lo.min(v);
            hi = hi.max(v);
        }
    }
    if !(lo <= hi) {
        return (-1.0, 1.0);
    }
    let span = hi - lo;
    let pad = if span > 0.0 {
        0.06 * span
    } else {
        0.5 * lo.abs().max(1e-9)
    };
    (lo - pad, hi + pad)
}

/// A log range `[floor, top]` covering the positive finite values, with the floor at most nine
/// decades below the top.
pub(crate) fn log_range<'a>(values: impl IntoIterator<Item = &'a f64>) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::INFINITY, 0f64);
    for &v in values {
        if v.is_finite() && v > 0.0 {
            lo = lo.min(v);
            hi = hi.max(v);
        }
    }
    if !(hi > 0.0) {
        return (1e-3, 1.0);
    }
    let lo = lo.max(hi * 1e-9);
    let lo = 10f64.powf(lo.log10().floor());
    let hi = 10f64.powf(hi.log10().ceil());
    if hi > lo { (lo, hi) } else { (lo, lo * 10.0) }
}

/// Labels a chart's axes: with text, the descriptions and the tick labels in `label` px and the
/// descriptions in `desc` px; without, no tick labels at all.
pub(crate) fn label_mesh<X: Ranged, Y: Ranged, DB: DrawingBackend>(
    mesh: &mut MeshStyle<'_, '_, X, Y, DB>,
    ink: Ink,
    x_desc: &str,
    y_desc: &str,
    (label, desc): (f64, f64),
) {
    if ink.text {
        mesh.x_desc(x_desc)
            .y_desc(y_desc)
            .label_style(ink.font(label))
            .axis_desc_style(ink.font(desc));
    } else {
        // ink's family is unregistered here: a label drawn by mistake fails the tests.
        mesh.x_labels(0)
            .y_labels(0)
            .label_style(ink.font(13.0))
            .axis_desc_style(ink.font(13.0));
    }
}

/// Draws one panel of curves against time, from 0 to the latest curve end (s): grid, axis labels,
/// a zero line (linear, when 0 is in range), the dashed marker, the curves and a legend of the
/// named curves in the upper right.
pub(crate) fn time_panel(area: &Area<'_>, ink: Ink, look: Look, p: &Panel<'_>) -> DrawResult {
    let t_end = p
        .curves
        .iter()
        .map(|c| c.t.last().copied().filter(|v| *v > 0.0).unwrap_or(1.0))
        .fold(0f64, f64::max);
    let t_end = if t_end > 0.0 { t_end } else { 1.0 };
    let values = p.curves.iter().flat_map(|c| c.y.iter());
    let mut builder = ChartBuilder::on(area);
    builder.margin(8).margin_right(16);
    match (p.scale, ink.text) {
        (YScale::Linear, true) => builder.x_label_area_size(36).y_label_area_size(74),
        (YScale::Linear, false) => builder.x_label_area_size(6).y_label_area_size(6),
        (YScale::Log, true) => builder.x_label_area_size(38).y_label_area_size(74),
        // Without text the label areas must be absent: a log axis always has tick labels, and
        // plotters draws them (needing a font) whenever a label area exists.
        (YScale::Log, false) => builder.x_label_area_size(0).y_label_area_size(0),
    };
    if ink.text {
        builder.caption(&p.caption, ink.font(look.caption));
    }
    match p.scale {
        YScale::Linear => {
            let (lo, hi) = linear_range(values);
            let chart = builder.build_cartesian_2d(0f64..t_end, lo..hi)?;
            draw_time_panel(chart, ink, look, p, (t_end, lo, hi), None)
        }
        YScale::Log => {
            let (lo, hi) = log_range(values);
            let chart = builder.build_cartesian_2d(0f64..t_end, (lo..hi).log_scale())?;
            let fmt = |v: &f64| format!("{v:.0e}");
            draw_time_panel(chart, ink, look, p, (t_end, lo, hi), Some(&fmt))
        }
    }
}

/// The body of [`time_panel`] on a built chart spanning `0..t_end` by `lo..hi`.
fn draw_time_panel<'a, 'b: 'a, Y: Ranged<ValueType = f64> + ValueFormatter<f64>>(
    mut chart: ChartContext<'a, BitMapBackend<'b>, Cartesian2d<RangedCoordf64, Y>>,
    ink: Ink,
    look: Look,
    p: &Panel<'_>,
    (t_end, lo, hi): (f64, f64, f64),
    y_fmt: Option<&dyn Fn(&f64) -> String>,
) -> DrawResult {
    let log = p.scale == YScale::Log;
    let mut mesh = chart.configure_mesh();
    mesh.light_line_style(RGBColor(235, 235, 235))
        .bold_line_style(RGBColor(210, 210, 210));
    label_mesh(&mut mesh, ink, "t (s)", &p.y_desc, (14.0, 14.0));
    if let Some(fmt) = y_fmt.filter(|_| ink.text) {
        mesh.y_label_formatter(fmt);
    }
    mesh.draw()?;
    if log && !ink.text {
        chart.draw_series(std::iter::once(Rectangle::new(
            [(0.0, hi), (t_end, lo)],
            BLACK.stroke_width(1),
        )))?;
    }
    if !log && lo < 0.0 && hi > 0.0 {
        chart.draw_series(std::iter::once(PathElement::new(
            vec![(0.0, 0.0), (t_end, 0.0)],
            RGBColor(120, 120, 120).stroke_width(1),
        )))?;
    }
    if let Some(tc) = p.mark.filter(|v| v.is_finite() && *v <= t_end) {
        chart.draw_series(DashedLineSeries::new(
            vec![(tc, lo), (tc, hi)],
            6,
            4,
            RGBColor(100, 100, 100).stroke_width(1),
        ))?;
    }
    for c in &p.curves {
        let (width, dashed) = match c.stroke {
            Stroke::Solid(w) => (w, false),
            Stroke::Dashed(w) => (w, true),
        };
        let style = c.color.stroke_width(width);
        let floored: Vec<f64>;
        let y = if log {
            floored =
                c.y.iter()
                    .map(|v| if v.is_finite() { v.max(lo) } else { *v })
                    .collect();
            &floored
        } else {
            &c.y
        };
        for (k, seg) in segments(c.t, y, look.max_points).into_iter().enumerate() {
            let drawn = chart.draw_series(pieces(&seg, style, dashed))?;
            if k == 0 && !c.name.is_empty() {
                drawn
                    .label(c.name.clone())
                    .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 22, y)], style));
            }
        }
    }
    if ink.text && p.curves.iter().any(|c| !c.name.is_empty()) {
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::UpperRight)
            .background_style(WHITE.mix(0.85))
            .border_style(RGBColor(160, 160, 160))
            .label_font(ink.font(look.legend))
            .draw()?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The point budget of the scenario figures.
    const MAX_POINTS: usize = 600;

    #[test]
    fn long_series_are_thinned_but_keep_their_ends() {
        let t: Vec<f64> = (0..4001).map(|k| k as f64 * 1e-3).collect();
        let y: Vec<f64> = t.iter().map(|v| v * v).collect();
        let s = segments(&t, &y, MAX_POINTS);
        assert_eq!(s.len(), 1);
        assert!(s[0].len() <= MAX_POINTS + 1 && s[0].len() > MAX_POINTS / 2);
        assert_eq!(s[0][0], (0.0, 0.0));
        assert_eq!(*s[0].last().unwrap(), (4.0, 16.0));
    }

    #[test]
    fn segments_break_at_nan() {
        let t = [0.0, 1.0, 2.0, 3.0, 4.0];
        let y = [1.0, f64::NAN, 2.0, 3.0, f64::INFINITY];
        assert_eq!(
            segments(&t, &y, MAX_POINTS),
            vec![vec![(0.0, 1.0)], vec![(2.0, 2.0), (3.0, 3.0)]]
        );
    }

    #[test]
    fn log_range_is_bounded_to_nine_decades() {
        let v = [0.0, 1e-20, 3.0, 250.0, f64::NAN];
        assert_eq!(log_range(&v), (1e-7, 1e3));
        assert_eq!(log_range(&[0.0]), (1e-3, 1.0));
    }
}
