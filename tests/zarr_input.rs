//! OME-Zarr input: fixtures written by zarr-python and ome-zarr-py (fixtures/zarr/make_fixtures.py)
//! converted and checked against the generator's formula and geometry; broken stores fail with
//! exit 1 naming the file.
use crate::common;
use common::{ok, s, volbrick};
use std::path::{Path, PathBuf};

const DIMS: [usize; 3] = [20, 17, 13]; // x, y, z

fn formula(x: usize, y: usize, z: usize) -> u16 {
    ((x + 31 * y + 7 * z * z) % 65536) as u16
}

fn fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("fixtures/zarr")
        .join(name)
}

/// Converts `name` and returns level 0's voxels and the container's JSON summary.
fn convert(name: &str, dir: &Path) -> (Vec<u16>, serde_json::Value) {
    let vbk = dir.join(format!("{name}.vbk"));
    let raw = dir.join(format!("{name}.raw"));
    ok(&["convert", s(&fixture(name)), "-o", s(&vbk), "--quiet"]);
    ok(&["extract", s(&vbk), "--level", "0", "-o", s(&raw)]);
    let b = std::fs::read(&raw).unwrap();
    let v = b
        .chunks_exact(2)
        .map(|c| u16::from_le_bytes([c[0], c[1]]))
        .collect();
    let j: serde_json::Value = serde_json::from_str(&ok(&["inspect", s(&vbk), "--json"])).unwrap();
    (v, j)
}

fn check(v: &[u16], hole: Option<([usize; 3], [usize; 3])>) {
    assert_eq!(v.len(), DIMS[0] * DIMS[1] * DIMS[2]);
    for z in 0..DIMS[2] {
        for y in 0..DIMS[1] {
            for x in 0..DIMS[0] {
                let inside = hole.is_some_and(|(a, b)| {
                    (a[0]..b[0]).contains(&x)
                        && (a[1]..b[1]).contains(&y)
                        && (a[2]..b[2]).contains(&z)
                });
                let want = if inside { 0 } else { formula(x, y, z) };
                assert_eq!(
                    v[(z * DIMS[1] + y) * DIMS[0] + x],
                    want,
                    "voxel {x},{y},{z}"
                );
            }
        }
    }
}

fn check_geometry(j: &serde_json::Value) {
    let f = |k: &str| -> Vec<f64> {
        j[k].as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_f64().unwrap())
            .collect()
    };
    assert_eq!(f("dims"), vec![20.0, 17.0, 13.0]);
    // NGFF scale/translation are (z, y, x); volbrick's are (x, y, z).
    assert_eq!(f("spacing"), vec![0.5, 0.75, 2.5]);
    assert_eq!(f("origin"), vec![3.25, 12.5, -4.0]);
    assert_eq!(j["voxel_type"], "u16");
}

#[test]
fn ngff_04_and_05_from_zarr_python_read_as_level_0() {
    let dir = tempfile::tempdir().unwrap();
    for name in ["v04.ome.zarr", "v05.ome.zarr"] {
        let (v, j) = convert(name, dir.path());
        check(&v, None);
        check_geometry(&j);
    }
}

#[test]
fn missing_chunk_with_defined_fill_value_reads_as_it() {
    // Zarr v3 always defines fill_value (0 here): chunk (1,1,1) of shape (5,8,9) is absent.
    let dir = tempfile::tempdir().unwrap();
    let (v, _) = convert("missing_chunk_v3.ome.zarr", dir.path());
    check(&v, Some(([9, 8, 5], [18, 16, 10])));
}

fn fails(name: &str, needles: &[&str]) {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("x.vbk");
    let o = volbrick(&["convert", s(&fixture(name)), "-o", s(&out)]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{name}: {err}");
    for n in needles {
        assert!(err.contains(n), "{name}: `{n}` not in: {err}");
    }
    assert!(!out.exists());
}

#[test]
fn broken_metadata_and_undefined_missing_chunks_fail_naming_the_file() {
    fails(
        "bad_zarray.ome.zarr",
        &["bad_zarray.ome.zarr/0/.zarray", "shape"],
    );
    fails(
        "bad_zarr_json.ome.zarr",
        &["bad_zarr_json.ome.zarr/0/zarr.json", "JSON"],
    );
    fails(
        "missing_chunk.ome.zarr",
        &[
            "missing_chunk.ome.zarr/0/1.1.1",
            "missing",
            "fill_value: null",
        ],
    );
}

/// Level 0 of `name` converted and extracted, as raw little-endian bytes.
fn level0(name: &str, dir: &Path) -> Vec<u8> {
    let vbk = dir.join(format!("{name}.vbk"));
    let raw = dir.join(format!("{name}.raw"));
    ok(&["convert", s(&fixture(name)), "-o", s(&vbk), "--quiet"]);
    ok(&["extract", s(&vbk), "--level", "0", "-o", s(&raw)]);
    std::fs::read(&raw).unwrap()
}

#[test]
fn plain_arrays_in_other_encodings_read_as_zarr_python_wrote_them() {
    // fixtures/zarr/make_fixtures.py, items 5 and 6: v = x + 10y + 100z on 7×9×11 (x, y, z),
    // chunks 3×5×4 (x, y, z); one chunk of each has no file and reads as the fill value
    let dir = tempfile::tempdir().unwrap();
    let in_chunk = |x: usize, y: usize, z: usize, c: [usize; 3]| {
        x / 3 == c[0] && y / 5 == c[1] && z / 4 == c[2]
    };
    let be = level0("plain_be_v2.zarr", dir.path());
    let f32s = level0("plain_f32_v3.zarr", dir.path());
    let mut i = 0;
    for z in 0..11 {
        for y in 0..9 {
            for x in 0..7 {
                let v = x + 10 * y + 100 * z;
                let want = if in_chunk(x, y, z, [0, 0, 0]) {
                    7
                } else {
                    v as u16
                };
                assert_eq!(
                    u16::from_le_bytes([be[2 * i], be[2 * i + 1]]),
                    want,
                    "{x},{y},{z}"
                );
                let got = f32::from_le_bytes(f32s[4 * i..4 * i + 4].try_into().unwrap());
                if in_chunk(x, y, z, [1, 1, 1]) {
                    assert!(got.is_nan(), "{x},{y},{z}: {got}");
                } else {
                    assert_eq!(got, v as f32 / 4.0, "{x},{y},{z}");
                }
                i += 1;
            }
        }
    }
}
