//! What every fuzz target shares: the readers take paths, so each input is written to a file of
//! this process (in /dev/shm when it exists) under the extension the target needs, then opened
//! and read the way `convert` reads it.
#![deny(missing_docs)]
use std::path::PathBuf;
use volbrick::source::VolumeSource;

/// Writes `data` to this process's scratch file named `input.EXT` and returns its path.
pub fn scratch(data: &[u8], ext: &str) -> PathBuf {
    let base = if std::path::Path::new("/dev/shm").is_dir() {
        PathBuf::from("/dev/shm")
    } else {
        std::env::temp_dir()
    };
    let dir = base.join(format!("volbrick-fuzz-{}", std::process::id()));
    let _ = std::fs::create_dir_all(&dir);
    let p = dir.join(format!("input.{ext}"));
    std::fs::write(&p, data).expect("write the fuzz input");
    p
}

/// Reads the first slices of `src` one at a time, as `convert` does (at most 64 slices and
/// 16 MiB per slice, so that a valid header claiming a large volume stays cheap to fuzz).
pub fn drain(src: &mut dyn VolumeSource) {
    let h = src.header().clone();
    let sb = h.slice_bytes();
    if sb == 0 || sb > 16 << 20 {
        return;
    }
    let mut buf = vec![0u8; sb as usize];
    for z in 0..h.dims[2].min(64) {
        if src.read_slab(z..z + 1, &mut buf).is_err() {
            return;
        }
    }
}

/// Opens `path` as `format` through `convert`'s input layer and drains it.
pub fn open_and_drain(path: PathBuf, format: volbrick::input::InputFormat) {
    let opts = volbrick::input::InputOptions {
        format: Some(format),
        ..Default::default()
    };
    if let Ok(mut src) = volbrick::input::open_input(&[path], &opts) {
        drain(&mut *src);
    }
}
