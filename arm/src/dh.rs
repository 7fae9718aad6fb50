//! DH tables in TOML (datasheet form), standard or modified (Craig) convention, to [`Serial`] or
//! directly to the core chain.
//!
//! ```toml
//! name = "ur5"
//! convention = "standard"        # or "modified"
//! gravity = [0.0, 0.0, -9.81]    # optional, m/s^2 in the base frame
//!
//! [[joint]]
//! kind = "revolute"              # or "prismatic"; default revolute
//! d = 0.089159                   # m
//! a = 0.0                        # m
//! alpha = 1.5707963267948966     # rad
//! theta = 0.0                    # rad: joint offset (revolute) or fixed angle (prismatic)
//! lower = -6.283185307179586     # rad or m
//! upper = 6.283185307179586
//! velocity = 3.141592653589793   # rad/s or m/s
//! effort = 150.0                 # N m or N
//! mass = 3.7                     # kg
//! com = [0.0, -0.02561, 0.00193] # m, in the link's DH frame
//! inertia = [ixx, ixy, ixz, iyy, iyz, izz]   # kg m^2 about the CoM, DH-frame axes
//! damping = 0.0                  # optional
//! friction = 0.0                 # optional
//!
//! [flange]                       # optional: a fixed last row, no joint
//! d = 0.107                      # m
//! a = 0.0                        # m
//! alpha = 0.0                    # rad
//! theta = 0.0                    # rad
//! ```
//!
//! Any number of rows (the loader asks for the count it builds: 6 for [`crate::ArmModel`], 7 for
//! `ArmModelN::<7>`, e.g. `robots/panda-dh.toml`).
//!
//! **Standard**: `T_{i-1,i} = Rz(theta_i + q_i) Tz(d_i) Tx(a_i) Rx(alpha_i)` (prismatic:
//! `Rz(theta_i) Tz(d_i + q_i) Tx(a_i) Rx(alpha_i)`), link i's mass properties in DH frame {i}.
//! A table of revolute joints maps onto the core's DH fast path exactly ([`DhTable::to_chain`]).
//! **Modified** (Craig): row i holds `(a_{i-1}, alpha_{i-1}, d_i, theta_i)` and
//! `T_{i-1,i} = Rx(alpha_{i-1}) Tx(a_{i-1}) Rz(theta_i + q_i) Tz(d_i)`, link i's mass properties in
//! the modified frame {i}. The flange {n} is the last row's frame {n} or, with a `[flange]` row,
//! that frame times the row's fixed transform in the table's convention (standard
//! `Rz(theta) Tz(d) Tx(a) Rx(alpha)`, modified `Rx(alpha) Tx(a) Rz(theta) Tz(d)`), e.g.
//! Franka's flange 0.107 m along z_7; its tip link is then named `flange` (else `link<n>`).

use crate::error::{Error, Result};
use crate::serial::{Body, Converted, ConvertedN, Serial, SerialJoint};
use serde::Deserialize;
use vcc_core::pose::Pose;
use vcc_core::robot::{
    Chain, ChainParams, DhJoint, Friction, JOINTS, JointKind, JointLimits, LinkInertia,
    STANDARD_GRAVITY,
};
use vcc_core::so3::{rx, rz};
use vcc_core::{Mat3, Vec3};

/// The DH convention of a table.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Convention {
    /// Standard (distal) DH.
    Standard,
    /// Modified (proximal, Craig) DH.
    Modified,
}

/// One row of a DH table (see the module docs for units and frames).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DhRow {
    /// `revolute` (default) or `prismatic`.
    #[serde(default)]
    pub kind: Option<String>,
    /// m.
    pub d: f64,
    /// m.
    pub a: f64,
    /// rad.
    pub alpha: f64,
    /// rad.
    #[serde(default)]
    pub theta: f64,
    /// rad or m.
    pub lower: f64,
    /// rad or m.
    pub upper: f64,
    /// rad/s or m/s.
    pub velocity: f64,
    /// N m or N.
    pub effort: f64,
    /// kg.
    pub mass: f64,
    /// m, link frame.
    pub com: [f64; 3],
    /// `[ixx, ixy, ixz, iyy, iyz, izz]`, kg m^2 about the CoM.
    pub inertia: [f64; 6],
    /// N m s/rad.
    #[serde(default)]
    pub damping: f64,
    /// N m.
    #[serde(default)]
    pub friction: f64,
}

