//! The one error type of `vcc-rig`.
//!
//! Every variant's `Display` is self-contained: it names the file, the field (as a dotted TOML
//! key path such as `right.intrinsics.fx`) and the offending value, so a caller can print it as it
//! is. Wrapped errors are therefore part of the message and not exposed again through
//! [`std::error::Error::source`] (printing the chain would repeat them).

use std::path::PathBuf;

/// Result alias used throughout `vcc-rig`.
pub type Result<T> = std::result::Result<T, Error>;

/// Everything that can go wrong reading a rig: files, TOML, YAML and XML, field values,
/// implausible units, rigs the VCC model refuses, unknown rig names.
#[non_exhaustive]
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// A file could not be read (missing, unreadable, not UTF-8).
    #[error("cannot read `{}`: {cause}", path.display())]
    Io {
        /// The file that was being read.
        path: PathBuf,
        /// The operating system's error.
        cause: std::io::Error,
    },
    /// The text is not valid TOML or does not match the rig-file schema (unknown, missing or
    /// mistyped field). toml's message gives the line, the column and the key.
    #[error(transparent)]
    Toml(#[from] toml::de::Error),
    /// The text is not valid YAML or XML (calibration import, [`crate::import`]); the message
    /// gives the line and the column where known.
    #[error("invalid {format}: {message}")]
    Syntax {
        /// `YAML` or `XML`.
        format: &'static str,
        /// The parser's message.
        message: String,
    },
    /// A field has a value outside its allowed range, or the fields contradict each other.
    #[error("{field}: {message}")]
    InvalidField {
        /// Dotted key path of the field, e.g. `right.intrinsics.fx`.
        field: String,
        /// What is wrong with it, including the value that was given.
        message: String,
    },
    /// A length of the rig is implausible in its declared unit (docs: [`crate::units`]), most
    /// often a calibration saved in millimetres read as metres. The message names the unit that
    /// would be plausible and how to declare it (`units = "mm"`).
    #[error("{field}: {message}")]
    Units {
        /// Dotted key path of the field, e.g. `T` or `extrinsics.right.centre`.
        field: String,
        /// The length, the plausible range and the fix.
        message: String,
        /// The unit in which every length of the rig would be plausible, if there is one.
        suggested: Option<crate::units::LengthUnit>,
    },
    /// `vcc-core` refused the rig built from the file (for example a degenerate rig for the VCC
    /// model, docs/method.md §2.4).
    #[error("{field}: {message}: {cause}")]
    Rejected {
        /// Dotted key path of the field (or section) responsible.
        field: String,
        /// What the rejection means for this rig.
        message: String,
        /// The error reported by `vcc-core`.
        cause: vcc_core::Error,
    },
    /// A rig name is neither a built-in rig nor an existing file.
    #[error(
        "unknown rig `{name}`: not a built-in rig ({}) and no such file",
        vcc_core::rigs::BUILTIN_NAMES.join(", ")
    )]
    UnknownRig {
        /// The name or path that was given.
        name: String,
    },
    /// An error found in a particular file; the message starts with the file's path.
    #[error("{}: {inner}", path.display())]
    InFile {
        /// The file in which the error was found.
        path: PathBuf,
        /// The error itself.
        inner: Box<Error>,
    },
}

impl Error {
    /// An [`Error::InvalidField`] for `field`.
    pub fn invalid(field: impl Into<String>, message: impl Into<String>) -> Self {
        Error::InvalidField {
            field: field.into(),
            message: message.into(),
        }
    }

    /// The innermost error, looking through [`Error::InFile`].
    pub fn innermost(&self) -> &Error {
        match self {
            Error::InFile { inner, .. } => inner.innermost(),
            e => e,
        }
    }
}
