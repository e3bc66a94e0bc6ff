//! volbrick: streaming bricked multiresolution containers for large 3D scans.
//!
//! Data flow: a reader ([`volbrick_source::VolumeSource`]) → the streaming pyramid builder
//! ([`pyramid`]) → the container writer ([`container`]) → the container reader, which is itself a
//! `VolumeSource` for any level, feeding `inspect`, `verify`, `extract` and the renderer.
#![deny(missing_docs)]

/// `println!` that never panics: a closed stdout drops the text (see [`term::say`]).
#[allow(unused_macros)]
macro_rules! outln {
    () => { $crate::term::say(format_args!("")) };
    ($($t:tt)*) => { $crate::term::say(format_args!($($t)*)) };
}

/// `eprintln!` that never panics: a closed stderr drops the text (see [`term::say_err`]).
#[allow(unused_macros)]
macro_rules! errln {
    ($($t:tt)*) => { $crate::term::say_err(format_args!($($t)*)) };
}

pub mod batch;
pub mod convert;
pub mod extract;
pub mod fingerprint;
pub mod input;
pub mod inspect;
pub mod regress;
pub mod render;
pub mod render_front;
pub mod term;
pub mod tradeoff;
pub mod zarr_export;

pub use volbrick_compare as compare;
pub use volbrick_container as container;
pub use volbrick_opener as opener;
pub use volbrick_output as tempfiles;
pub use volbrick_pyramid as pyramid;
pub use volbrick_source as source;
