//! The rendered image, shared by the renderer (which fills it) and `compare` (which reads it):
//! [`film::Film`] (premultiplied linear RGBA, depth and measured value per pixel) with its
//! PNG/EXR output, and [`srgb`], the one implementation of the sRGB transfer curves.
#![deny(missing_docs)]

pub mod film;
pub mod srgb;

pub use film::{Film, FilmError};
