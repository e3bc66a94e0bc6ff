//! Uncompressed payloads go through the shared 16 MiB aligned reader (RawSource::from_header).
use std::path::Path;
use volbrick_nifti::{open, NiftiOptions};
use volbrick_source::aligned::read_stats;
use volbrick_source::VolumeSource;

#[test]
fn uncompressed_reads_use_aligned_requests() {
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../fixtures/nifti/nib_f64_be.nii");
    let len = std::fs::metadata(&p).unwrap().len();
    let before = read_stats();
    let mut s = open(&p, &NiftiOptions::default()).unwrap();
    let h = s.header().clone();
    let mut buf = vec![0u8; h.total_bytes() as usize];
    s.read_slab(0..h.dims[2], &mut buf).unwrap();
    let after = read_stats();
    // One aligned request from offset 0 covers this small file (it ends before 16 MiB).
    assert_eq!(after.requests - before.requests, 1);
    assert_eq!(after.aligned_requests - before.aligned_requests, 1);
    assert_eq!(after.aligned_bytes - before.aligned_bytes, len);
}
