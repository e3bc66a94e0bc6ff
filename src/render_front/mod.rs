//! `volbrick render`'s front end: the flags ([`flags`]) → a [`RenderRequest`] checked once
//! ([`options`]) → the input opened or converted ([`input`]) → one library call,
//! [`crate::render::job::render`].
pub mod flags;
pub mod input;
pub mod options;

pub use flags::RenderArgs;
pub use options::{RenderRequest, RequestError};
