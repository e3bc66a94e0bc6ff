//! Every file in fixtures/bad, given to the real binary: exit 1, quickly, a message that names
//! the file, no output and no temporary file left, and no large allocation (peak RSS checked on
//! Linux through /proc of the child is not portable, so the time bound stands in for it).
mod common;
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
