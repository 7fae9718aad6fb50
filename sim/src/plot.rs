//! PNG plots of servo runs: one run in the style of the paper's figs 3 and 4 ([`plot_run`]) and a
//! comparison of several methods ([`plot_comparison`]).
//!
//! Drawing uses `plotters` with its bitmap backend and pure-Rust text rendering (`ab_glyph`). No
//! font is built in: the first plot loads a TrueType font at run time, from the file named by the
//! environment variable [`FONT_ENV`] if set, else from the first of [`FONT_PATHS`] that exists.
//! If no font can be loaded (or `VCC_PLOT_FONT=none`), the plots are still drawn, without any
//! text: no titles, tick labels or legends, only the curves, axes and grid.
//!
//! Units: time in s, pixels in px, angles in rad (visual error, angular velocity) or deg
//! (Cartesian orientation error), positions in m or mm as labelled.

use std::error::Error as StdError;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::register_font;
use vcc_core::rigs::RigSetup;
use vcc_core::so3::log;
use vcc_core::{Vec3, Vec6};

use crate::error::{Error, Result};
use crate::plot_common::{Curve, Look, Panel, Stroke, YScale, time_panel, xyz_curves};
use crate::scenario::{Run, Sample};

/// Environment variable naming the TrueType font file for plot text; `none` disables text.
pub const FONT_ENV: &str = "VCC_PLOT_FONT";

/// Where a sans-serif TrueType font is looked for when [`FONT_ENV`] is not set (or does not load).
pub const FONT_PATHS: &[&str] = &[
    "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf",
    "/usr/share/fonts/TTF/DejaVuSans.ttf",
    "/usr/share/fonts/dejavu/DejaVuSans.ttf",
    "/usr/share/fonts/dejavu-sans-fonts/DejaVuSans.ttf",
    "/usr/share/fonts/truetype/liberation/LiberationSans-Regular.ttf",
    "/usr/share/fonts/liberation-sans/LiberationSans-Regular.ttf",
    "/usr/share/fonts/truetype/freefont/FreeSans.ttf",
    "/usr/share/fonts/truetype/noto/NotoSans-Regular.ttf",
    "/usr/share/fonts/noto/NotoSans-Regular.ttf",
    "/usr/local/share/fonts/DejaVuSans.ttf",
    "/System/Library/Fonts/Supplemental/Arial.ttf",
    "/Library/Fonts/Arial.ttf",
    "C:\\Windows\\Fonts\\arial.ttf",
];

/// The family name under which the loaded font is registered with plotters.
const FAMILY: &str = "sans-serif";
/// A family that is never registered: used when text is off, so that any text drawn by mistake
/// fails loudly in the tests instead of passing unnoticed.
const NO_FAMILY: &str = "vcc-no-font";

static FONT: OnceLock<Option<PathBuf>> = OnceLock::new();

/// The font file that plots use for their text, loading it on the first call; `None` if no font
/// could be loaded (plots are then drawn without text).
pub fn font_path() -> Option<&'static Path> {
    FONT.get_or_init(load_font).as_deref()
}

fn load_font() -> Option<PathBuf> {
    let mut candidates: Vec<PathBuf> = Vec::new();
    if let Some(v) = std::env::var_os(FONT_ENV) {
        if v == "none" {
            return None;
        }
        candidates.push(PathBuf::from(v));
    }
    candidates.extend(FONT_PATHS.iter().map(PathBuf::from));
    for path in candidates {
        let Ok(bytes) = std::fs::read(&path) else {
            continue;
        };
        // plotters keeps a `'static` reference to the font data; this happens once per process.
        let bytes: &'static [u8] = Box::leak(bytes.into_boxed_slice());
        if register_font(FAMILY, FontStyle::Normal, bytes).is_ok() {
            return Some(path);
        }
    }
    None
}

/// Text settings of one drawing: with or without text, and the font family to use.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Ink {
    /// Whether any text is drawn.
    pub text: bool,
    family: &'static str,
}

impl Ink {
    /// Text if a font is available, else none.
    pub fn detect() -> Self {
        Self::new(font_path().is_some())
    }

    /// With (`true`) or without text.
    pub fn new(text: bool) -> Self {
        Self {
            text,
            family: if text { FAMILY } else { NO_FAMILY },
        }
    }

    /// A text style of `size` px in black.
    pub fn font(&self, size: f64) -> TextStyle<'static> {
        FontDesc::new(FontFamily::Name(self.family), size, FontStyle::Normal).color(&BLACK)
    }
}

/// The result type of the drawing code; converted to [`Error::Plot`] at the public boundary.
pub(crate) type DrawResult<T = ()> = std::result::Result<T, Box<dyn StdError>>;

