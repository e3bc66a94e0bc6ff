//! The renderer is the `volbrick-render` crate, re-exported here; its front end (flags, the
//! checked request, the input) is [`crate::render_front`].
pub use volbrick_render::*;
