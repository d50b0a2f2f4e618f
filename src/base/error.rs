//! The one error type of the crate. Every variant displays as a single line that names the
//! file, line or element at fault; [`Error::exit_code`] maps it to the process exit status.

use std::fmt;

#[derive(Debug)]
pub enum Error {
    /// Bad input from the user: a file, a scene, an option value. Exit status 2.
    Input(String),
    /// Something this machine cannot do (no EGL, no GPU, a texture too large). Exit status 1.
    Unavailable(String),
    /// Any other failure (I/O while writing results, a GL error). Exit status 1.
    Other(String),
    /// The GL context was lost (a GPU reset, `glGetGraphicsResetStatus`): nothing more can
    /// be drawn with it, a new one must be opened. Exit status 1.
    GpuLost(String),
}

pub type Result<T> = std::result::Result<T, Error>;

impl Error {
    pub fn input(msg: impl Into<String>) -> Error {
        Error::Input(msg.into())
    }
    pub fn unavailable(msg: impl Into<String>) -> Error {
        Error::Unavailable(msg.into())
    }
    pub fn other(msg: impl Into<String>) -> Error {
        Error::Other(msg.into())
    }
    pub fn gpu_lost(msg: impl Into<String>) -> Error {
        Error::GpuLost(msg.into())
    }
    /// Whether this is a lost GL context ([`Error::GpuLost`]): the session that gave it
    /// must be replaced by a new one.
    pub fn is_gpu_lost(&self) -> bool {
        matches!(self, Error::GpuLost(_))
    }
    pub fn exit_code(&self) -> u8 {
        match self {
            Error::Input(_) => 2,
            Error::Unavailable(_) | Error::Other(_) | Error::GpuLost(_) => 1,
        }
    }
}

impl fmt::Display for Error {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Error::Input(m) | Error::Unavailable(m) | Error::Other(m) | Error::GpuLost(m) => {
                f.write_str(m)
            }
        }
    }
}

impl std::error::Error for Error {}