/// Wraps a drawing failure into [`Error::Plot`].
pub(crate) fn plot_error(path: &Path, e: &dyn std::fmt::Display) -> Error {
    Error::Plot {
        path: path.to_path_buf(),
        message: e.to_string(),
    }
}

/// A bitmap drawing area (RGB, in memory).
pub(crate) type Area<'a> = DrawingArea<BitMapBackend<'a>, Shift>;

/// Draws with `draw` on a white in-memory RGB bitmap of `size` px and writes it to `path` as a PNG
/// (8-bit RGB, maximum deflate compression and adaptive filtering: plots stay small).
pub(crate) fn render_png(
    path: &Path,
    size: (u32, u32),
    draw: impl FnOnce(&Area<'_>) -> DrawResult,
) -> DrawResult {
    let mut buf = vec![0u8; size.0 as usize * size.1 as usize * 3];
    {
        let root = BitMapBackend::with_buffer(&mut buf, size).into_drawing_area();
        root.fill(&WHITE)?;
        draw(&root)?;
        root.present()?;
    }
    let file = std::fs::File::create(path)?;
    let mut enc = png::Encoder::new(std::io::BufWriter::new(file), size.0, size.1);
    enc.set_color(png::ColorType::Rgb);
    enc.set_depth(png::BitDepth::Eight);
    enc.set_compression(png::Compression::Best);
    enc.set_adaptive_filter(png::AdaptiveFilterType::Adaptive);
    let mut writer = enc.write_header()?;
    writer.write_image_data(&buf)?;
    writer.finish()?;
    Ok(())
}

/// Ten distinguishable colours (matplotlib's `tab10`).
pub(crate) const PALETTE: [RGBColor; 10] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
    RGBColor(188, 189, 34),
    RGBColor(23, 190, 207),
];

/// Size of the single-run figure, px.
pub const RUN_SIZE: (u32, u32) = (1200, 900);
/// Size of the comparison figure, px.
pub const COMPARISON_SIZE: (u32, u32) = (1200, 800);

/// The look of the scenario figures' panels. At most about one point per horizontal pixel of a
/// panel is drawn: more points only make thick lines ragged.
const LOOK: Look = Look {
    caption: 17.0,
    legend: 13.0,
    max_points: 600,
};

/// One-line summary of a run's outcome.
pub fn outcome_summary(run: &Run) -> String {
    let o = &run.outcome;
    let mut s = match o.convergence_time {
        Some(t) if o.converged => format!("converged at {t:.3} s"),
        _ => "not converged".to_owned(),
    };
    s.push_str(&format!(
        "; final {:.4} mm, {:.4} deg; max cond {:.3}",
        o.final_pos_err * 1e3,
        o.final_ang_err_deg,
        o.max_cond
    ));
    for (on, name) in [
        (o.stuck, "stuck"),
        (o.left_fov, "left the FOV"),
        (o.crossed_virtual_plane, "crossed D = 0"),
        (o.near_singular, "near-singular"),
        (o.diverged, "diverged"),
    ] {
        if on {
            s.push_str("; ");
            s.push_str(name);
        }
    }
    if run.law_errors > 0 {
        s.push_str(&format!("; {} law errors", run.law_errors));
    }
    s
}

/// Plots one run like the paper's figs 3 and 4, as a `1200 x 900` PNG in three rows:
/// 1. the visual error: `X_s(o) - X_sd(o)` (`u_l`, `v_l`, `u_rv`, px) and `log(R_s R_sd^T)`
///    with the triangulated frame (rad);
/// 2. the control input, the object twist in frame 0: `v` (m/s) and `w` (rad/s);
/// 3. the Cartesian errors in the task frame W: `R_0W^T (p - p_d)` (mm) and the orientation error
///    `R_0W^T log(R R_d^T)` by component with its angle (deg).
///
/// A dashed vertical line marks the convergence time. `setup` supplies `R_0W`. Needs the run's
/// samples ([`crate::scenario::RunConfig::record_samples`]); [`Error::InvalidField`] if there are
/// none, [`Error::Plot`] if the file cannot be written.
pub fn plot_run(path: &Path, run: &Run, setup: &RigSetup, title: &str) -> Result<()> {
    plot_run_with(path, run, setup, title, Ink::detect())
}

pub(crate) fn plot_run_with(
    path: &Path,
    run: &Run,
    setup: &RigSetup,
    title: &str,
    ink: Ink,
) -> Result<()> {
    if run.samples.is_empty() {
        return Err(Error::invalid(
            "run.samples",
            "the run has no recorded samples (enable record_samples)",
        ));
    }
    draw_run(path, run, setup, title, ink).map_err(|e| plot_error(path, &e))
}

