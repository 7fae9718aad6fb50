//! Length units of calibrations and the plausibility check of a rig's lengths.
//!
//! vcc-servo works in metres. A stereo calibration is in the unit of the chessboard square size
//! its author gave, which is often millimetres; read as metres, such a calibration is a rig a
//! thousand times too large, and nothing downstream would notice. So every rig is checked, in
//! the unit it declares ([`LengthUnit`], default metres):
//!
//! * the **baseline** (the distance between the camera centres: `|T|` for OpenCV's
//!   `p_r = R p_l + T`, `B` for a ROS pair) must be between [`MIN_BASELINE_M`] (1 mm) and
//!   [`MAX_BASELINE_M`] (5 m);
//! * every **camera centre** of a TOML rig file must be within [`MAX_CENTRE_M`] (20 m) of the
//!   origin of frame 0 (an imported calibration puts the left camera at the origin, so its
//!   baseline is its only length).
//!
//! A rig outside these bounds is refused with an [`Error::Units`] whose message names the unit
//! that would make it plausible and how to declare it: `units = "mm"` in the rig file's
//! `[calibration]` table (an imported calibration, [`crate::import`]) or `[extrinsics]` table (a
//! TOML rig file, [`crate::file`]). A calibration given directly on the command line
//! (`--rig calib.yml`) has no place for the key: the message then gives the two lines of a rig
//! file that imports it with the unit.

use serde::Deserialize;

use crate::error::{Error, Result};
use crate::file::toml_string;

/// Smallest plausible stereo baseline (m): below it the cameras coincide for the VCC model.
pub const MIN_BASELINE_M: f64 = 1e-3;

/// Largest plausible stereo baseline (m).
pub const MAX_BASELINE_M: f64 = 5.0;

/// Largest plausible distance of a camera centre from the origin of frame 0 (m).
pub const MAX_CENTRE_M: f64 = 20.0;

/// The length unit in which a calibration's translations (and a rig file's extrinsics) are
/// written. In TOML: `units = "m"` (the default), `"cm"` or `"mm"`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum LengthUnit {
    /// Metres, the unit of vcc-servo (the default).
    #[default]
    M,
    /// Centimetres.
    Cm,
    /// Millimetres (a calibration whose chessboard square size was given in mm).
    Mm,
}

impl LengthUnit {
    /// The length of one unit in metres (1, 0.01 or 0.001).
    pub fn metres(self) -> f64 {
        match self {
            LengthUnit::M => 1.0,
            LengthUnit::Cm => 1e-2,
            LengthUnit::Mm => 1e-3,
        }
    }

    /// The unit's symbol as written in TOML: `m`, `cm` or `mm`.
    pub fn symbol(self) -> &'static str {
        match self {
            LengthUnit::M => "m",
            LengthUnit::Cm => "cm",
            LengthUnit::Mm => "mm",
        }
    }

    fn long_name(self) -> &'static str {
        match self {
            LengthUnit::M => "metres",
            LengthUnit::Cm => "centimetres",
            LengthUnit::Mm => "millimetres",
        }
    }
}

/// One length of a rig to check, in the declared unit.
pub(crate) struct Length<'a> {
    /// The field responsible, e.g. `T` or `extrinsics.right.centre`.
    pub field: &'a str,
    /// What the length is, e.g. `baseline |T|`.
    pub what: &'a str,
    /// The length in the declared unit.
    pub value: f64,
    /// Plausible range in metres.
    pub min_m: f64,
    /// Plausible range in metres.
    pub max_m: f64,
}

impl Length<'_> {
    /// A stereo baseline: [`MIN_BASELINE_M`] to [`MAX_BASELINE_M`].
    pub fn baseline<'a>(field: &'a str, what: &'a str, value: f64) -> Length<'a> {
        Length {
            field,
            what,
            value,
            min_m: MIN_BASELINE_M,
            max_m: MAX_BASELINE_M,
        }
    }

    /// A camera centre's distance from the origin: at most [`MAX_CENTRE_M`].
    pub fn centre<'a>(field: &'a str, what: &'a str, value: f64) -> Length<'a> {
        Length {
            field,
            what,
            value,
            min_m: 0.0,
            max_m: MAX_CENTRE_M,
        }
    }

    fn plausible_in(&self, unit: LengthUnit) -> bool {
        let m = self.value * unit.metres();
        m >= self.min_m && m <= self.max_m
    }

    fn rule(&self) -> String {
        if self.min_m > 0.0 {
            format!(
                "a stereo baseline is {} mm to {} m",
                self.min_m * 1e3,
                self.max_m
            )
        } else {
            format!("a camera centre is at most {} m from frame 0", self.max_m)
        }
    }
}