/// A DH table file.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DhTable {
    /// The arm's name.
    pub name: String,
    /// Standard or modified.
    pub convention: Convention,
    /// Gravity in the base frame, m/s^2 (default `(0, 0, -9.81)`).
    #[serde(default)]
    pub gravity: Option<[f64; 3]>,
    /// The rows, base to flange.
    pub joint: Vec<DhRow>,
    /// An optional fixed last row from frame {n} to the flange (see the module docs).
    #[serde(default)]
    pub flange: Option<DhFlange>,
}

/// A fixed last row of a DH table (no joint): the flange in the last joint's frame {n}, in the
/// table's convention (see the module docs). Every field defaults to 0.
#[derive(Debug, Clone, Copy, PartialEq, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DhFlange {
    /// m.
    #[serde(default)]
    pub d: f64,
    /// m.
    #[serde(default)]
    pub a: f64,
    /// rad.
    #[serde(default)]
    pub alpha: f64,
    /// rad.
    #[serde(default)]
    pub theta: f64,
}

impl DhFlange {
    /// The row's transform `T_{n, flange}` in `convention` (see the module docs).
    pub fn pose(&self, convention: Convention) -> Pose {
        match convention {
            Convention::Standard => pose(rz(self.theta), Vec3::new(0.0, 0.0, self.d))
                .compose(&pose(rx(self.alpha), Vec3::new(self.a, 0.0, 0.0))),
            Convention::Modified => pose(rx(self.alpha), Vec3::new(self.a, 0.0, 0.0))
                .compose(&pose(rz(self.theta), Vec3::new(0.0, 0.0, self.d))),
        }
    }
}

fn inertia(i: &[f64; 6]) -> Mat3 {
    Mat3::new(i[0], i[1], i[2], i[1], i[3], i[4], i[2], i[4], i[5])
}

fn kind(r: &DhRow, k: usize) -> Result<JointKind> {
    match r.kind.as_deref() {
        None | Some("revolute") => Ok(JointKind::Revolute),
        Some("prismatic") => Ok(JointKind::Prismatic),
        Some(o) => Err(Error::invalid(
            format!("joint {} kind", k + 1),
            format!("`{o}` is neither revolute nor prismatic"),
        )),
    }
}

fn pose(r: Mat3, t: Vec3) -> Pose {
    Pose { r, t }
}

impl DhTable {
    /// Parses a DH table from TOML text.
    pub fn from_toml(text: &str) -> Result<Self> {
        toml::from_str(text).map_err(|e| Error::Toml(e.to_string()))
    }

    fn gravity(&self) -> Vec3 {
        self.gravity.map_or(STANDARD_GRAVITY, Vec3::from)
    }

    fn body(r: &DhRow) -> Body {
        Body {
            mass: r.mass,
            com: Vec3::from(r.com),
            inertia: inertia(&r.inertia),
        }
    }

    fn check_body(r: &DhRow, k: usize) -> Result<()> {
        if r.mass == 0.0 && r.inertia.iter().any(|x| *x != 0.0) {
            return Err(Error::ZeroMassWithInertia {
                link: format!("link {}", k + 1),
                inertia: r.inertia,
            });
        }
        Ok(())
    }

