//! The one error type of `vcc-core`.
//!
//! Every variant is `Copy` and carries the offending number where there is one, so a real-time
//! caller can report it without formatting on the hot path.

use core::fmt;

/// Result alias used throughout `vcc-core`.
pub type Result<T> = core::result::Result<T, Error>;

/// Everything that can go wrong in the VCC model, the IBVS baseline and the servo laws.
///
/// No variant owns heap data; the enum is `#[non_exhaustive]` so that later versions can add
/// failure modes without breaking callers.
#[non_exhaustive]
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Error {
    /// An input (pixel, point, gain, parameter) was NaN or infinite.
    NonFinite,
    /// A point is behind a real camera or too close to its centre plane: its depth `Z` (m, along
    /// that camera's optical axis) is below the configured minimum (docs/method.md §2.4, default
    /// 0.05 m). `camera` is 0 for the left camera, 1 for the right.
    BehindCamera {
        /// Which camera: 0 = left, 1 = right.
        camera: u8,
        /// The measured depth `Z` in m.
        depth: f64,
    },
    /// A point is at or beyond the virtual camera's focal plane `D = 0` (docs/method.md §2.4): its
    /// virtual depth `D` (m) is below the configured margin (default 0.02 m). `u_rv` is a pole there.
    BeyondVirtualFocalPlane {
        /// The virtual depth `D = r3 . (p - c_r)` in m.
        depth: f64,
    },
    /// A matrix that must be inverted has a condition number above the configured limit
    /// (docs/method.md §2.4: 1e6 for `J_X`; §7: 1e4 for the robot Jacobian).
    IllConditioned {
        /// The 2-norm condition number `s_max / s_min` (or an estimate of it).
        cond: f64,
    },
    /// A matrix was exactly (numerically) singular: a zero pivot in an LU factorisation.
    Singular,
    /// A singular value decomposition did not converge in its iteration budget (docs/method.md §5).
    SvdNotConverged {
        /// The convergence measure left (dimensionless): for the one-sided Jacobi SVD of
        /// `ibvs::pinv_svd`, the largest `|a_p . a_q| / (||a_p|| ||a_q||)` over column pairs.
        residual: f64,
    },
    /// The left ray is parallel to the constant-`u_rv` plane, so the closed-form inverse
    /// (docs/method.md §2.3) has no unique solution.
    ParallelRays,
    /// Three marker corners do not span a plane (two coincide or all three are collinear), so
    /// no visual or metric frame can be built (docs/method.md §4.2).
    DegenerateFrame,
    /// The Brown-Conrady undistortion fixed point (docs/method.md §2.5) did not converge within its
    /// iteration budget (20 iterations, step 1e-12).
    UndistortionDiverged,
    /// A configuration value is outside its allowed range (for example a non-positive focal
    /// length, a non-orthonormal rotation or a non-positive gain).
    InvalidParameter,
    /// The stereo rig is degenerate for the VCC model: its baseline is parallel to the virtual
    /// camera's y axis `r2`, so `det J_X = 0` everywhere (docs/method.md §2.4).
    DegenerateRig,
    /// The option needs the paper's frame `0_w` (`b_y = 0`, `z_l > 0`, `z_rv > 0`, docs/method.md §2.1,
    /// §4.1) and this rig has none.
    NoPaperFrame,
    /// A link of a robot chain has a negative mass (kg) (docs/method.md §7, §8). `link` is the DH link
    /// number, 1-based (link i moves with DH frame {i}).
    NegativeMass {
        /// DH link number, 1..=6.
        link: u8,
        /// The offending mass in kg.
        mass: f64,
    },
    /// A link's inertia is not that of a physical rigid body (docs/method.md §7, §8): the tensor about
    /// the CoM (kg m^2, {i} axes) is not symmetric, a principal moment is negative or violates the
    /// triangle inequality `I_a + I_b >= I_c`, or a massless link has a non-zero first moment
    /// `m c`. `link` is the DH link number, 1-based.
    InvalidInertia {
        /// DH link number, 1..=6.
        link: u8,
    },
    /// The joint-space mass matrix `M(q)` (kg m^2) is not numerically positive definite, so its
    /// Cholesky factorisation and the forward dynamics fail (docs/method.md §7, §8).
    NotPositiveDefinite,
    /// The robot's geometric Jacobian `J(q)` has a 2-norm condition number above the configured
    /// limit (docs/method.md §7, default 1e4): the arm is at or near a kinematic singularity (UR5:
    /// `q3 = 0`, `q5 = 0` or the shoulder), so the visual Jacobian `J_s = J_img Ad J(q)` is not
    /// inverted.
    RobotSingular {
        /// `cond(J(q))` (`s_max / s_min`; infinite at an exact singularity).
        cond: f64,
    },
}

impl fmt::Display for Error {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            Error::NonFinite => f.write_str("non-finite input (NaN or infinity)"),
            Error::BehindCamera { camera, depth } => write!(
                f,
                "point behind or too close to the {} camera (depth {depth} m)",
                if camera == 0 { "left" } else { "right" }
            ),
            Error::BeyondVirtualFocalPlane { depth } => write!(
                f,
                "point at or beyond the virtual focal plane (virtual depth {depth} m)"
            ),
            Error::IllConditioned { cond } => write!(f, "ill-conditioned matrix (cond {cond:e})"),
            Error::Singular => f.write_str("singular matrix"),
            Error::SvdNotConverged { residual } => write!(
                f,
                "singular value decomposition did not converge (residual {residual:e})"
            ),
            Error::ParallelRays => f.write_str("left ray parallel to the virtual-camera plane"),
            Error::DegenerateFrame => f.write_str("degenerate marker frame (corners collinear)"),
            Error::UndistortionDiverged => f.write_str("lens undistortion did not converge"),
            Error::InvalidParameter => f.write_str("parameter out of range"),
            Error::DegenerateRig => {
                f.write_str("baseline parallel to the virtual y axis: J_X singular everywhere")
            }
            Error::NoPaperFrame => {
                f.write_str("this rig has no paper frame (needs b_y = 0, z_l > 0)")
            }
            Error::NegativeMass { link, mass } => {
                write!(f, "link {link} has a negative mass ({mass} kg)")
            }
            Error::InvalidInertia { link } => {
                write!(f, "link {link} has a physically inconsistent inertia")
            }
            Error::NotPositiveDefinite => f.write_str("mass matrix not positive definite"),
            Error::RobotSingular { cond } => {
                write!(f, "robot Jacobian near a singularity (cond {cond:e})")
            }
        }
    }
}

impl core::error::Error for Error {}

/// Returns `Err(Error::NonFinite)` unless every element of `x` is finite.
pub(crate) fn finite<R: nalgebra::Dim, C: nalgebra::Dim, S: nalgebra::RawStorage<f64, R, C>>(
    x: &nalgebra::Matrix<f64, R, C, S>,
) -> Result<()> {
    if x.iter().all(|v| v.is_finite()) {
        Ok(())
    } else {
        Err(Error::NonFinite)
    }
}
