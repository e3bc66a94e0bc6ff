//! The renderer's error type.

/// Renderer errors.
#[derive(Debug, thiserror::Error)]
pub enum RenderError {
    /// Bad scene or flag value.
    #[error("scene: {0}")]
    Scene(String),
    /// The volume cannot be rendered as described.
    #[error("volume: {0}")]
    Invalid(String),
    /// Reading a brick failed.
    #[error("brick read failed: {0}")]
    Read(String),
    /// Writing the image failed.
    #[error("output: {0}")]
    Output(String),
    /// The input cannot be opened as a container (the message names the file).
    #[error("{0}")]
    Input(String),
}

impl From<volbrick_film::FilmError> for RenderError {
    fn from(e: volbrick_film::FilmError) -> RenderError {
        RenderError::Output(e.0)
    }
}
