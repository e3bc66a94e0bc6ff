//! Levels 1 and 2 against the plainly written reference in tests/common (level rule of
//! docs/cli-contract.md): odd, prime and singleton dims, type extremes, float specials, components.
use crate::common;
use common::*;

/// Converts `bytes` (type `t`, dims `d`, `c` components) and checks every level against the
/// reference, returning the number of levels checked.
fn check_levels(t: &str, d: [usize; 3], c: usize, bytes: &[u8], brick: &str) -> usize {
    let dir = tempfile::tempdir().unwrap();
    let inp = dir.path().join("in.raw");
    std::fs::write(&inp, bytes).unwrap();
    let out = dir.path().join("v.vbk");
    let dims = format!("{},{},{}", d[0], d[1], d[2]);
    let comps = c.to_string();
    ok(&[
        "convert",
        s(&inp),
        "--dims",
        &dims,
        "--type",
        t,
        "--components",
        &comps,
        "--brick-size",
        brick,
        "--no-fsync",
        "-q",
        "-o",
        s(&out),
    ]);
    let j: serde_json::Value = serde_json::from_str(&ok(&["inspect", s(&out), "--json"])).unwrap();
    let levels = j["levels"].as_array().unwrap().len();
    let mut vals = decode(t, bytes);
    let mut dims = d;
    for l in 1..levels {
        let (mut nv, nd) = ref_level(&vals, dims, c, [true; 3]);
        if t == "f32" {
            // Each level is stored as f32: the next level starts from the rounded values.
            nv.iter_mut().for_each(|v| {
                if let V::F(f) = v {
                    *f = *f as f32 as f64;
                }
            });
        }
        let lj = &j["levels"][l]["dims"];
        assert_eq!(
            [
                lj[0].as_u64().unwrap() as usize,
                lj[1].as_u64().unwrap() as usize,
                lj[2].as_u64().unwrap() as usize
            ],
            nd,
            "{t} {d:?}: level {l} dims"
        );
        let back = dir.path().join(format!("l{l}.raw"));
        ok(&[
            "extract",
            s(&out),
            "--level",
            &l.to_string(),
            "-o",
            s(&back),
        ]);
        let got = decode(t, &std::fs::read(&back).unwrap());
        assert_same(t, &got, &nv, &format!("{t} {d:?} level {l}"));
        vals = nv;
        dims = nd;
    }
    levels
}

fn fill<T: Copy>(n: usize, f: impl Fn(usize) -> T, enc: impl Fn(T) -> Vec<u8>) -> Vec<u8> {
    (0..n).flat_map(|i| enc(f(i))).collect()
}

#[test]
fn odd_prime_and_singleton_dims() {
    for d in [
        [1, 1, 1],
        [1, 1, 137],
        [131, 1, 1],
        [1, 67, 1],
        [127, 131, 137],
        [17, 2, 33],
    ] {
        let n = d.iter().product::<usize>();
        let b = fill(
            n,
            |i| ((i * 2654435761) % 65521) as u16,
            |v| v.to_le_bytes().to_vec(),
        );
        let levels = check_levels("u16", d, 1, &b, "16");
        if d.iter().any(|&x| x > 16) {
            assert!(
                levels >= 3,
                "{d:?}: expected at least levels 0..2, got {levels}"
            );
        } else {
            assert_eq!(levels, 1);
        }
    }
}

#[test]
fn integer_type_extremes() {
    let d = [33, 5, 3];
    let n = 33 * 5 * 3;
    // Alternating min/max makes 2-voxel means land exactly on .5: ties to even are exercised.
    check_levels(
        "u8",
        d,
        1,
        &fill(n, |i| if i % 3 == 0 { 0u8 } else { 255 }, |v| vec![v]),
        "16",
    );
    check_levels(
        "i8",
        d,
        1,
        &fill(
            n,
            |i| if i % 2 == 0 { i8::MIN } else { i8::MAX },
            |v| v.to_le_bytes().to_vec(),
        ),
        "16",
    );
    check_levels(
        "u16",
        d,
        1,
        &fill(
            n,
            |i| if i % 5 < 2 { 0u16 } else { u16::MAX },
            |v| v.to_le_bytes().to_vec(),
        ),
        "16",
    );
    check_levels(
        "i16",
        d,
        1,
        &fill(
            n,
            |i| if i % 2 == 0 { i16::MIN } else { i16::MAX },
            |v| v.to_le_bytes().to_vec(),
        ),
        "16",
    );
    check_levels(
        "u32",
        d,
        1,
        &fill(
            n,
            |i| if i % 4 == 0 { 0 } else { u32::MAX },
            |v| v.to_le_bytes().to_vec(),
        ),
        "16",
    );
    check_levels(
        "i32",
        d,
        1,
        &fill(
            n,
            |i| if i % 2 == 0 { i32::MIN } else { i32::MAX },
            |v| v.to_le_bytes().to_vec(),
        ),
        "16",
    );
    check_levels(
        "u64",
        d,
        1,
        &fill(
            n,
            |i| if i % 3 == 0 { 0 } else { u64::MAX - i as u64 },
            |v| v.to_le_bytes().to_vec(),
        ),
        "16",
    );
    check_levels(
        "i64",
        d,
        1,
        &fill(
            n,
            |i| {
                if i % 2 == 0 {
                    i64::MIN
                } else {
                    i64::MAX - i as i64
                }
            },
            |v| v.to_le_bytes().to_vec(),
        ),
        "16",
    );
    check_levels(
        "i64",
        d,
        1,
        &fill(n, |_| i64::MIN, |v| v.to_le_bytes().to_vec()),
        "16",
    );
}

