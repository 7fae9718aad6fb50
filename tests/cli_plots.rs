//! `vcc scenario paper --plot` and `vcc map` end to end: the built binary writes PNGs (and a CSV)
//! into a temporary directory; they must be valid, non-empty and under 200 KB, with and without a
//! font.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

const MAX_PNG: u64 = 200_000;

/// A fresh directory under the system temp dir, removed when dropped.
struct TempDir(PathBuf);

impl TempDir {
    fn new(tag: &str) -> Self {
        let nanos = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.as_nanos());
        let p = std::env::temp_dir().join(format!(
            "vcc-cli-plots-{tag}-{}-{nanos}",
            std::process::id()
        ));
        std::fs::create_dir_all(&p).expect("create the temp dir");
        Self(p)
    }

    fn join(&self, name: &str) -> PathBuf {
        self.0.join(name)
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

fn vcc(args: &[&str], envs: &[(&str, &str)]) -> Output {
    let mut c = Command::new(env!("CARGO_BIN_EXE_vcc"));
    c.args(args);
    for (k, v) in envs {
        c.env(k, v);
    }
    c.output().expect("the vcc binary runs")
}

fn ok(args: &[&str], envs: &[(&str, &str)]) -> String {
    let out = vcc(args, envs);
    assert!(
        out.status.success(),
        "vcc {args:?} failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout).expect("UTF-8 output")
}

fn assert_png(path: &Path) {
    let bytes = std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    assert!(
        bytes.starts_with(b"\x89PNG\r\n\x1a\n"),
        "{} is not a PNG",
        path.display()
    );
    let n = bytes.len() as u64;
    assert!(n > 1000 && n < MAX_PNG, "{}: {n} bytes", path.display());
    // The IHDR chunk follows the signature: a sane image size.
    let w = u32::from_be_bytes([bytes[16], bytes[17], bytes[18], bytes[19]]);
    let h = u32::from_be_bytes([bytes[20], bytes[21], bytes[22], bytes[23]]);
    assert!(
        (400..=2000).contains(&w) && (300..=2000).contains(&h),
        "{w} x {h}"
    );
}

const SHORT: [&str; 4] = ["--dt", "0.01", "--duration", "2"];

#[test]
fn scenario_plot_of_one_method() {
    let dir = TempDir::new("one");
    let p = dir.join("run.png");
    let ps = p.to_str().unwrap();
    let mut args = vec!["scenario", "paper", "--method", "vcc_tri_log", "--plot", ps];
    args.extend(SHORT);
    let out = ok(&args, &[]);
    assert!(out.contains(&format!("wrote {ps}")), "{out}");
    assert_png(&p);
    assert!(!dir.join("run-vcc_tri_log.png").exists());
}

#[test]
fn scenario_plot_of_several_methods_writes_the_comparison_and_one_figure_each() {
    let dir = TempDir::new("all");
    let p = dir.join("paper.png");
    let mut args = vec![
        "scenario",
        "paper",
        "--rig",
        "tripod",
        "--method",
        "vcc_tri_log,classical",
        "--plot",
        p.to_str().unwrap(),
    ];
    args.extend(SHORT);
    ok(&args, &[]);
    assert_png(&p);
    assert_png(&dir.join("paper-vcc_tri_log.png"));
    assert_png(&dir.join("paper-classical.png"));
}

#[test]
fn map_writes_a_png_and_a_csv() {
    let dir = TempDir::new("map");
    let p = dir.join("map.png");
    let c = dir.join("map.csv");
    let out = ok(
        &[
            "map",
            "--rig",
            "o",
            "--res",
            "80",
            "--plot",
            p.to_str().unwrap(),
            "--csv",
            c.to_str().unwrap(),
        ],
        &[],
    );
    assert!(out.contains("left view of the slice"), "{out}");
    assert_png(&p);
    let csv = std::fs::read_to_string(&c).unwrap();
    let header = csv.lines().next().unwrap();
    assert!(header.starts_with("i,j,x_m,y_m,z_m,class,"), "{header}");
    assert!(csv.lines().count() > 80 * 60);
    assert!(csv.contains(",beyond_virtual_plane,") && csv.contains(",valid,"));
}

#[test]
fn plots_without_a_font_have_no_text_but_are_written() {
    let dir = TempDir::new("nofont");
    let env = [("VCC_PLOT_FONT", "none")];
    let m = dir.join("map.png");
    let out = ok(
        &[
            "map",
            "--rig",
            "tripod",
            "--res",
            "60",
            "--plot",
            m.to_str().unwrap(),
        ],
        &env,
    );
    assert!(out.contains("no font found"), "{out}");
    assert_png(&m);
    let p = dir.join("paper.png");
    let mut args = vec![
        "scenario",
        "paper",
        "--method",
        "all",
        "--plot",
        p.to_str().unwrap(),
    ];
    args.extend(SHORT);
    ok(&args, &env);
    assert_png(&p);
    assert_png(&dir.join("paper-vcc_paper_printed.png"));
}

#[test]
fn map_rejects_bad_ranges_and_slices() {
    for args in [
        &["map", "--slice", "y=0", "--y", "0:1"][..],
        &["map", "--x", "1:0"],
        &["map", "--z", "0:nan"],
        &["map", "--slice", "w=0"],
        &["map", "--res", "1"],
        &["map", "--rig", "no-such-rig"],
    ] {
        let out = vcc(args, &[]);
        assert_eq!(out.status.code(), Some(2), "vcc {args:?}");
    }
    let dir = TempDir::new("bad");
    let p = dir.join("missing-dir").join("x.png");
    let out = vcc(&["map", "--res", "20", "--plot", p.to_str().unwrap()], &[]);
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--plot"));
}

#[test]
fn help_explains_frames_units_and_plot_names() {
    let map = ok(&["map", "--help"], &[]);
    for s in ["frame 0", "in m", "D <= 0", "cond(J_X)", "--slice"] {
        assert!(map.contains(s), "map --help lacks `{s}`");
    }
    let sc = ok(&["scenario", "paper", "--help"], &[]);
    assert!(sc.contains("FILE-<method>.png"), "{sc}");
}
