//! The container reader runs the same conformance suite as every format reader: level 0 and a
//! region of it, as `VolumeSource`s, deliver the input voxels in any slab pattern.
use crate::common;
use common::*;
use std::sync::Arc;
use volbrick::container::{ContainerReader, RegionSource};
use volbrick::source::conformance::check_source;

#[test]
fn container_levels_conform() {
    let dir = tempfile::tempdir().unwrap();
    let d = [45usize, 38, 41];
    let n = d.iter().product::<usize>() * 2;
    let body: Vec<u8> = (0..n).map(|i| ((i * 7919) % 253) as u8).collect();
    let inp = dir.path().join("v.raw");
    std::fs::write(&inp, &body).unwrap();
    let out = dir.path().join("v.vbk");
    ok(&[
        "convert",
        s(&inp),
        "--dims",
        "45,38,41",
        "--type",
        "i16",
        "--brick-size",
        "16",
        "--no-fsync",
        "-q",
        "-o",
        s(&out),
    ]);
    let r = Arc::new(ContainerReader::open(&out).unwrap());
    check_source(
        "vbk level 0",
        || Box::new(RegionSource::level(r.clone(), 0).unwrap()),
        &body,
    );
    // A region that crosses brick boundaries on every axis.
    let (a, b) = ([5u64, 14, 15], [40u64, 35, 33]);
    let mut want = Vec::new();
    for z in a[2]..b[2] {
        for y in a[1]..b[1] {
            let o = ((z as usize * d[1] + y as usize) * d[0] + a[0] as usize) * 2;
            want.extend_from_slice(&body[o..o + (b[0] - a[0]) as usize * 2]);
        }
    }
    check_source(
        "vbk region",
        || Box::new(RegionSource::region(r.clone(), 0, a, b).unwrap()),
        &want,
    );
    // Bad requests are errors, not panics.
    assert!(RegionSource::level(r.clone(), 99).is_err());
    assert!(RegionSource::region(r.clone(), 0, [0, 0, 0], [46, 1, 1]).is_err());
}