/// Where the unit of a rig's lengths is declared: what the error message tells the user to do.
#[derive(Debug, Clone, PartialEq)]
pub(crate) enum Declaration {
    /// The key of a rig file's table (`calibration` or `extrinsics`).
    Table(&'static str),
    /// The import [`Options`](crate::import::Options) of a library call.
    Options,
    /// A calibration given directly (no rig file): the fix is a rig file that imports it.
    Direct {
        /// Suggested rig name and file stem.
        stem: String,
        /// The source keys of its `calibration` table: `file = "..."`, `opencv = [...]` or
        /// `ros = [...]`.
        entries: String,
        /// The directory of the calibration, where the rig file goes (`None`: the entries are
        /// absolute paths, the rig file can go anywhere).
        dir: Option<String>,
    },
}

impl Declaration {
    /// The instruction that sets `key = value` where the calibration is declared.
    pub fn fix(&self, key: &str, value: &str) -> String {
        match self {
            Declaration::Table(table) => format!("set {key} = {value} in [{table}]"),
            Declaration::Options => format!("set {key} = {value} in the import options"),
            Declaration::Direct { stem, entries, dir } => {
                let place = match dir {
                    Some(d) => format!(" in {d}"),
                    None => String::new(),
                };
                format!(
                    "import it through a rig file{place} (e.g. {stem}.toml; its paths are \
                     relative to it) with the two lines `name = {}` and `calibration = \
                     {{ {entries}, {key} = {value} }}`, and give that file as the rig",
                    toml_string(stem)
                )
            }
        }
    }
}

/// Checks `lengths` in the `declared` unit; the error names the unit that makes every length
/// plausible (for lengths too large millimetres first, for lengths too small metres first),
/// and how to declare it.
pub(crate) fn check_lengths(
    lengths: &[Length<'_>],
    declared: LengthUnit,
    declaration: &Declaration,
) -> Result<()> {
    let Some(bad) = lengths.iter().find(|l| !l.plausible_in(declared)) else {
        return Ok(());
    };
    // m <-> mm is the usual mistake: try the unit at the other end first.
    let order = if bad.value * declared.metres() > bad.max_m {
        [LengthUnit::Mm, LengthUnit::Cm, LengthUnit::M]
    } else {
        [LengthUnit::M, LengthUnit::Cm, LengthUnit::Mm]
    };
    let suggested = order
        .into_iter()
        .find(|&u| u != declared && lengths.iter().all(|l| l.plausible_in(u)));
    let value = if declared == LengthUnit::M {
        format!("{} m", bad.value)
    } else {
        format!(
            "{} {} = {} m",
            bad.value,
            declared.symbol(),
            bad.value * declared.metres()
        )
    };
    let mut message = format!(
        "{} = {value} is implausible ({}; read in {})",
        bad.what,
        bad.rule(),
        declared.long_name()
    );
    match suggested {
        Some(u) => {
            message += &format!(
                ": the calibration looks like {}; {}",
                u.long_name(),
                declaration.fix("units", &format!("\"{}\"", u.symbol()))
            );
        }
        None => message += ": not plausible in m, cm or mm either; check the values",
    }
    Err(Error::Units {
        field: bad.field.to_owned(),
        message,
        suggested,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn direct() -> Declaration {
        Declaration::Direct {
            stem: "stereo".to_owned(),
            entries: "file = \"stereo.yml\"".to_owned(),
            dir: Some("the current directory".to_owned()),
        }
    }

    #[test]
    fn millimetres_read_as_metres_are_refused_with_the_fix() {
        let l = [Length::baseline("T", "baseline |T|", 120.0)];
        let e = check_lengths(&l, LengthUnit::M, &Declaration::Table("calibration")).unwrap_err();
        assert!(matches!(
            e,
            Error::Units {
                suggested: Some(LengthUnit::Mm),
                ..
            }
        ));
        let m = e.to_string();
        assert!(
            m.starts_with("T: baseline |T| = 120 m is implausible"),
            "{m}"
        );
        assert!(m.contains("set units = \"mm\" in [calibration]"), "{m}");
        let m = check_lengths(&l, LengthUnit::M, &direct())
            .unwrap_err()
            .to_string();
        assert!(
            m.contains("`calibration = { file = \"stereo.yml\", units = \"mm\" }`"),
            "{m}"
        );
        assert!(check_lengths(&l, LengthUnit::Mm, &direct()).is_ok());
        // 120 cm is a plausible baseline too: the declared unit decides.
        assert!(check_lengths(&l, LengthUnit::Cm, &direct()).is_ok());
    }

    #[test]
    fn metres_declared_as_millimetres_and_hopeless_values() {
        let l = [Length::baseline("T", "baseline |T|", 0.12)];
        let e = check_lengths(&l, LengthUnit::Mm, &Declaration::Table("calibration")).unwrap_err();
        let m = e.to_string();
        assert!(m.contains("0.12 mm = 0.00012 m"), "{m}");
        assert!(m.contains("looks like metres; set units = \"m\""), "{m}");
        let l = [Length::baseline("T", "baseline |T|", 1e-7)];
        let e = check_lengths(&l, LengthUnit::M, &direct()).unwrap_err();
        assert!(
            matches!(
                e,
                Error::Units {
                    suggested: None,
                    ..
                }
            ),
            "{e}"
        );
        // the bounds themselves are plausible
        for v in [MIN_BASELINE_M, MAX_BASELINE_M] {
            let l = [Length::baseline("T", "b", v)];
            assert!(check_lengths(&l, LengthUnit::M, &direct()).is_ok());
        }
        let l = [
            Length::baseline("b", "baseline", 0.002),
            Length::centre("c", "|c_r|", 30.0),
        ];
        let m = check_lengths(&l, LengthUnit::M, &Declaration::Table("extrinsics"))
            .unwrap_err()
            .to_string();
        assert!(m.starts_with("c: |c_r| = 30 m is implausible"), "{m}");
        // in cm or mm the baseline would be below 1 mm: no unit makes both plausible
        assert!(m.contains("not plausible in m, cm or mm"), "{m}");
    }
}
