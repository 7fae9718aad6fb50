//! The file-independent description of a serial arm (what the URDF and DH readers produce) and
//! its conversion into vcc-core's [`Chain`].
//!
//! **Form.** Link `L_0` is the base (frame b). Joint i (1-based) sits at `O_i` in its parent link
//! `L_{i-1}` and moves about/along the unit axis `u_i` (joint-frame coordinates):
//! `T_{L_{i-1} L_i}(q) = O_i M_{u_i}(q_i)`, exactly as URDF states it. The tip is `T_{L_6 tip}`.
//!
//! **To the core.** With `A_i` a rotation taking z to `u_i`, `M_u(q) = A_i M_z(q) A_i^T`, so the
//! chain regroups as `T_b0 = O_1 A_1`, `F_i = A_i^T O_{i+1} A_{i+1}` (i < 6) and
//! `F_6 = A_6^T T_{L_6 tip}`: core frame {i} is `L_i O_{i+1} A_{i+1}` (the next joint's frame) and
//! {6} is the tip. Each link's mass properties are re-expressed from `L_i` into {i}
//! ([`ConvertedN::link_to_core`]). Axis-aligned axes use exact permutation matrices for `A_i`.

use crate::error::{Error, Result};
use vcc_core::pose::Pose;
use vcc_core::robot::{
    Chain, Friction, InertialParams, JOINTS, Joint, JointKind, JointLimits, JointVec, LinkInertia,
    PositionLimits,
};
use vcc_core::{Mat3, Vec3};

/// A rigid body's mass properties in some frame: mass kg, CoM m, inertia about the CoM kg m^2 in
/// that frame's axes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Body {
    /// Mass, kg.
    pub mass: f64,
    /// Centre of mass, m.
    pub com: Vec3,
    /// Inertia about the CoM, kg m^2 (frame axes).
    pub inertia: Mat3,
}

