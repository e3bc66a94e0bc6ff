//! tiff_file: arbitrary bytes as a .tif file, opened and read as `convert` does.
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let p = volbrick_fuzz::scratch(data, "tif");
    volbrick_fuzz::open_and_drain(p, volbrick::input::InputFormat::Tiff);
});
