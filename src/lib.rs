//! volbrick: streaming bricked multiresolution containers for large 3D scans.
//!
//! Data flow: a reader ([`volbrick_source::VolumeSource`]) → the streaming pyramid builder
//! ([`pyramid`]) → the container writer ([`container`]) → the container reader, which is itself a
//! `VolumeSource` for any level, feeding `inspect`, `verify`, `extract` and the renderer.
#![deny(missing_docs)]

pub mod batch;
pub mod compare;
pub mod container;
pub mod convert;
pub mod extract;
pub mod input;
pub mod inspect;
pub mod pyramid;
pub mod regress;
pub mod render;
pub mod tempfiles;
pub mod zarr_export;

pub use volbrick_source as source;
