//! The one error type of vcc-arm: every variant names the file element that is wrong.

use thiserror::Error;

/// What went wrong reading an arm description.
#[derive(Debug, Error)]
pub enum Error {
    /// The file could not be read.
    #[error("cannot read {path}: {source}")]
    Io {
        /// The path.
        path: String,
        /// The I/O error.
        source: std::io::Error,
    },
    /// urdf-rs rejected the XML (syntax, a missing required attribute, a number that does not parse).
    #[error("URDF: {0}")]
    Urdf(String),
    /// The TOML could not be parsed into the expected structure.
    #[error("TOML: {0}")]
    Toml(String),
    /// A link is the child of two joints, or the joints form a cycle.
    #[error("URDF: the joints form a loop or a second parent: {0}")]
    Loop(String),
    /// The tree has no root, or more than one.
    #[error("URDF: {0}")]
    Root(String),
    /// The tip link named by the user is not in the file.
    #[error("URDF: tip link `{tip}` not found (links: {known})")]
    MissingTip {
        /// The requested tip link.
        tip: String,
        /// The links the file has (comma separated).
        known: String,
    },
    /// A movable joint leaves the base-to-tip path: the arm is not a serial chain.
    #[error("URDF: non-serial branch: {kind} joint `{joint}` leaves the chain at link `{link}`")]
    Branch {
        /// The offending joint.
        joint: String,
        /// Its kind.
        kind: String,
        /// The chain link it hangs off.
        link: String,
    },
    /// A joint type the chain cannot model (floating, planar, spherical).
    #[error("URDF: joint `{joint}` has unsupported type {kind}")]
    UnsupportedJoint {
        /// The joint.
        joint: String,
        /// Its type.
        kind: String,
    },
    /// The chain does not have the number of movable joints the core chain takes.
    #[error(
        "{what}: the chain from `{base}` to `{tip}` has {found} movable joints ({names}); the core chain takes exactly {expected}"
    )]
    JointCount {
        /// URDF or DH.
        what: String,
        /// The base link.
        base: String,
        /// The tip link.
        tip: String,
        /// Movable joints found.
        found: usize,
        /// Their names.
        names: String,
        /// Joints the core needs.
        expected: usize,
    },
    /// A link has zero mass but a non-zero inertia tensor.
    #[error("link `{link}`: zero mass with a non-zero inertia tensor ({inertia:?} kg m^2)")]
    ZeroMassWithInertia {
        /// The link.
        link: String,
        /// `[ixx, ixy, ixz, iyy, iyz, izz]`.
        inertia: [f64; 6],
    },
    /// A named element has a value out of range.
    #[error("{element}: {problem}")]
    Invalid {
        /// The element (e.g. "joint `shoulder_pan_joint` limit").
        element: String,
        /// What is wrong with it.
        problem: String,
    },
    /// vcc-core refused the resulting chain (names the link or parameter).
    #[error("{element}: rejected by the core: {source}")]
    Core {
        /// The element.
        element: String,
        /// The core's error.
        source: vcc_core::Error,
    },
}

/// `Result` with [`enum@Error`].
pub type Result<T> = std::result::Result<T, Error>;

impl Error {
    /// An [`Error::Invalid`].
    pub(crate) fn invalid(element: impl Into<String>, problem: impl Into<String>) -> Self {
        Error::Invalid {
            element: element.into(),
            problem: problem.into(),
        }
    }
}
