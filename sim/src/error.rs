//! The one error type of `vcc-sim`.
//!
//! Every variant's `Display` is self-contained: it names the file, the field (as a dotted TOML
//! key path such as `right.intrinsics.fx`) and the offending value, so a caller can print it as it
//! is. Wrapped errors are therefore part of the message and not exposed again through
//! [`std::error::Error::source`] (printing the chain would repeat them).

use std::path::PathBuf;

/// Result alias used throughout `vcc-sim`.
pub type Result<T> = std::result::Result<T, Error>;

/// Everything that can go wrong in `vcc-sim`: invalid arguments, rigs,
/// CSV output, core refusals and plots.
#[non_exhaustive]
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// A rig could not be read or was refused ([`vcc_rig`]).
    #[error(transparent)]
    Rig(#[from] vcc_rig::Error),
    /// A field or argument has a value outside its allowed range.
    #[error("{field}: {message}")]
    InvalidField {
        /// The field or argument, e.g. `n`.
        field: String,
        /// What is wrong with it, including the value that was given.
        message: String,
    },
    /// Writing CSV output failed (I/O error or a malformed record).
    #[error("CSV output: {0}")]
    Csv(csv::Error),
    /// A simulation could not start because `vcc-core` refused its inputs (for example the goal
    /// pose is not visible to both cameras).
    #[error("simulation set-up: {0}")]
    Core(vcc_core::Error),
    /// Drawing or writing a plot failed (for example the directory does not exist).
    #[error("plot `{}`: {message}", path.display())]
    Plot {
        /// The image that was being written.
        path: PathBuf,
        /// What went wrong.
        message: String,
    },
}

// Manual conversions (not `#[from]`): the wrapped error is part of the message, not a `source()`,
// so that printing the chain does not repeat it (see the module documentation).
impl From<csv::Error> for Error {
    fn from(e: csv::Error) -> Self {
        Error::Csv(e)
    }
}

impl From<vcc_core::Error> for Error {
    fn from(e: vcc_core::Error) -> Self {
        Error::Core(e)
    }
}

impl Error {
    /// An [`Error::InvalidField`] for `field`.
    pub fn invalid(field: impl Into<String>, message: impl Into<String>) -> Self {
        Error::InvalidField {
            field: field.into(),
            message: message.into(),
        }
    }
}
