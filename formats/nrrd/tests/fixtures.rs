//! Every fixture in fixtures/nrrd against the reference recorded when it was made (SimpleITK
//! where it reads the file, else pynrrd), plus the bad files in fixtures/bad/nrrd-*.
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};
use volbrick_nrrd::{open, NrrdOptions};
use volbrick_source::conformance::{check_reference, json_references, reference_from_json};
use volbrick_source::{SourceError, VolumeSource};

fn dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../fixtures/nrrd")
}

fn bad_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../fixtures/bad")
}

fn options(r: &Value) -> NrrdOptions {
    NrrdOptions {
        timestep: r["options"]["timestep"].as_u64(),
    }
}

fn read_all(src: &mut dyn VolumeSource) -> Result<Vec<u8>, SourceError> {
    let h = src.header().clone();
    let mut out = vec![0u8; h.total_bytes() as usize];
    let sb = h.slice_bytes() as usize;
    for z in 0..h.dims[2] {
        let s = z as usize * sb;
        src.read_slab(z..z + 1, &mut out[s..s + sb])?;
    }
    Ok(out)
}

#[test]
fn every_fixture_matches_its_reference() {
    let refs = json_references(&dir());
    assert!(refs.len() >= 50, "only {} fixtures", refs.len());
    for (name, r) in &refs {
        let path = dir().join(r["file"].as_str().unwrap());
        let opts = options(r);
        let reference = reference_from_json(&dir(), name, r);
        check_reference(
            name,
            || Box::new(open(&path, &opts).unwrap_or_else(|e| panic!("{name}: {e}"))),
            &reference,
        );
    }
}

#[test]
fn raw_payloads_are_random_access_compressed_are_forward_only() {
    let raw = open(&dir().join("sitk_u16.nrrd"), &NrrdOptions::default()).unwrap();
    assert!(raw.is_random_access());
    let mut raw = raw;
    let sb = raw.header().slice_bytes() as usize;
    let mut last = vec![0u8; sb];
    raw.read_slab(2..3, &mut last).unwrap();
    let expected = std::fs::read(dir().join("ref/sitk_u16.raw")).unwrap();
    assert_eq!(last, expected[2 * sb..3 * sb]);

    let mut gz = open(&dir().join("sitk_u16_gz.nrrd"), &NrrdOptions::default()).unwrap();
    assert!(!gz.is_random_access());
    let e = gz.read_slab(1..2, &mut last).unwrap_err();
    assert!(
        matches!(
            e,
            SourceError::OutOfOrder {
                expected: 0,
                got: 1
            }
        ),
        "{e}"
    );
}

#[test]
fn multi_file_list_is_random_access() {
    let mut s = open(&dir().join("hand_list.nhdr"), &NrrdOptions::default()).unwrap();
    assert!(s.is_random_access());
    let sb = s.header().slice_bytes() as usize;
    let expected = std::fs::read(dir().join("ref/hand_list.raw")).unwrap();
    let mut buf = vec![0u8; 2 * sb];
    s.read_slab(1..3, &mut buf).unwrap();
    assert_eq!(buf, expected[sb..]);
}

#[test]
fn metadata_keeps_space_content_and_key_values() {
    let s = open(&dir().join("hand_aliases.nrrd"), &NrrdOptions::default()).unwrap();
    let md = &s.header().metadata;
    assert_eq!(md.get("nrrd.space").map(String::as_str), Some("RAS"));
    assert_eq!(
        md.get("nrrd.content").map(String::as_str),
        Some("alias test")
    );
    assert_eq!(
        md.get("nrrd.key.mykey").map(String::as_str),
        Some("my value")
    );
    let s = open(&dir().join("unu_make_ras.nrrd"), &NrrdOptions::default()).unwrap();
    assert_eq!(
        s.header().metadata.get("nrrd.content").map(String::as_str),
        Some("unu make test")
    );
}

#[test]
fn time_steps_need_a_choice_and_a_valid_one() {
    let p = dir().join("pynrrd_time_last.nrrd");
    let e = open(&p, &NrrdOptions::default()).unwrap_err().to_string();
    assert!(e.contains("4 time steps") && e.contains("sizes"), "{e}");
    let e = open(&p, &NrrdOptions { timestep: Some(4) })
        .unwrap_err()
        .to_string();
    assert!(e.contains("time step 4") && e.contains("0 to 3"), "{e}");
    // Different time steps of the time-fastest file are different volumes.
    let a = read_all(
        &mut open(
            &dir().join("pynrrd_time_first.nrrd"),
            &NrrdOptions { timestep: Some(0) },
        )
        .unwrap(),
    )
    .unwrap();
    let b = read_all(
        &mut open(
            &dir().join("pynrrd_time_first.nrrd"),
            &NrrdOptions { timestep: Some(2) },
        )
        .unwrap(),
    )
    .unwrap();
    assert_ne!(a, b);
}

