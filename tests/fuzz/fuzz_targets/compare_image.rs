//! compare_image: arbitrary bytes as `compare`'s image input, PNG or OpenEXR by the first
//! byte's low bit (the loader then checks the magic).
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let ext = if data.first().is_some_and(|b| b & 1 == 1) {
        "exr"
    } else {
        "png"
    };
    let p = volbrick_fuzz::scratch(data, ext);
    if let Ok(r) = volbrick::compare::raster::load(&p) {
        let _ = r.channel_names();
    }
});
