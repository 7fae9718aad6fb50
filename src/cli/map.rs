//! `vcc map`: the validity and conditioning map of the visual Jacobian `J_X` over a plane slice
//! of frame 0 (docs/method.md §2.4, §10; the paper's fig. 2b region).

use std::io::Write;
use std::path::PathBuf;

use anyhow::Context as _;
use clap::Args;
use vcc_sim::map::{CellClass, Map, MapConfig, Slice};

use super::{Failure, RigArg};

/// Long help of `vcc map`.
pub const LONG_ABOUT: &str = "\
The validity and conditioning map of the visual Jacobian J_X over a plane slice of frame 0 \
(docs/method.md §2.4, §10; the paper's fig. 2b region, for any rig).

Frame and units: everything is in frame 0 (the rig reference), in m. The slice is a plane on \
which one frame-0 coordinate is constant (--slice y=0, the default, contains both camera centres \
of the built-in rigs). The map's axes are the two other coordinates: y=c gives x (horizontal) \
and z (vertical); x=c gives y and z; z=c gives x and y. Their ranges are set with --x, --y, --z \
(min:max in m); by default they cover both camera centres and both views out to max(2.5 m, 1.5 \
baseline), plus 5 %.

Each cell (sampled at its centre; --res cells along the longer side, square cells) is classified \
as the controller would treat a point there, the first failing check deciding: behind or closer \
than 0.05 m to the left camera, then to the right camera (depth Z along that optical axis); at \
or beyond the virtual focal plane (virtual depth D <= 0; u_rv has a pole at D = 0), or inside \
its 0.02 m margin; refused as singular (cond(J_X) > 1e6); near-singular (cond > 1e3); valid. \
cond(J_X) is the 2-norm condition number of the px/m Jacobian.

The summary reports the cells per class, the share of the left camera's view of the slice (cells \
in front of it that project inside its image) with D <= 0 (docs/method.md §10: it depends on the \
slice and its ranges), and cond(J_X) over the usable cells seen by both cameras.

--plot draws cond(J_X) as a colour map (log scale, 1 to 1e3, with a colour bar), the invalid \
classes in flat colours, cells outside either image faded, the cameras (centres, optical axes, \
view edges dashed), the virtual focal plane D = 0 (red) and the rank-loss plane (black dashed: \
det J_X = 0 on the plane through both centres containing the virtual y axis). --csv writes one \
row per cell.";

/// Arguments of `vcc map`.
#[derive(Debug, Clone, Args)]
pub struct MapArgs {
    #[command(flatten)]
    rig: RigArg,
    /// The plane of frame 0: `x=V`, `y=V` or `z=V` (V in m).
    #[arg(long, value_name = "AXIS=V", default_value = "y=0", value_parser = parse_slice,
          allow_hyphen_values = true)]
    slice: Slice,
    /// Range of frame-0 x on the map, m (for slices y=c and z=c; default: automatic).
    #[arg(long, value_name = "MIN:MAX", value_parser = parse_range, allow_hyphen_values = true)]
    x: Option<(f64, f64)>,
    /// Range of frame-0 y on the map, m (for slices x=c and z=c; default: automatic).
    #[arg(long, value_name = "MIN:MAX", value_parser = parse_range, allow_hyphen_values = true)]
    y: Option<(f64, f64)>,
    /// Range of frame-0 z on the map, m (for slices x=c and y=c; default: automatic).
    #[arg(long, value_name = "MIN:MAX", value_parser = parse_range, allow_hyphen_values = true)]
    z: Option<(f64, f64)>,
    /// Number of cells along the longer side of the map (2 to 4000); the cells are square.
    #[arg(long, value_name = "N", default_value_t = 200)]
    res: usize,
    /// Write the map as a PNG (at most about 200 KB at the default resolution).
    #[arg(long, value_name = "F.png")]
    plot: Option<PathBuf>,
    /// Write one CSV row per cell: i, j, x_m, y_m, z_m, class, z_left_m, z_right_m, d_m, cond,
    /// in_left_image, in_right_image (cond empty where the depth checks failed first).
    #[arg(long, value_name = "F")]
    csv: Option<PathBuf>,
}

fn parse_slice(s: &str) -> Result<Slice, String> {
    s.parse()
}

fn parse_range(s: &str) -> Result<(f64, f64), String> {
    let bad = || format!("expected MIN:MAX in m with MIN < MAX, got `{s}`");
    let (a, b) = s.split_once(':').ok_or_else(bad)?;
    let a: f64 = a.trim().parse().map_err(|_| bad())?;
    let b: f64 = b.trim().parse().map_err(|_| bad())?;
    if a.is_finite() && b.is_finite() && a < b {
        Ok((a, b))
    } else {
        Err(bad())
    }
}