impl Body {
    /// A massless body.
    pub const ZERO: Body = Body {
        mass: 0.0,
        com: Vec3::new(0.0, 0.0, 0.0),
        inertia: Mat3::new(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
    };

    /// The same body seen from frame A when `t_ab` maps frame-B coordinates (this body's) to A.
    pub fn transformed(&self, t_ab: &Pose) -> Body {
        Body {
            mass: self.mass,
            com: t_ab.apply(&self.com),
            inertia: t_ab.r * self.inertia * t_ab.r.transpose(),
        }
    }

    /// The union of two bodies given in the same frame (parallel-axis theorem).
    pub fn merged(&self, other: &Body) -> Body {
        let m = self.mass + other.mass;
        if !(m > 0.0) {
            return Body {
                mass: m,
                com: Vec3::zeros(),
                inertia: self.inertia + other.inertia,
            };
        }
        let com = (self.com * self.mass + other.com * other.mass) / m;
        let shift = |b: &Body| {
            let d = b.com - com;
            b.inertia + (Mat3::identity() * d.norm_squared() - d * d.transpose()) * b.mass
        };
        Body {
            mass: m,
            com,
            inertia: shift(self) + shift(other),
        }
    }
}

/// One movable joint of a [`Serial`].
#[derive(Debug, Clone, PartialEq)]
pub struct SerialJoint {
    /// The joint's name (URDF `name`, or `joint<i>` for a DH table).
    pub name: String,
    /// Revolute (rad) or prismatic (m).
    pub kind: JointKind,
    /// `O_i`: the joint frame in its parent link's frame at `q = 0`.
    pub origin: Pose,
    /// The unit motion axis in the joint frame.
    pub axis: Vec3,
    /// Position range `[lower, upper]` (rad or m; infinite for a continuous joint).
    pub lower: f64,
    /// See [`SerialJoint::lower`].
    pub upper: f64,
    /// Effort limit (N m or N), `> 0`.
    pub effort: f64,
    /// Speed limit (rad/s or m/s), `> 0`.
    pub velocity: f64,
    /// Viscous damping (N m s/rad or N s/m), `>= 0`.
    pub damping: f64,
    /// Coulomb friction (N m or N), `>= 0`.
    pub friction: f64,
}

/// A serial arm in the URDF form (see the module docs).
#[derive(Debug, Clone, PartialEq)]
pub struct Serial {
    /// The base link's name (frame b).
    pub base: String,
    /// The tip link's name (the core's flange frame {6}).
    pub tip: String,
    /// The movable joints from base to tip.
    pub joints: Vec<SerialJoint>,
    /// The names of the moving links `L_1..L_n`.
    pub link_names: Vec<String>,
    /// The mass properties of each moving link in its own frame `L_i` (rigidly attached links
    /// already merged in).
    pub bodies: Vec<Body>,
    /// `T_{L_n tip}`.
    pub tip_pose: Pose,
    /// Gravity in the base frame, m/s^2.
    pub gravity: Vec3,
}

/// A rotation `A` with `A z = u` for a unit `u`: an exact signed permutation for the coordinate
/// axes, otherwise the shortest rotation (Rodrigues).
pub fn align_z(u: &Vec3) -> Mat3 {
    let exact = |a: [f64; 9]| Mat3::from_row_slice(&a);
    match (u.x, u.y, u.z) {
        (x, y, z) if x == 0.0 && y == 0.0 && z == 1.0 => Mat3::identity(),
        (x, y, z) if x == 0.0 && y == 0.0 && z == -1.0 => {
            exact([1.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, -1.0])
        }
        // columns (y, z, x): A z = x
        (x, y, z) if x == 1.0 && y == 0.0 && z == 0.0 => {
            exact([0.0, 0.0, 1.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0])
        }
        (x, y, z) if x == -1.0 && y == 0.0 && z == 0.0 => {
            exact([0.0, 0.0, -1.0, -1.0, 0.0, 0.0, 0.0, 1.0, 0.0])
        }
        // columns (z, x, y): A z = y
        (x, y, z) if x == 0.0 && y == 1.0 && z == 0.0 => {
            exact([0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 1.0, 0.0, 0.0])
        }
        (x, y, z) if x == 0.0 && y == -1.0 && z == 0.0 => {
            exact([0.0, 1.0, 0.0, 0.0, 0.0, -1.0, -1.0, 0.0, 0.0])
        }
        _ => {
            let z = Vec3::z();
            let c = z.dot(u);
            let v = z.cross(u);
            let s = v.norm();
            if s < 1e-15 {
                // antiparallel to z (u normalised): turn by pi about x
                return exact([1.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, -1.0]);
            }
            vcc_core::so3::exp(&(v / s * libm_atan2(s, c)))
        }
    }
}

fn libm_atan2(y: f64, x: f64) -> f64 {
    y.atan2(x)
}

/// `Rz(yaw) Ry(pitch) Rx(roll)`, the URDF `rpy` convention (fixed axes x, y, z).
pub fn rpy(r: f64, p: f64, y: f64) -> Mat3 {
    vcc_core::so3::rz(y) * vcc_core::so3::ry(p) * vcc_core::so3::rx(r)
}

/// Re-expresses a link's 10 inertial parameters `[m, m c, Ixx, Ixy, Iyy, Ixz, Iyz, Izz]` (about
/// frame A's origin, A axes; kg, kg m, kg m^2) about frame B's origin in B axes, where `t_ab` is
/// B's pose in A. Linear in the parameters (it needs no physical body):
/// `h_B = R^T (h - m t)`, `I_B = R^T (I_O + m(|t|^2 1 - t t^T) - 2 (h.t) 1 + h t^T + t h^T) R`.
pub fn params_in_frame(theta_a: &[f64; 10], t_ab: &Pose) -> [f64; 10] {
    let [m, hx, hy, hz, ixx, ixy, iyy, ixz, iyz, izz] = *theta_a;
    let h = Vec3::new(hx, hy, hz);
    let io = Mat3::new(ixx, ixy, ixz, ixy, iyy, iyz, ixz, iyz, izz);
    let t = t_ab.t;
    let r = t_ab.r;
    let it = io + (Mat3::identity() * t.norm_squared() - t * t.transpose()) * m
        - Mat3::identity() * (2.0 * h.dot(&t))
        + h * t.transpose()
        + t * h.transpose();
    let hb = r.transpose() * (h - t * m);
    let ib = r.transpose() * it * r;
    [
        m,
        hb.x,
        hb.y,
        hb.z,
        ib[(0, 0)],
        ib[(0, 1)],
        ib[(1, 1)],
        ib[(0, 2)],
        ib[(1, 2)],
        ib[(2, 2)],
    ]
}

/// What [`Serial::to_chain_n`] produces beside the `N`-joint chain.
#[derive(Debug, Clone, PartialEq)]
pub struct ConvertedN<const N: usize> {
    /// The core chain.
    pub chain: Chain<N>,
    /// `T_{L_i {i}}`: each moving link's file frame to the core frame {i} (i = 1..N).
    pub link_to_core: [Pose; N],
}

/// What [`Serial::to_chain`] produces: the 6-joint [`ConvertedN`].
pub type Converted = ConvertedN<JOINTS>;

impl Serial {
    /// The number of movable joints.
    pub fn dof(&self) -> usize {
        self.joints.len()
    }