fn draw_run(path: &Path, run: &Run, setup: &RigSetup, title: &str, ink: Ink) -> DrawResult {
    let s = &run.samples;
    let t: Vec<f64> = s.iter().map(|x| x.t).collect();
    let r_w0 = setup.world.r.transpose();
    let goal = run.goal;
    let comp = |f: &dyn Fn(&Sample) -> Vec3, names: [&str; 3]| {
        xyz_curves(&t, s, |x| f(x).into(), names, "", Stroke::Solid(2))
    };
    // Three components of a six-vector, from `offset`.
    let half = |get: fn(&Sample) -> Vec6, offset: usize, names: [&str; 3]| {
        comp(&|x| get(x).fixed_rows::<3>(offset).into(), names)
    };
    let mut ang = vec![Curve {
        t: &t,
        y: s.iter().map(|x| x.ang_err_deg).collect(),
        name: "angle".to_owned(),
        color: RGBColor(60, 60, 60),
        stroke: Stroke::Solid(4),
    }];
    ang.extend(comp(
        &|x| {
            log(&(x.pose.r * goal.r.transpose()))
                .map(|e| r_w0 * e.map(f64::to_degrees))
                .unwrap_or_else(|_| Vec3::repeat(f64::NAN))
        },
        ["x_W", "y_W", "z_W"],
    ));
    let mark = run
        .outcome
        .convergence_time
        .filter(|_| run.outcome.converged);
    let panels = [
        Panel::linear(
            "(a) visual error X_s(o) - X_sd(o)",
            "px",
            half(|x| x.visual_error, 0, ["u_l", "v_l", "u_rv"]),
        ),
        Panel::linear(
            "(a) visual error log(R_s R_sd^T), triangulated frame",
            "rad",
            half(|x| x.visual_error, 3, ["x", "y", "z"]),
        ),
        Panel::linear(
            "(b) control input v (frame 0)",
            "m/s",
            half(|x| x.twist, 0, ["v_x", "v_y", "v_z"]),
        ),
        Panel::linear(
            "(b) control input w (frame 0)",
            "rad/s",
            half(|x| x.twist, 3, ["w_x", "w_y", "w_z"]),
        ),
        Panel {
            mark,
            ..Panel::linear(
                "(c) position error p - p_d in W",
                "mm",
                comp(&|x| r_w0 * (x.pose.p - goal.p) * 1e3, ["x_W", "y_W", "z_W"]),
            )
        },
        Panel {
            mark,
            ..Panel::linear("(c) orientation error log(R R_d^T) in W", "deg", ang)
        },
    ];
    render_png(path, RUN_SIZE, |root| {
        let (head, body) = root.split_vertically(58);
        if ink.text {
            head.draw(&Text::new(title.to_owned(), (14, 8), ink.font(22.0)))?;
            head.draw(&Text::new(
                format!("{}: {}", run.method.name(), outcome_summary(run)),
                (14, 34),
                ink.font(15.0),
            ))?;
        }
        for (area, p) in body.split_evenly((3, 2)).iter().zip(&panels) {
            time_panel(area, ink, LOOK, p)?;
        }
        Ok(())
    })
}

/// Plots several runs (one colour per method) as a `1200 x 800` PNG: the position error `|p - p_d|`
/// (mm) and the orientation error, the angle of `R R_d^T` (deg), against time (s), both on a log
/// scale, with a legend naming each method and its outcome. Values below `1e-9` of the largest
/// are drawn at that floor. Runs whose curves coincide are drawn with decreasing line widths so
/// that the earlier ones stay visible. Needs recorded samples ([`Error::InvalidField`] otherwise).
pub fn plot_comparison(path: &Path, runs: &[Run], title: &str) -> Result<()> {
    plot_comparison_with(path, runs, title, Ink::detect())
}

pub(crate) fn plot_comparison_with(path: &Path, runs: &[Run], title: &str, ink: Ink) -> Result<()> {
    if runs.is_empty() || runs.iter().any(|r| r.samples.is_empty()) {
        return Err(Error::invalid(
            "runs",
            "no runs, or a run without recorded samples (enable record_samples)",
        ));
    }
    draw_comparison(path, runs, title, ink).map_err(|e| plot_error(path, &e))
}

fn draw_comparison(path: &Path, runs: &[Run], title: &str, ink: Ink) -> DrawResult {
    render_png(path, COMPARISON_SIZE, |root| {
        draw_comparison_on(root, runs, title, ink)
    })
}

