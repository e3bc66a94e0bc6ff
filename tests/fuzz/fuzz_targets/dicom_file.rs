//! dicom_file: arbitrary bytes as one DICOM file, opened as a series of it and read to slices.
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let p = volbrick_fuzz::scratch(data, "dcm");
    volbrick_fuzz::open_and_drain(p, volbrick::input::InputFormat::Dicom);
});