#[test]
fn float_extremes_and_specials() {
    let d = [33, 5, 3];
    let n = 33 * 5 * 3;
    // Near ±f32::MAX: the mean must not overflow to inf.
    check_levels(
        "f32",
        d,
        1,
        &fill(
            n,
            |i| if i % 7 == 0 { -3.4e38f32 } else { 3.4e38 },
            |v| v.to_le_bytes().to_vec(),
        ),
        "16",
    );
    check_levels(
        "f32",
        d,
        1,
        &fill(n, |_| f32::MAX, |v| v.to_le_bytes().to_vec()),
        "16",
    );
    // Denormals and signed zeros.
    check_levels(
        "f32",
        d,
        1,
        &fill(
            n,
            |i| f32::from_bits((i % 13) as u32) * if i % 2 == 0 { 1.0 } else { -1.0 },
            |v| v.to_le_bytes().to_vec(),
        ),
        "16",
    );
    check_levels(
        "f32",
        d,
        1,
        &fill(n, |_| -0.0f32, |v| v.to_le_bytes().to_vec()),
        "16",
    );
    // NaN (ignored by the mean unless the whole block is NaN) and ±Inf (IEEE: +Inf and -Inf → NaN).
    let special = |i: usize| match i % 11 {
        0 => f32::NAN,
        3 => f32::INFINITY,
        7 => f32::NEG_INFINITY,
        _ => (i % 100) as f32 * 0.25,
    };
    check_levels(
        "f32",
        d,
        1,
        &fill(n, special, |v| v.to_le_bytes().to_vec()),
        "16",
    );
    check_levels(
        "f32",
        d,
        1,
        &fill(n, |_| f32::NAN, |v| v.to_le_bytes().to_vec()),
        "16",
    );
    check_levels(
        "f64",
        d,
        1,
        &fill(n, |_| f64::MAX, |v| v.to_le_bytes().to_vec()),
        "16",
    );
    let big = 2f64.powi(1023);
    check_levels(
        "f64",
        d,
        1,
        &fill(
            n,
            |i| if i % 3 == 0 { big * 1.5 } else { -big },
            |v| v.to_le_bytes().to_vec(),
        ),
        "16",
    );
    // f32-representable values: the reference's plain f64 sum of them is exact.
    check_levels(
        "f64",
        d,
        1,
        &fill(
            n,
            |i| ((i as f32).sqrt() - 4.0) as f64,
            |v| v.to_le_bytes().to_vec(),
        ),
        "16",
    );
}

#[test]
fn multi_component_means_are_per_component() {
    let d = [35, 18, 5];
    let n = 35 * 18 * 5 * 3;
    check_levels(
        "u8",
        d,
        3,
        &fill(n, |i| ((i * 37) % 256) as u8, |v| vec![v]),
        "16",
    );
    check_levels(
        "f32",
        d,
        2,
        &fill(
            35 * 18 * 5 * 2,
            |i| (i % 17) as f32 - 8.5,
            |v| v.to_le_bytes().to_vec(),
        ),
        "16",
    );
}