fn draw_comparison_on(root: &Area<'_>, runs: &[Run], title: &str, ink: Ink) -> DrawResult {
    let n = runs.len();
    let (head, body) = root.split_vertically(44);
    if ink.text {
        head.draw(&Text::new(title.to_owned(), (14, 10), ink.font(22.0)))?;
    }
    let (plots, legend) = body.split_horizontally(850);
    let rows = plots.split_evenly((2, 1));
    let width = |i: usize| -> u32 {
        // 4 px for the first run down to 1 px for the last.
        if n <= 1 {
            2
        } else {
            4 - (3 * i / (n - 1)) as u32
        }
    };
    let color = |i: usize| PALETTE[i % PALETTE.len()];
    let times: Vec<Vec<f64>> = runs
        .iter()
        .map(|r| r.samples.iter().map(|s| s.t).collect())
        .collect();
    type Getter = fn(&Sample) -> f64;
    let quantities: [(&str, &str, Getter); 2] = [
        ("position error |p - p_d|", "mm", |s| s.pos_err * 1e3),
        ("orientation error, angle of R R_d^T", "deg", |s| {
            s.ang_err_deg
        }),
    ];
    for (area, (caption, unit, get)) in rows.iter().zip(quantities) {
        let curves = runs
            .iter()
            .zip(&times)
            .enumerate()
            .map(|(i, (r, t))| Curve {
                t,
                y: r.samples.iter().map(get).collect(),
                name: String::new(),
                color: color(i),
                stroke: Stroke::Solid(width(i)),
            })
            .collect();
        let panel = Panel {
            scale: YScale::Log,
            ..Panel::linear(caption, format!("{unit} (log scale)"), curves)
        };
        time_panel(area, ink, LOOK, &panel)?;
    }
    if ink.text {
        let x0 = 12;
        let mut y = 60;
        legend.draw(&Text::new("method: outcome", (x0, y - 28), ink.font(15.0)))?;
        for (i, r) in runs.iter().enumerate() {
            legend.draw(&PathElement::new(
                vec![(x0, y + 8), (x0 + 30, y + 8)],
                color(i).stroke_width(width(i).max(2)),
            ))?;
            legend.draw(&Text::new(r.method.name(), (x0 + 40, y), ink.font(14.0)))?;
            let o = &r.outcome;
            let status = match o.convergence_time {
                Some(tc) if o.converged => format!("converged at {tc:.3} s"),
                _ => format!(
                    "not converged ({:.3} mm, {:.2} deg)",
                    o.final_pos_err * 1e3,
                    o.final_ang_err_deg
                ),
            };
            legend.draw(&Text::new(
                status,
                (x0 + 40, y + 17),
                ink.font(12.0).color(&RGBColor(80, 80, 80)),
            ))?;
            y += 44;
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scenario::{RunConfig, paper_poses, run};
    use vcc_core::rigs::rig_o;
    use vcc_core::servo::Method;

    fn short_run(name: &str) -> (RigSetup, Run) {
        let s = rig_o().unwrap();
        let (a, b) = paper_poses(&s);
        let cfg = RunConfig {
            dt: 0.01,
            duration: 2.0,
            ..RunConfig::default()
        };
        let r = run(&s, &s, Method::from_name(name).unwrap(), a, b, &cfg).unwrap();
        (s, r)
    }

    fn temp(name: &str) -> PathBuf {
        std::env::temp_dir().join(format!("vcc-plot-{}-{name}", std::process::id()))
    }

    fn assert_png(path: &Path) {
        let bytes = std::fs::read(path).unwrap();
        assert!(
            bytes.starts_with(b"\x89PNG\r\n\x1a\n"),
            "{}",
            path.display()
        );
        assert!(
            bytes.len() > 1000 && bytes.len() < 200_000,
            "{}",
            bytes.len()
        );
        std::fs::remove_file(path).unwrap();
    }

    #[test]
    fn plots_are_drawn_with_and_without_text() {
        let (s, r) = short_run("vcc_tri_log");
        let (_, c) = short_run("classical");
        for text in [false, true] {
            if text && font_path().is_none() {
                continue;
            }
            let p = temp(&format!("run-{text}.png"));
            plot_run_with(&p, &r, &s, "test run", Ink::new(text)).unwrap();
            assert_png(&p);
            let p = temp(&format!("cmp-{text}.png"));
            plot_comparison_with(&p, &[r.clone(), c.clone()], "test", Ink::new(text)).unwrap();
            assert_png(&p);
        }
    }

    #[test]
    fn a_run_without_samples_is_refused() {
        let (s, mut r) = short_run("vcc_tri_log");
        r.samples.clear();
        let p = temp("empty.png");
        assert!(matches!(
            plot_run(&p, &r, &s, "x"),
            Err(Error::InvalidField { .. })
        ));
        assert!(plot_comparison(&p, &[], "x").is_err());
        assert!(!p.exists());
    }

    #[test]
    fn an_unwritable_path_is_a_plot_error() {
        let (s, r) = short_run("vcc_tri_log");
        let p = std::env::temp_dir()
            .join("vcc-no-such-dir-7d1f")
            .join("x.png");
        assert!(matches!(plot_run(&p, &r, &s, "x"), Err(Error::Plot { .. })));
    }
}
