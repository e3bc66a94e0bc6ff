//! Every file in fixtures/bad, given to the real binary: exit 1, quickly, a message that names
//! the file, no output and no temporary file left, and no large allocation (peak RSS checked on
//! Linux through /proc of the child is not portable, so the time bound stands in for it).
use crate::common;
use common::*;
use std::time::{Duration, Instant};

#[test]
fn every_bad_fixture_fails_cleanly() {
    let bad = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/bad");
    let dir = tempfile::tempdir().unwrap();
    let mut n = 0;
    let mut entries: Vec<_> = std::fs::read_dir(&bad)
        .unwrap()
        .flatten()
        .map(|e| e.path())
        .collect();
    entries.sort();
    for p in entries {
        let name = p.file_name().unwrap().to_string_lossy().into_owned();
        if name.ends_with(".raw") || name.ends_with(".img") || name.starts_with('.') {
            continue; // data files of detached headers
        }
        let out = dir.path().join("out.vbk");
        let t = Instant::now();
        let o = volbrick(&["convert", s(&p), "-o", s(&out), "-q"]);
        let took = t.elapsed();
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(1), "{name}: exit code; stderr: {err}");
        assert!(took < Duration::from_secs(5), "{name}: took {took:?}");
        assert!(
            err.contains(&name) || err.contains("fixtures/bad"),
            "{name}: message does not name the file: {err}"
        );
        assert!(!err.contains("panicked"), "{name}: panic: {err}");
        let left: Vec<_> = std::fs::read_dir(dir.path()).unwrap().flatten().collect();
        assert!(left.is_empty(), "{name}: left {left:?}");
        n += 1;
    }
    assert!(n >= 40, "only {n} bad fixtures");
}

/// Where the payload of an attached-header NRRD or MHA starts.
fn payload_start(bytes: &[u8]) -> usize {
    let nrrd = bytes.windows(2).position(|w| w == b"\n\n").map(|p| p + 2);
    let mha = bytes
        .windows(24)
        .position(|w| w == b"ElementDataFile = LOCAL\n")
        .map(|p| p + 24);
    nrrd.or(mha).expect("attached header")
}

/// Regression (hardening item 1): corrupt gzip (NRRD), bzip2 (NRRD) and zlib (MetaImage)
/// payloads of files written by SimpleITK and teem were converted into wrong voxels with exit 0.
/// A flip in the middle of the stream, in its trailer checksum, or bytes appended after it now
/// fail `convert` with exit 1, naming the file, leaving nothing behind.
#[test]
fn corrupt_compressed_payloads_fail_convert() {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures");
    let dir = tempfile::tempdir().unwrap();
    let sources = [
        ("nrrd/sitk_u16_gz.nrrd", "gzip", 8usize),
        ("nrrd/sitk_f64_gz.nrrd", "gzip", 2),
        ("nrrd/unu_save_bzip2.nrrd", "bzip2", 2),
        ("nrrd/pynrrd_bzip2_i16.nrrd", "bzip2", 3),
        ("metaimage/sitk_u16_z.mha", "zlib", 4),
        ("metaimage/sitk_f32_z.mha", "zlib", 1),
    ];
    let mut trials = 0;
    for (rel, codec, trailer_back) in sources {
        let good = std::fs::read(root.join(rel)).unwrap();
        let ext = if rel.ends_with(".mha") { "mha" } else { "nrrd" };
        let start = payload_start(&good);
        let len = good.len() - start;
        let mut variants = Vec::new();
        for k in 1..4 {
            let mut c = good.clone();
            c[start + k * len / 4] ^= 0x55;
            variants.push((format!("middle byte {k}/4 flipped"), c));
        }
        let mut c = good.clone();
        c[good.len() - trailer_back] ^= 0x01;
        variants.push((format!("{codec} checksum flipped"), c));
        variants.push((
            "data appended".into(),
            [good.clone(), b"XXXX".to_vec()].concat(),
        ));
        // The unmodified file converts (so the variants fail for their corruption alone).
        let out = dir.path().join("good.vbk");
        ok(&["convert", s(&root.join(rel)), "-o", s(&out), "-q"]);
        std::fs::remove_file(&out).unwrap();
        for (what, bytes) in variants {
            let name = format!("corrupt-{codec}-{trials}.{ext}");
            let input = dir.path().join(&name);
            std::fs::write(&input, &bytes).unwrap();
            let out = dir.path().join("out.vbk");
            let o = volbrick(&["convert", s(&input), "-o", s(&out), "-q"]);
            let err = String::from_utf8_lossy(&o.stderr);
            assert_eq!(
                o.status.code(),
                Some(1),
                "{rel}, {what}: exit code; stderr: {err}"
            );
            assert!(
                err.contains(&name),
                "{rel}, {what}: message does not name the file: {err}"
            );
            assert!(!err.contains("panicked"), "{rel}, {what}: {err}");
            assert!(!out.exists(), "{rel}, {what}: output left behind");
            std::fs::remove_file(&input).unwrap();
            trials += 1;
        }
    }
    let left: Vec<_> = std::fs::read_dir(dir.path()).unwrap().flatten().collect();
    assert!(left.is_empty(), "left {left:?}");
    assert_eq!(trials, 30);
}