#[test]
fn value_range_and_brick_min_max() {
    let dir = tempfile::tempdir().unwrap();
    let d = [40usize, 20, 20];
    let n = d.iter().product::<usize>();
    let vals: Vec<f32> = (0..n)
        .map(|i| {
            if i == 5 {
                f32::NAN
            } else {
                (i % 1000) as f32 - 100.0
            }
        })
        .collect();
    let inp = dir.path().join("f.raw");
    std::fs::write(
        &inp,
        vals.iter()
            .flat_map(|v| v.to_le_bytes())
            .collect::<Vec<u8>>(),
    )
    .unwrap();
    let out = dir.path().join("f.vbk");
    ok(&[
        "convert",
        s(&inp),
        "--dims",
        "40,20,20",
        "--type",
        "f32",
        "--brick-size",
        "16",
        "--no-fsync",
        "-q",
        "-o",
        s(&out),
    ]);
    let j: serde_json::Value =
        serde_json::from_str(&ok(&["inspect", s(&out), "--json", "--bricks"])).unwrap();
    assert_eq!(j["value_range"][0].as_f64().unwrap(), -100.0);
    assert_eq!(j["value_range"][1].as_f64().unwrap(), 899.0);
    // Brick [0,0,0] of level 0 holds voxel 5 (NaN): flagged, and its min/max exclude it.
    let b0 = &j["levels"][0]["brick_list"][0];
    assert_eq!(b0["grid"], serde_json::json!([0, 0, 0]));
    assert!(b0["flags"].as_array().unwrap().iter().any(|f| f == "nan"));
    // Its stored voxels: x 0..18 (16 + 2 ghosts, clamped at 0), y 0..18, z 0..18.
    let mut mn = f64::INFINITY;
    let mut mx = f64::NEG_INFINITY;
    for z in 0..18 {
        for y in 0..18 {
            for x in 0..18 {
                let v = vals[(z * 20 + y) * 40 + x];
                if !v.is_nan() {
                    mn = mn.min(v as f64);
                    mx = mx.max(v as f64);
                }
            }
        }
    }
    assert_eq!(b0["min"][0].as_f64().unwrap(), mn);
    assert_eq!(b0["max"][0].as_f64().unwrap(), mx);
}

#[test]
fn anisotropic_ct_halves_only_the_fine_axes() {
    let dir = tempfile::tempdir().unwrap();
    let d = [64usize, 64, 20];
    let b = fill(
        d.iter().product(),
        |i| (i % 4000) as i16 - 1024,
        |v| v.to_le_bytes().to_vec(),
    );
    let inp = dir.path().join("ct.raw");
    std::fs::write(&inp, &b).unwrap();
    let out = dir.path().join("ct.vbk");
    ok(&[
        "convert",
        s(&inp),
        "--dims",
        "64,64,20",
        "--type",
        "i16",
        "--spacing",
        "0.5,0.5,2",
        "--brick-size",
        "16",
        "--no-fsync",
        "-q",
        "-o",
        s(&out),
    ]);
    let j: serde_json::Value = serde_json::from_str(&ok(&["inspect", s(&out), "--json"])).unwrap();
    let dims: Vec<serde_json::Value> = j["levels"]
        .as_array()
        .unwrap()
        .iter()
        .map(|l| l["dims"].clone())
        .collect();
    let sp: Vec<serde_json::Value> = j["levels"]
        .as_array()
        .unwrap()
        .iter()
        .map(|l| l["spacing"].clone())
        .collect();
    assert_eq!(dims[1], serde_json::json!([32, 32, 20]));
    assert_eq!(sp[1], serde_json::json!([1.0, 1.0, 2.0]));
    // Level 1 has spacing 1, 1, 2: z is still more than √2 coarser, so only x and y halve again.
    assert_eq!(dims[2], serde_json::json!([16, 16, 20]));
    assert_eq!(sp[2], serde_json::json!([2.0, 2.0, 2.0]));
    // Now isotropic: every axis halves.
    assert_eq!(dims[3], serde_json::json!([8, 8, 10]));
    // Level origin: centre of the first block (level-0 index 0.5 on halved axes).
    assert_eq!(
        j["levels"][1]["origin"],
        serde_json::json!([0.25, 0.25, 0.0])
    );
    assert_eq!(
        j["levels"][2]["origin"],
        serde_json::json!([0.75, 0.75, 0.0])
    );
    assert_eq!(
        j["levels"][3]["origin"],
        serde_json::json!([1.75, 1.75, 1.0])
    );
    // And the values of level 1 follow the rule with z kept.
    let vals = decode("i16", &b);
    let (want, _) = ref_level(&vals, d, 1, [true, true, false]);
    let back = dir.path().join("l1.raw");
    ok(&["extract", s(&out), "--level", "1", "-o", s(&back)]);
    assert_same(
        "i16",
        &decode("i16", &std::fs::read(&back).unwrap()),
        &want,
        "anisotropic level 1",
    );
}