    /// `T_{L_i {i}}` for each moving link (see the module docs) and the core joints and base.
    fn regroup(&self) -> (Pose, Vec<Joint>, Vec<Pose>) {
        let a: Vec<Mat3> = self.joints.iter().map(|j| align_z(&j.axis)).collect();
        let apose = |m: &Mat3| Pose {
            r: *m,
            t: Vec3::zeros(),
        };
        let first = self.joints.first();
        let base = first.map_or(Pose::IDENTITY, |j| {
            j.origin
                .compose(&apose(a.first().unwrap_or(&Mat3::identity())))
        });
        let mut joints = Vec::with_capacity(self.joints.len());
        let mut to_core = Vec::with_capacity(self.joints.len());
        for (i, j) in self.joints.iter().enumerate() {
            let ai_t = apose(&a[i].transpose());
            let g = match (self.joints.get(i + 1), a.get(i + 1)) {
                (Some(next), Some(an)) => next.origin.compose(&apose(an)),
                _ => self.tip_pose,
            };
            let fixed = if a[i] == Mat3::identity() {
                g
            } else {
                ai_t.compose(&g)
            };
            joints.push(Joint {
                kind: j.kind,
                offset: 0.0,
                fixed,
            });
            to_core.push(g);
        }
        (base, joints, to_core)
    }

    /// Converts to the 6-joint core chain (exactly [`JOINTS`] movable joints); see
    /// [`Serial::to_chain_n`].
    pub fn to_chain(&self) -> Result<Converted> {
        self.to_chain_n::<JOINTS>()
    }

