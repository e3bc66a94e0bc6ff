//! Convert, then extract level 0: byte-identical to the input, for every voxel type and both
//! byte orders (the big-endian file is the byte-swapped little-endian one).
use crate::common;
use common::*;

const TYPES: [(&str, usize); 10] = [
    ("u8", 1),
    ("i8", 1),
    ("u16", 2),
    ("i16", 2),
    ("u32", 4),
    ("i32", 4),
    ("u64", 8),
    ("i64", 8),
    ("f32", 4),
    ("f64", 8),
];

fn pattern(n: usize, w: usize) -> Vec<u8> {
    // Deterministic pseudo-random bytes (xorshift), so every byte position varies.
    let mut x = 0x9E3779B97F4A7C15u64;
    (0..n * w)
        .map(|_| {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            (x >> 24) as u8
        })
        .collect()
}

#[test]
fn every_type_and_endian_round_trips_level0() {
    let dir = tempfile::tempdir().unwrap();
    let dims = [19usize, 7, 23];
    let n = dims.iter().product::<usize>();
    for (t, w) in TYPES {
        let le = pattern(n, w);
        let mut be = le.clone();
        be.chunks_exact_mut(w).for_each(|c| c.reverse());
        for (endian, bytes) in [("little", &le), ("big", &be)] {
            let inp = dir.path().join(format!("{t}-{endian}.raw"));
            std::fs::write(&inp, bytes).unwrap();
            let out = dir.path().join(format!("{t}-{endian}.vbk"));
            let back = dir.path().join(format!("{t}-{endian}-l0.raw"));
            ok(&[
                "convert",
                s(&inp),
                "--dims",
                "19,7,23",
                "--type",
                t,
                "--endian",
                endian,
                "--brick-size",
                "16",
                "--no-fsync",
                "-q",
                "-o",
                s(&out),
            ]);
            ok(&["verify", s(&out)]);
            ok(&["extract", s(&out), "--level", "0", "-o", s(&back)]);
            let got = std::fs::read(&back).unwrap();
            assert!(
                got == le,
                "{t} {endian}: level 0 differs from the little-endian input"
            );
        }
    }
}

#[test]
fn header_bytes_and_components_round_trip() {
    let dir = tempfile::tempdir().unwrap();
    let body = pattern(9 * 5 * 4 * 3, 2);
    let mut file = vec![0xEEu8; 77];
    file.extend_from_slice(&body);
    let inp = dir.path().join("rgb.raw");
    std::fs::write(&inp, &file).unwrap();
    let out = dir.path().join("rgb.vbk");
    ok(&[
        "convert",
        s(&inp),
        "--dims",
        "9,5,4",
        "--type",
        "u16",
        "--components",
        "3",
        "--header-bytes",
        "77",
        "--no-fsync",
        "-q",
        "-o",
        s(&out),
    ]);
    let back = dir.path().join("l0.raw");
    ok(&["extract", s(&out), "-o", s(&back)]);
    assert!(std::fs::read(&back).unwrap() == body);
    let j: serde_json::Value = serde_json::from_str(&ok(&["inspect", s(&out), "--json"])).unwrap();
    assert_eq!(j["components"], 3);
    assert_eq!(j["voxel_type"], "u16");
}

#[test]
fn region_extract_matches_the_input_box() {
    let dir = tempfile::tempdir().unwrap();
    let d = [40usize, 35, 33];
    let body = pattern(d.iter().product(), 2);
    let inp = dir.path().join("v.raw");
    std::fs::write(&inp, &body).unwrap();
    let out = dir.path().join("v.vbk");
    ok(&[
        "convert",
        s(&inp),
        "--dims",
        "40,35,33",
        "--type",
        "i16",
        "--brick-size",
        "16",
        "--no-fsync",
        "-q",
        "-o",
        s(&out),
    ]);
    let back = dir.path().join("r.raw");
    ok(&[
        "extract",
        s(&out),
        "--region",
        "3,15,14:37,34,33",
        "-o",
        s(&back),
    ]);
    let got = std::fs::read(&back).unwrap();
    let mut want = Vec::new();
    for z in 14..33 {
        for y in 15..34 {
            let o = ((z * d[1] + y) * d[0] + 3) * 2;
            want.extend_from_slice(&body[o..o + 34 * 2]);
        }
    }
    assert!(got == want, "region differs");
}
