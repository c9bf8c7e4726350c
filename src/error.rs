//! The typed errors of arlight. Every variant names what went wrong, the file or value, and
//! what was expected; the CLI prints it on one line and exits 2 for bad input, 1 otherwise.

use std::path::PathBuf;

/// Every error the library returns.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// Bad input from the user: a file, a value or an option (exit code 2).
    #[error("{0}")]
    Input(String),
    /// A file that cannot be read or written (exit code 2 when reading input).
    #[error("{path}: {what}")]
    File { path: PathBuf, what: String },
    /// No usable Vulkan device or driver (exit code 2: the machine lacks what arlight needs).
    #[error("{0}")]
    NoDevice(String),
    /// A Vulkan call failed; `context` names the call and the stage in flight.
    #[error("Vulkan error in {context}: {result}")]
    Vulkan {
        context: String,
        result: ash::vk::Result,
    },
    /// A kernel's shader does not match what the host declares for it (found at start-up).
    #[error("kernel {kernel}: {mismatch}")]
    Kernel {
        kernel: &'static str,
        mismatch: crate::gpu::Mismatch,
    },
    /// An internal failure (exit code 1).
    #[error("{0}")]
    Internal(String),
}

impl Error {
    /// A bad-input error from any message.
    pub fn input(msg: impl Into<String>) -> Self {
        Error::Input(msg.into())
    }

    /// A file error: `path` and what was expected or what failed.
    pub fn file(path: impl Into<PathBuf>, what: impl Into<String>) -> Self {
        Error::File {
            path: path.into(),
            what: what.into(),
        }
    }

    /// The CLI's exit code for this error: 2 for bad input, 1 for an internal failure.
    pub fn exit_code(&self) -> i32 {
        match self {
            Error::Input(_) | Error::File { .. } | Error::NoDevice(_) => 2,
            Error::Vulkan { .. } | Error::Kernel { .. } | Error::Internal(_) => 1,
        }
    }
}

/// The library's result type.
pub type Result<T> = std::result::Result<T, Error>;

/// Maps a `vk::Result` at its call site to an [`Error::Vulkan`] naming the call.
pub(crate) trait VkContext<T> {
    fn vk(self, context: &str) -> Result<T>;
}

impl<T> VkContext<T> for std::result::Result<T, ash::vk::Result> {
    fn vk(self, context: &str) -> Result<T> {
        self.map_err(|result| Error::Vulkan {
            context: context.to_string(),
            result,
        })
    }
}