    /// Converts to the `N`-joint core chain (exactly `N` movable joints, e.g. 7 for the Franka
    /// Panda). Errors name the joint or link: [`Error::JointCount`], [`Error::Invalid`] for a
    /// non-positive effort or speed limit, negative damping/friction or an empty range,
    /// [`Error::Core`] for a link the core rejects (negative mass, inconsistent inertia).
    pub fn to_chain_n<const N: usize>(&self) -> Result<ConvertedN<N>> {
        if self.joints.len() != N {
            return Err(Error::JointCount {
                what: "arm".into(),
                base: self.base.clone(),
                tip: self.tip.clone(),
                found: self.joints.len(),
                names: self
                    .joints
                    .iter()
                    .map(|j| j.name.as_str())
                    .collect::<Vec<_>>()
                    .join(", "),
                expected: N,
            });
        }
        let mut torque = [0.0; N];
        let mut speed = [0.0; N];
        let mut lo = [0.0; N];
        let mut hi = [0.0; N];
        let mut fv = [0.0; N];
        let mut fc = [0.0; N];
        for (k, j) in self.joints.iter().enumerate() {
            let el = format!("joint `{}`", j.name);
            if !(j.effort > 0.0) || !j.effort.is_finite() {
                return Err(Error::invalid(
                    format!("{el} limit"),
                    format!("effort {} must be finite and > 0", j.effort),
                ));
            }
            if !(j.velocity > 0.0) || !j.velocity.is_finite() {
                return Err(Error::invalid(
                    format!("{el} limit"),
                    format!("velocity {} must be finite and > 0", j.velocity),
                ));
            }
            if !(j.lower < j.upper) {
                return Err(Error::invalid(
                    format!("{el} limit"),
                    format!("lower {} must be below upper {}", j.lower, j.upper),
                ));
            }
            if !(j.damping >= 0.0) || !(j.friction >= 0.0) {
                return Err(Error::invalid(
                    format!("{el} dynamics"),
                    format!(
                        "damping {} and friction {} must be >= 0",
                        j.damping, j.friction
                    ),
                ));
            }
            let n = j.axis.norm();
            if !((n - 1.0).abs() < 1e-9) {
                return Err(Error::invalid(
                    format!("{el} axis"),
                    format!("axis {:?} must be a unit vector", j.axis.as_slice()),
                ));
            }
            torque[k] = j.effort;
            speed[k] = j.velocity;
            lo[k] = j.lower;
            hi[k] = j.upper;
            fv[k] = j.damping;
            fc[k] = j.friction;
        }
        let (base, joints, to_core) = self.regroup();
        let mut body = [InertialParams::ZERO; N];
        let mut link_to_core = [Pose::IDENTITY; N];
        for (k, ((b, g), name)) in self
            .bodies
            .iter()
            .zip(to_core.iter())
            .zip(self.link_names.iter())
            .enumerate()
        {
            let in_core = b.transformed(&g.inverse());
            let li = LinkInertia {
                mass: in_core.mass,
                com: in_core.com,
                inertia_com: (in_core.inertia + in_core.inertia.transpose()) * 0.5,
            };
            body[k] = InertialParams::from_link(&li, u8::try_from(k + 1).unwrap_or(u8::MAX))
                .map_err(|e| Error::Core {
                    element: format!("link `{name}` inertial"),
                    source: e,
                })?;
            link_to_core[k] = *g;
        }
        let mut jarr = [Joint::from_dh(&vcc_core::robot::DhJoint::new(0.0, 0.0, 0.0, 0.0)); N];
        for (o, j) in jarr.iter_mut().zip(joints.iter()) {
            *o = *j;
        }
        let chain = Chain::from_joints(
            &base,
            &jarr,
            &body,
            &Friction {
                viscous: JointVec::<N>::from(fv),
                coulomb: JointVec::<N>::from(fc),
            },
            &self.gravity,
            &JointLimits {
                torque: JointVec::<N>::from(torque),
                speed: JointVec::<N>::from(speed),
            },
            &PositionLimits {
                min: JointVec::<N>::from(lo),
                max: JointVec::<N>::from(hi),
            },
        )
        .map_err(|e| Error::Core {
            element: format!("arm `{}`..`{}`", self.base, self.tip),
            source: e,
        })?;
        Ok(ConvertedN {
            chain,
            link_to_core,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn align_z_takes_z_to_the_axis() {
        for u in [
            Vec3::x(),
            -Vec3::x(),
            Vec3::y(),
            -Vec3::y(),
            Vec3::z(),
            -Vec3::z(),
            Vec3::new(0.3, -0.4, 0.5).normalize(),
            Vec3::new(0.0, 0.0, -1.0 + 1e-17),
        ] {
            let a = align_z(&u);
            assert!((a * Vec3::z() - u.normalize()).norm() < 1e-15, "{u}");
            assert!((a.transpose() * a - Mat3::identity()).norm() < 1e-15);
            assert!((a.determinant() - 1.0).abs() < 1e-15);
        }
    }

    #[test]
    fn merge_is_the_parallel_axis_sum() {
        let a = Body {
            mass: 1.0,
            com: Vec3::new(1.0, 0.0, 0.0),
            inertia: Mat3::zeros(),
        };
        let b = Body {
            mass: 1.0,
            com: Vec3::new(-1.0, 0.0, 0.0),
            inertia: Mat3::zeros(),
        };
        let m = a.merged(&b);
        assert_eq!(m.mass, 2.0);
        assert!(m.com.norm() < 1e-15);
        // two unit masses at +-1 on x: Iyy = Izz = 2, Ixx = 0
        assert!((m.inertia - Mat3::from_diagonal(&Vec3::new(0.0, 2.0, 2.0))).norm() < 1e-15);
    }
}