#[test]
fn bad_files_fail_fast_with_clear_errors() {
    // (file, words the message must contain besides the file name)
    let cases: &[(&str, &[&str])] = &[
        ("nrrd-truncated.nrrd", &["truncated"]),
        ("nrrd-corrupt-gzip.nrrd", &["gzip"]),
        ("nrrd-truncated-gzip.nrrd", &["gzip"]),
        ("nrrd-absurd-size.nrrd", &["limit", "sizes"]),
        (
            "nrrd-missing-datafile.nhdr",
            &["data file", "does-not-exist.raw"],
        ),
        ("nrrd-unknown-encoding.nrrd", &["encoding", "zrl"]),
        ("nrrd-empty.nrrd", &["empty"]),
        ("nrrd-bad-sizes.nrrd", &["sizes"]),
        ("nrrd-no-endian.nrrd", &["endian"]),
        ("nrrd-unknown-type.nrrd", &["type", "quaternion"]),
        ("nrrd-4d-no-timestep.nrrd", &["time step"]),
        ("nrrd-bad-text.nrrd", &["text", "`x`"]),
        ("nrrd-header-only.nrrd", &["truncated"]),
    ];
    let mut seen = 0;
    for entry in std::fs::read_dir(bad_dir()).unwrap() {
        let n = entry.unwrap().file_name().into_string().unwrap();
        if n.starts_with("nrrd-") {
            seen += 1;
            assert!(
                cases.iter().any(|(c, _)| *c == n),
                "bad fixture {n} has no test case"
            );
        }
    }
    assert_eq!(seen, cases.len());
    for (file, words) in cases {
        let p = bad_dir().join(file);
        let t = Instant::now();
        let r = open(&p, &NrrdOptions::default()).and_then(|mut s| read_all(&mut s));
        let e = match r {
            Ok(_) => panic!("{file}: accepted"),
            Err(e) => e.to_string(),
        };
        assert!(
            t.elapsed() < Duration::from_secs(2),
            "{file}: took {:?}",
            t.elapsed()
        );
        eprintln!("{file}: {e}");
        assert!(
            e.contains(file),
            "{file}: message does not name the file: {e}"
        );
        for w in *words {
            assert!(e.contains(w), "{file}: message lacks `{w}`: {e}");
        }
    }
}

#[test]
fn truncated_and_corrupted_copies_never_panic() {
    let tmp = tempfile::tempdir().unwrap();
    let names = [
        "sitk_u16_gz.nrrd",
        "pynrrd_bzip2_i16.nrrd",
        "pynrrd_ascii_f32.nrrd",
        "unu_save_hex.nrrd",
        "sitk_f64.nrrd",
        "sitk_vec3_u8_gz.nrrd",
        "pynrrd_time_first.nrrd",
        "pynrrd_time_last_gz.nrrd",
        "hand_aliases.nrrd",
    ];
    let opts = NrrdOptions { timestep: Some(1) };
    let mut failures = 0;
    for name in names {
        let data = std::fs::read(dir().join(name)).unwrap();
        let p = tmp.path().join(name);
        let mut variants: Vec<Vec<u8>> =
            [0, 8, 20, 60, data.len() / 3, data.len() / 2, data.len() - 1]
                .iter()
                .map(|&n| data[..n.min(data.len())].to_vec())
                .collect();
        for k in 0..24usize {
            let mut d = data.clone();
            let i = (k * 7919 + 13) % d.len();
            d[i] ^= 0xA5;
            variants.push(d);
        }
        for v in variants {
            std::fs::write(&p, &v).unwrap();
            let t = Instant::now();
            let r = open(&p, &opts).and_then(|mut s| read_all(&mut s));
            assert!(t.elapsed() < Duration::from_secs(2), "{name}: slow");
            if let Err(e) = r {
                failures += 1;
                assert!(e.to_string().contains(name), "{name}: {e}");
            }
        }
    }
    // Most of the damaged copies are rejected (a flipped byte inside raw voxels is not).
    assert!(failures > names.len() * 7, "{failures} failures");
}
