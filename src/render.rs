//! The renderer is the `volbrick-render` crate, re-exported here; [`args`] (`render`'s flags,
//! the scene they give and the input they accept) stays in this crate because a non-container
//! input is converted in memory with [`crate::convert`] and the readers of [`crate::input`].
pub use volbrick_render::*;

pub mod args;
