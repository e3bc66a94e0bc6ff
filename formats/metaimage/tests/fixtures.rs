//! Every fixture in fixtures/metaimage against the reference SimpleITK recorded when it was made,
//! plus the bad files in fixtures/bad/metaimage-*.
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};
use volbrick_metaimage::{open, MetaImageOptions};
use volbrick_source::conformance::{check_reference, json_references, reference_from_json};
use volbrick_source::{SourceError, VolumeSource};

fn dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../fixtures/metaimage")
}

fn bad_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../fixtures/bad")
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

fn opts() -> MetaImageOptions {
    MetaImageOptions::default()
}

#[test]
fn every_fixture_matches_its_reference() {
    let refs = json_references(&dir());
    assert!(refs.len() >= 40, "only {} fixtures", refs.len());
    for (name, r) in &refs {
        let path = dir().join(r["file"].as_str().unwrap());
        let reference = reference_from_json(&dir(), name, r);
        check_reference(
            name,
            || Box::new(open(&path, &opts()).unwrap_or_else(|e| panic!("{name}: {e}"))),
            &reference,
        );
    }
}

#[test]
fn raw_is_random_access_compressed_is_forward_only() {
    let mut raw = open(&dir().join("sitk_u16.mha"), &opts()).unwrap();
    assert!(raw.is_random_access());
    let sb = raw.header().slice_bytes() as usize;
    let mut last = vec![0u8; sb];
    raw.read_slab(2..3, &mut last).unwrap();
    let expected = std::fs::read(dir().join("ref/sitk_u16.raw")).unwrap();
    assert_eq!(last, expected[2 * sb..]);
    let mut z = open(&dir().join("sitk_u16_z.mha"), &opts()).unwrap();
    assert!(!z.is_random_access());
    assert!(matches!(
        z.read_slab(1..2, &mut last),
        Err(SourceError::OutOfOrder {
            expected: 0,
            got: 1
        })
    ));
}

#[test]
fn anatomical_orientation_is_recorded_not_applied() {
    let s = open(&dir().join("hand_aliases.mha"), &opts()).unwrap();
    assert_eq!(
        s.header()
            .metadata
            .get("metaimage.AnatomicalOrientation")
            .map(String::as_str),
        Some("RAI")
    );
}

#[test]
fn bad_files_fail_fast_with_clear_errors() {
    let cases: &[(&str, &[&str])] = &[
        ("metaimage-truncated.mha", &["truncated"]),
        ("metaimage-corrupt-zlib.mha", &["zlib"]),
        ("metaimage-absurd-size.mha", &["limit", "DimSize"]),
        (
            "metaimage-missing-datafile.mhd",
            &["ElementDataFile", "does-not-exist.raw"],
        ),
        (
            "metaimage-unknown-type.mha",
            &["ElementType", "MET_FLOAT_MATRIX"],
        ),
        ("metaimage-bad-compressed.mha", &["CompressedData", "Maybe"]),
        ("metaimage-no-datafile.mha", &["ElementDataFile"]),
        ("metaimage-ndims4.mha", &["NDims"]),
        ("metaimage-bad-dimsize.mha", &["DimSize"]),
        ("metaimage-empty.mha", &["empty"]),
    ];
    let mut seen = 0;
    for entry in std::fs::read_dir(bad_dir()).unwrap() {
        let n = entry.unwrap().file_name().into_string().unwrap();
        if n.starts_with("metaimage-") {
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
        let r = open(&p, &opts()).and_then(|mut s| read_all(&mut s));
        let e = match r {
            Ok(_) => panic!("{file}: accepted"),
            Err(e) => e.to_string(),
        };
        eprintln!("{file}: {e}");
        assert!(
            t.elapsed() < Duration::from_secs(2),
            "{file}: took {:?}",
            t.elapsed()
        );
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
        "sitk_u16_z.mha",
        "sitk_vec3_f32_z.mha",
        "hand_text.mha",
        "hand_msb_f32.mha",
        "hand_zlib_nosize.mha",
        "hand_gzip.mha",
        "hand_array.mha",
    ];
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
            let r = open(&p, &opts()).and_then(|mut s| read_all(&mut s));
            assert!(t.elapsed() < Duration::from_secs(2), "{name}: slow");
            if let Err(e) = r {
                failures += 1;
                assert!(e.to_string().contains(name), "{name}: {e}");
            }
        }
    }
    assert!(failures > names.len() * 7, "{failures} failures");
}
