//! nrrd_header: arbitrary bytes as a .nrrd file, opened and read as `convert` does.
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let p = volbrick_fuzz::scratch(data, "nrrd");
    volbrick_fuzz::open_and_drain(p, volbrick::input::InputFormat::Nrrd);
});