    /// The table in the URDF form ([`Serial`]): joint i's frame `O_i` in link i-1 and link i's
    /// body in its file frame, re-expressed where the conventions differ (see the module docs).
    pub fn to_serial(&self) -> Result<Serial> {
        let mut s = Serial {
            base: "base".into(),
            tip: format!("link{}", self.joint.len()),
            joints: Vec::new(),
            link_names: Vec::new(),
            bodies: Vec::new(),
            tip_pose: Pose::IDENTITY,
            gravity: self.gravity(),
        };
        // standard: the URDF-form link frame L_i is DH {i} moved back by F_i; the previous
        // F_{i-1} is joint i's origin
        let mut prev_f = Pose::IDENTITY;
        for (k, r) in self.joint.iter().enumerate() {
            Self::check_body(r, k)?;
            let kd = kind(r, k)?;
            let (origin, offset_pose, body) = match self.convention {
                Convention::Standard => {
                    // T = M(q) F with F = Rz(theta) Tz(d) Tx(a) Rx(alpha) for prismatic,
                    // Tz(d) Tx(a) Rx(alpha) after Rz(theta + q) for revolute
                    let f = pose(rx(r.alpha), Vec3::new(r.a, 0.0, r.d));
                    let (origin, f) = match kd {
                        JointKind::Revolute => {
                            (prev_f.compose(&pose(rz(r.theta), Vec3::zeros())), f)
                        }
                        JointKind::Prismatic => {
                            (prev_f, pose(rz(r.theta), Vec3::zeros()).compose(&f))
                        }
                    };
                    let body = Self::body(r).transformed(&f);
                    (origin, f, body)
                }
                Convention::Modified => {
                    let pre = pose(rx(r.alpha), Vec3::zeros())
                        .compose(&pose(Mat3::identity(), Vec3::new(r.a, 0.0, 0.0)));
                    let origin = match kd {
                        JointKind::Revolute => {
                            pre.compose(&pose(rz(r.theta), Vec3::new(0.0, 0.0, r.d)))
                        }
                        JointKind::Prismatic => pre
                            .compose(&pose(rz(r.theta), Vec3::zeros()))
                            .compose(&pose(Mat3::identity(), Vec3::new(0.0, 0.0, r.d))),
                    };
                    (origin, Pose::IDENTITY, Self::body(r))
                }
            };
            s.joints.push(SerialJoint {
                name: format!("joint{}", k + 1),
                kind: kd,
                origin,
                axis: Vec3::z(),
                lower: r.lower,
                upper: r.upper,
                effort: r.effort,
                velocity: r.velocity,
                damping: r.damping,
                friction: r.friction,
            });
            s.link_names.push(format!("link{}", k + 1));
            s.bodies.push(body);
            prev_f = offset_pose;
        }
        s.tip_pose = match &self.flange {
            Some(f) => {
                s.tip = "flange".into();
                prev_f.compose(&f.pose(self.convention))
            }
            None => prev_f,
        };
        Ok(s)
    }

    /// The 6-joint core chain ([`DhTable::to_chain_n`] with `N = 6`).
    pub fn to_chain(&self) -> Result<Converted> {
        self.to_chain_n::<JOINTS>()
    }

    /// The `N`-joint core chain ([`crate::Error::JointCount`] unless the table has `N` rows). A
    /// standard table of revolute joints without a `[flange]` row goes through the core's DH
    /// path ([`Chain::new`]) bit for bit; anything else through [`Serial::to_chain_n`].
    pub fn to_chain_n<const N: usize>(&self) -> Result<ConvertedN<N>> {
        let all_revolute = self
            .joint
            .iter()
            .enumerate()
            .all(|(k, r)| kind(r, k).is_ok_and(|x| x == JointKind::Revolute));
        if self.convention != Convention::Standard
            || !all_revolute
            || self.joint.len() != N
            || self.flange.is_some()
        {
            return self.to_serial()?.to_chain_n::<N>();
        }
        // validate limits and friction the way Serial does (the errors name the joint)
        let serial = self.to_serial()?;
        let via_serial = serial.to_chain_n::<N>()?;
        let mut dh = [DhJoint::new(0.0, 0.0, 0.0, 0.0); N];
        let mut links = [LinkInertia::point_mass(0.0, Vec3::zeros()); N];
        for (k, r) in self.joint.iter().enumerate() {
            dh[k] = DhJoint::new(r.d, r.a, r.alpha, r.theta);
            links[k] = LinkInertia {
                mass: r.mass,
                com: Vec3::from(r.com),
                inertia_com: inertia(&r.inertia),
            };
        }
        let c = via_serial.chain;
        let chain = Chain::new(&ChainParams {
            dh,
            links,
            friction: Friction {
                viscous: c.friction_params().viscous,
                coulomb: c.friction_params().coulomb,
            },
            gravity: self.gravity(),
            limits: JointLimits {
                torque: c.limits().torque,
                speed: c.limits().speed,
            },
        })
        .and_then(|x| x.with_position_limits(c.position_limits()))
        .map_err(|e| Error::Core {
            element: format!("DH table `{}`", self.name),
            source: e,
        })?;
        // the file's link frames are the DH frames, which are the core's
        Ok(ConvertedN {
            chain,
            link_to_core: [Pose::IDENTITY; N],
        })
    }
}