/// Runs `vcc map`.
pub fn run(args: &MapArgs, out: &mut dyn Write) -> Result<(), Failure> {
    let doc = args.rig.load()?;
    let setup = doc.setup;
    let (h, v) = args.slice.in_plane();
    let fixed = args.slice.axis;
    let range_of = |axis: vcc_sim::map::Axis| match axis {
        vcc_sim::map::Axis::X => args.x,
        vcc_sim::map::Axis::Y => args.y,
        vcc_sim::map::Axis::Z => args.z,
    };
    if range_of(fixed).is_some() {
        return Err(Failure::usage(anyhow::anyhow!(
            "--{}: {} is fixed by --slice {}; give the ranges of {} and {}",
            fixed.name(),
            fixed.name(),
            args.slice,
            h.name(),
            v.name()
        )));
    }
    let cfg = MapConfig {
        slice: args.slice,
        h_range: range_of(h),
        v_range: range_of(v),
        res: args.res,
    };
    let map = Map::compute(&setup, &cfg).map_err(|e| match e {
        vcc_sim::Error::InvalidField { .. } => Failure::usage(anyhow::anyhow!("--{e}")),
        e => Failure::other(anyhow::anyhow!("cannot map rig `{}`: {e}", doc.name)),
    })?;
    let st = map.stats();
    writeln!(
        out,
        "J_X map of rig `{}` ({}) on the slice {} of frame 0",
        doc.name,
        args.rig.source(),
        map.slice
    )?;
    writeln!(
        out,
        "{} {:.3}:{:.3} m, {} {:.3}:{:.3} m, {} x {} cells of {:.4} m",
        h.name(),
        map.h_range.0,
        map.h_range.1,
        v.name(),
        map.v_range.0,
        map.v_range.1,
        map.nh,
        map.nv,
        (map.h_range.1 - map.h_range.0) / map.nh as f64
    )?;
    let lim = &map.limits;
    for class in CellClass::ALL {
        let what = match class {
            CellClass::Valid => format!("valid (cond <= {:.0e})", lim.warn_cond),
            CellClass::NearSingular => format!(
                "near-singular ({:.0e} < cond <= {:.0e})",
                lim.warn_cond, lim.max_cond
            ),
            CellClass::Singular => format!("refused (cond > {:.0e})", lim.max_cond),
            CellClass::BehindLeft => format!("behind left (Z_l < {} m)", lim.min_depth),
            CellClass::BehindRight => format!("behind right (Z_r < {} m)", lim.min_depth),
            CellClass::BeyondVirtualPlane => "beyond virtual focal plane (D <= 0)".to_owned(),
            CellClass::VirtualMargin => {
                format!("virtual-plane margin (0 < D < {} m)", lim.min_virtual_depth)
            }
        };
        let n = st.count(class);
        writeln!(
            out,
            "  {:<44} {:>7} cells {:>6.2} %",
            what,
            n,
            100.0 * n as f64 / st.cells.max(1) as f64
        )?;
    }
    writeln!(
        out,
        "left view of the slice: {} cells, D <= 0 in {} = {:.2} %",
        st.left_view,
        st.left_view_d_nonpos,
        100.0 * st.left_view_d_nonpos_share
    )?;
    writeln!(
        out,
        "seen by both cameras: {} cells, usable {} = {:.2} %; cond(J_X) there: min {:.3}, median {:.3}, max {:.4e}",
        st.both_views,
        st.both_views_usable,
        100.0 * st.both_views_usable as f64 / st.both_views.max(1) as f64,
        st.cond_min,
        st.cond_median,
        st.cond_max
    )?;
    if let Some(path) = &args.csv {
        let f = std::fs::File::create(path)
            .with_context(|| format!("cannot create {}", path.display()))
            .map_err(Failure::other)?;
        map.write_csv(std::io::BufWriter::new(f))
            .map_err(|e| Failure::other(anyhow::anyhow!("{}: {e}", path.display())))?;
        writeln!(out, "wrote {}", path.display())?;
    }
    if let Some(path) = &args.plot {
        vcc_sim::map::plot_map(path, &map, &setup)
            .map_err(|e| Failure::other(anyhow::anyhow!("--plot: {e}")))?;
        writeln!(out, "wrote {}", path.display())?;
        super::note_missing_font(out)?;
    }
    Ok(())
}
