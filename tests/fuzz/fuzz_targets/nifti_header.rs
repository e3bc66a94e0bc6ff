//! nifti_header: arbitrary bytes as a .nii file, opened and read as `convert` does.
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let p = volbrick_fuzz::scratch(data, "nii");
    volbrick_fuzz::open_and_drain(p, volbrick::input::InputFormat::Nifti);
});
