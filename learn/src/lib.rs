//! vril-learn owns what is learned and what it is learned from: demonstration episodes on
//! disk (crash-safe MCAP files with Foxglove-schema protobuf messages), datasets built from
//! them, and the visuomotor policy network, its losses and its
//! training loop (burn), and the trained policy that turns an observation into a
//! control. It knows nothing of windows or physics stepping.

pub mod bench;
pub mod dataset;
pub mod episode;
pub mod labels;
pub mod policy;
pub mod train;

/// The observation a policy sees: defined once, in vril-sim, and stored as it is.
pub use vril_sim::observation::{CameraFrame, Observation};

/// Errors of episodes and datasets. Each names the file and what was wrong with it.
#[derive(Debug, thiserror::Error)]
pub enum LearnError {
    /// Reading or writing a file failed.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// The error.
        source: std::io::Error,
    },
    /// A configuration, flag or data set that cannot be used as given.
    #[error("{0}")]
    Config(String),
    /// A file is not a readable vril episode (corrupt, truncated, foreign, wrong shapes).
    #[error("{path}: {msg}")]
    Format {
        /// The file.
        path: String,
        /// What was wrong.
        msg: String,
    },
}

impl LearnError {
    pub(crate) fn io(path: &std::path::Path, source: std::io::Error) -> Self {
        Self::Io {
            path: path.display().to_string(),
            source,
        }
    }

    pub(crate) fn format(path: &std::path::Path, msg: impl Into<String>) -> Self {
        Self::Format {
            path: path.display().to_string(),
            msg: msg.into(),
        }
    }
}
