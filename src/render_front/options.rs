//! `render`'s flags checked once, before any file is read: [`RenderRequest::new`] is the one
//! place every value a user sets is checked (the output's kind, the scene's counts and numbers
//! through [`crate::render::Scene::check`], the subframe count), with errors naming the flag
//! that set a value, or the scene field when the scene file did.
use super::flags::{flag_of, RenderArgs};
use crate::render::progressive;
use crate::render::RenderOptions;
use std::path::PathBuf;

/// Why the flags cannot be rendered.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RequestError {
    /// A flag's value is out of range or the flags contradict each other (exit code 2); the
    /// message names the flag.
    #[error("{0}")]
    Usage(String),
    /// The scene (its file, or a file it names) cannot be read or is out of range; the message
    /// names the file or the scene field.
    #[error("{0}")]
    Scene(String),
}

/// A `render` invocation, checked: the library's options and where the images go.
#[derive(Debug, Clone)]
pub struct RenderRequest {
    /// The scene and the worker count, checked ([`RenderOptions::new`]).
    pub options: RenderOptions,
    /// The output of each frame (`-o`, or `NAME_0000.EXT`, … for a turntable).
    pub frame_paths: Vec<PathBuf>,
    /// `--progressive`: the folder and the subframe count.
    pub progressive: Option<(PathBuf, u32)>,
}

impl RenderRequest {
    /// Checks the flags `a` and the scene they give.
    pub fn new(a: &RenderArgs) -> Result<RenderRequest, RequestError> {
        let usage = |m: String| Err(RequestError::Usage(m));
        let ext = a
            .output
            .extension()
            .and_then(|e| e.to_str())
            .map(|e| e.to_ascii_lowercase());
        if !matches!(ext.as_deref(), Some("png") | Some("exr")) {
            return usage(format!(
                "output {} must end in .png or .exr",
                a.output.display()
            ));
        }
        if a.depth && ext.as_deref() == Some("png") {
            return usage(format!(
                "--depth adds a Z channel to EXR output; PNG has none ({})",
                a.output.display()
            ));
        }
        let progressive = match &a.progressive {
            Some(dir) => {
                let n = a.subframes.unwrap_or(progressive::DEFAULT_SUBFRAMES);
                if let Err(m) = progressive::check_subframes(n) {
                    return usage(format!("--subframes: {m}"));
                }
                Some((dir.clone(), n))
            }
            None => None,
        };
        let scene = a.scene().map_err(|e| RequestError::Scene(e.to_string()))?;
        let options =
            RenderOptions::new(scene, a.threads).map_err(|e| match flag_of(a, e.field) {
                Some(flag) => RequestError::Usage(format!("{flag}: {}", e.message)),
                None => RequestError::Scene(format!("scene: {}", e.message)),
            })?;
        let frames = options.scene().frames.unwrap_or(1);
        let frame_paths = (0..frames).map(|i| a.frame_path(i, frames)).collect();
        Ok(RenderRequest {
            options,
            frame_paths,
            progressive,
        })
    }
}
