//! container: arbitrary bytes as a .vbk (superblock, header, index, metadata, bricks): opened
//! leniently and verified, as `verify` does, then strictly and read as `extract` does.
#![no_main]
use libfuzzer_sys::fuzz_target;
use std::sync::Arc;
use volbrick::container::{ContainerReader, RegionSource};

fuzz_target!(|data: &[u8]| {
    let p = volbrick_fuzz::scratch(data, "vbk");
    if let Ok(r) = ContainerReader::open_lenient(&p) {
        let _ = r.verify();
    }
    if let Ok(r) = ContainerReader::open(&p) {
        let r = Arc::new(r);
        for l in 0..r.header().plan.levels().len() {
            if let Ok(mut src) = RegionSource::level(r.clone(), l) {
                volbrick_fuzz::drain(&mut src);
            }
        }
    }
});
