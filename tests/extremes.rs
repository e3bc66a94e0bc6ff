//! Numerics at the extremes through the whole pipeline (raw → `convert` → pyramid → `render` →
//! `compare`): type limits, huge, tiny, NaN and infinite voxels, opacity 0 and 1 everywhere,
//! sampling rates 1e-3 and 1e3, 1×1×1 and 1×1×N volumes, extreme anisotropy, 1×1 and the
//! largest allowed images. Nothing may panic (exit 101) or write a NaN pixel; a request that
//! cannot be honoured fails with a message naming the field.
use crate::common;
use common::{s, volbrick};
use std::path::{Path, PathBuf};

const MODES: [&str; 6] = ["dvr", "tf2d", "iso", "clearview", "mip", "slice"];

/// Writes `bytes` as a raw volume and converts it; returns the container.
fn convert(
    dir: &Path,
    name: &str,
    dims: [u64; 3],
    ty: &str,
    bytes: &[u8],
    extra: &[&str],
) -> PathBuf {
    let raw = dir.join(format!("{name}.raw"));
    std::fs::write(&raw, bytes).unwrap();
    let out = dir.join(format!("{name}.vbk"));
    let d = format!("{},{},{}", dims[0], dims[1], dims[2]);
    let mut args = vec![
        "convert",
        s(&raw),
        "-o",
        s(&out),
        "--dims",
        &d,
        "--type",
        ty,
        "--quiet",
        "--no-fsync",
    ];
    args.extend_from_slice(extra);
    let o = volbrick(&args);
    assert!(
        o.status.success(),
        "{name}: convert failed: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    let v = volbrick(&["verify", s(&out)]);
    assert!(
        v.status.success(),
        "{name}: verify failed: {}",
        String::from_utf8_lossy(&v.stderr)
    );
    out
}

/// Renders `vbk` to EXR with `args`; asserts success and that every pixel value is finite and
/// alpha lies in [0, 1]. Returns the raster.
fn render_ok(vbk: &Path, out: &Path, args: &[&str]) -> volbrick::compare::raster::Raster {
    let mut a = vec!["render", s(vbk), "-o", s(out), "--force"];
    a.extend_from_slice(args);
    let o = volbrick(&a);
    assert!(
        o.status.success(),
        "render {args:?} of {}: exit {:?}: {}",
        vbk.display(),
        o.status.code(),
        String::from_utf8_lossy(&o.stderr)
    );
    let r = volbrick::compare::raster::load(out).unwrap();
    for c in &r.channels {
        let bad = c.data.iter().filter(|v| !v.is_finite()).count();
        assert_eq!(
            bad,
            0,
            "render {args:?} of {}: {bad} non-finite {} values",
            vbk.display(),
            c.name
        );
        if c.name == "A" {
            assert!(
                c.data.iter().all(|&a| (0.0..=1.0).contains(&a)),
                "render {args:?}: alpha outside [0, 1]"
            );
        }
    }
    r
}

/// Renders every mode to EXR at a small size.
fn every_mode(vbk: &Path, dir: &Path, extra: &[&str]) {
    for m in MODES {
        let out = dir.join(format!("{m}.exr"));
        let mut a = vec!["--mode", m, "--size", "24x20"];
        a.extend_from_slice(extra);
        render_ok(vbk, &out, &a);
    }
}

fn ramp<T>(n: usize, f: impl Fn(usize) -> T) -> Vec<T> {
    (0..n).map(f).collect()
}

fn le<T: Copy>(v: &[T], to: impl Fn(T) -> Vec<u8>) -> Vec<u8> {
    v.iter().flat_map(|&x| to(x)).collect()
}

#[test]
fn integer_type_limits_render_in_every_mode() {
    let d = tempfile::tempdir().unwrap();
    let n = 9 * 7 * 5;
    // alternating minimum and maximum of each type, plus a zero run: the value range is the type's
    let alt = |i: usize| i % 3;
    let cases: Vec<(&str, Vec<u8>)> = vec![
        ("u8", ramp(n, |i| [0u8, 255, 128][alt(i)])),
        (
            "i8",
            le(&ramp(n, |i| [i8::MIN, i8::MAX, 0][alt(i)]), |x| {
                x.to_le_bytes().to_vec()
            }),
        ),
        (
            "u16",
            le(&ramp(n, |i| [0u16, u16::MAX, 1][alt(i)]), |x| {
                x.to_le_bytes().to_vec()
            }),
        ),
        (
            "i16",
            le(&ramp(n, |i| [i16::MIN, i16::MAX, 0][alt(i)]), |x| {
                x.to_le_bytes().to_vec()
            }),
        ),
        (
            "u32",
            le(&ramp(n, |i| [0u32, u32::MAX, 7][alt(i)]), |x| {
                x.to_le_bytes().to_vec()
            }),
        ),
        (
            "i32",
            le(&ramp(n, |i| [i32::MIN, i32::MAX, 0][alt(i)]), |x| {
                x.to_le_bytes().to_vec()
            }),
        ),
        (
            "u64",
            le(&ramp(n, |i| [0u64, u64::MAX, 3][alt(i)]), |x| {
                x.to_le_bytes().to_vec()
            }),
        ),
        (
            "i64",
            le(&ramp(n, |i| [i64::MIN, i64::MAX, 0][alt(i)]), |x| {
                x.to_le_bytes().to_vec()
            }),
        ),
    ];
    for (ty, bytes) in cases {
        let vbk = convert(d.path(), ty, [9, 7, 5], ty, &bytes, &[]);
        // the container's value range is the type's extremes, exactly
        let j: serde_json::Value =
            serde_json::from_slice(&volbrick(&["inspect", s(&vbk), "--json"]).stdout).unwrap();
        let range = j["value_range"].as_array().unwrap();
        let (lo, hi) = match ty {
            "u8" => (0.0, 255.0),
            "i8" => (-128.0, 127.0),
            "u16" => (0.0, 65535.0),
            "i16" => (-32768.0, 32767.0),
            "u32" => (0.0, u32::MAX as f64),
            "i32" => (i32::MIN as f64, i32::MAX as f64),
            "u64" => (0.0, u64::MAX as f64),
            _ => (i64::MIN as f64, i64::MAX as f64),
        };
        assert_eq!(range[0].as_f64().unwrap(), lo, "{ty}: min");
        assert_eq!(range[1].as_f64().unwrap(), hi, "{ty}: max");
        every_mode(&vbk, d.path(), &[]);
    }
}

#[test]
fn huge_tiny_nan_and_infinite_floats_give_finite_pixels() {
    let d = tempfile::tempdir().unwrap();
    let n = 11 * 6 * 5;
    let special = [
        3.4e38f32,
        -3.4e38,
        f32::MAX,
        f32::MIN,
        1e-45, // the smallest denormal
        -1e-45,
        f32::MIN_POSITIVE,
        f32::NAN,
        f32::INFINITY,
        f32::NEG_INFINITY,
        0.0,
        1.0,
    ];
    let v = ramp(n, |i| special[i % special.len()]);
    let vbk = convert(
        d.path(),
        "f32x",
        [11, 6, 5],
        "f32",
        &le(&v, |x| x.to_le_bytes().to_vec()),
        &[],
    );
    every_mode(&vbk, d.path(), &[]);
    // only huge finite values and denormals (no NaN or Inf to skip): the range spans ±3.4e38
    let finite = ramp(n, |i| [3.4e38f32, -3.4e38, 1e-45, -1e-45, 0.0][i % 5]);
    let vbk = convert(
        d.path(),
        "f32h",
        [11, 6, 5],
        "f32",
        &le(&finite, |x| x.to_le_bytes().to_vec()),
        &[],
    );
    every_mode(&vbk, d.path(), &[]);
    let denormal = ramp(n, |i| [1e-45f32, 2e-45, 0.0][i % 3]);
    let vbk = convert(
        d.path(),
        "f32d",
        [11, 6, 5],
        "f32",
        &le(&denormal, |x| x.to_le_bytes().to_vec()),
        &[],
    );
    every_mode(&vbk, d.path(), &[]);
    // f64 beyond f32's range
    let big = ramp(n, |i| [1e300f64, -1e300, 5e-324, f64::NAN][i % 4]);
    let vbk = convert(
        d.path(),
        "f64",
        [11, 6, 5],
        "f64",
        &le(&big, |x| x.to_le_bytes().to_vec()),
        &[],
    );
    every_mode(&vbk, d.path(), &[]);
}

#[test]
fn opacity_zero_and_one_everywhere() {
    let d = tempfile::tempdir().unwrap();
    let v = ramp(16 * 16 * 16, |i| (i % 251) as u8);
    let vbk = convert(d.path(), "ramp", [16, 16, 16], "u8", &v, &[]);
    // α = 0 everywhere: the background, exactly (given as transparent black)
    let r = render_ok(
        &vbk,
        &d.path().join("a0.exr"),
        &[
            "--tf-point",
            "0:1,1,1:0",
            "--tf-point",
            "255:1,1,1:0",
            "--size",
            "16x16",
            "--background",
            "0,0,0,0",
        ],
    );
    for c in &r.channels {
        if ["R", "G", "B", "A"].contains(&c.name.as_str()) {
            assert!(
                c.data.iter().all(|&x| x == 0.0),
                "α = 0: channel {} not empty",
                c.name
            );
        }
    }
    // α = 1 everywhere: every pixel that meets the volume is opaque white
    let r = render_ok(
        &vbk,
        &d.path().join("a1.exr"),
        &[
            "--tf-point",
            "0:1,1,1:1",
            "--tf-point",
            "255:1,1,1:1",
            "--size",
            "16x16",
            "--projection",
            "orthographic",
            "--background",
            "0,0,0,0",
            "--shading",
            "off",
        ],
    );
    let a = r.channel("A").unwrap();
    let opaque = a.data.iter().filter(|&&x| x == 1.0).count();
    assert!(opaque > 0, "α = 1: no opaque pixel");
    let rch = r.channel("R").unwrap();
    for (i, &al) in a.data.iter().enumerate() {
        if al == 1.0 {
            assert!(
                (rch.data[i] - 1.0).abs() < 1e-6,
                "α = 1: pixel {i} red {}",
                rch.data[i]
            );
        }
    }
}

#[test]
fn sampling_rates_far_from_one_converge_or_are_refused_clearly() {
    let d = tempfile::tempdir().unwrap();
    let v = ramp(20 * 20 * 20, |i| ((i * 7) % 256) as u8);
    let vbk = convert(d.path(), "noise", [20, 20, 20], "u8", &v, &[]);
    for rate in ["0.001", "1000"] {
        render_ok(
            &vbk,
            &d.path().join(format!("r{rate}.exr")),
            &["--sampling-rate", rate, "--size", "12x12"],
        );
        render_ok(
            &vbk,
            &d.path().join(format!("m{rate}.exr")),
            &["--sampling-rate", rate, "--size", "12x12", "--mode", "iso"],
        );
    }
    // beyond the documented bounds: refused naming the field
    for rate in ["0", "-1", "nan", "1e9"] {
        let o = volbrick(&[
            "render",
            s(&vbk),
            "-o",
            s(&d.path().join("x.png")),
            "--force",
            &format!("--sampling-rate={rate}"),
        ]);
        let err = String::from_utf8_lossy(&o.stderr).to_lowercase();
        assert!(
            matches!(o.status.code(), Some(1) | Some(2)),
            "rate {rate}: exit {:?}",
            o.status.code()
        );
        assert!(
            err.contains("sampling"),
            "rate {rate}: message does not name the field: {err}"
        );
    }
}

#[test]
fn single_voxel_and_single_column_volumes() {
    let d = tempfile::tempdir().unwrap();
    let one = convert(
        d.path(),
        "one",
        [1, 1, 1],
        "u16",
        &1000u16.to_le_bytes(),
        &[],
    );
    every_mode(&one, d.path(), &[]);
    let col = ramp(37, |i| (i as u16) * 1000);
    let colv = convert(
        d.path(),
        "col",
        [1, 1, 37],
        "u16",
        &le(&col, |x| x.to_le_bytes().to_vec()),
        &[],
    );
    every_mode(&colv, d.path(), &[]);
    let row = ramp(53, |i| (i * 4) as u8);
    let rowv = convert(d.path(), "row", [53, 1, 1], "u8", &row, &[]);
    every_mode(&rowv, d.path(), &[]);
    // the pyramid of 1×1×37 halves only z: 37 → 19 → 10 → 5 → 3 → 2 → 1
    let j: serde_json::Value =
        serde_json::from_slice(&volbrick(&["inspect", s(&colv), "--json"]).stdout).unwrap();
    let dz: Vec<u64> = j["levels"]
        .as_array()
        .unwrap()
        .iter()
        .map(|l| l["dims"][2].as_u64().unwrap())
        .collect();
    assert_eq!(dz[0], 37);
    for w in dz.windows(2) {
        assert_eq!(w[1], w[0].div_ceil(2), "z sizes {dz:?}");
    }
}

#[test]
fn extreme_anisotropy_renders_and_slices_exactly() {
    let d = tempfile::tempdir().unwrap();
    let (nx, ny, nz) = (24usize, 24usize, 6usize);
    let v = ramp(nx * ny * nz, |i| ((i / (nx * ny)) * 40) as u8); // value = 40 × z
    let vbk = convert(
        d.path(),
        "aniso",
        [24, 24, 6],
        "u8",
        &v,
        &["--spacing", "0.01,0.01,10"],
    );
    every_mode(&vbk, d.path(), &[]);
    // an axial slice through voxel centres of z = 3 holds the value 120 everywhere; the window
    // gives the display grey g = 120/255, which the EXR holds as linear light (sRGB decoded)
    let r = render_ok(
        &vbk,
        &d.path().join("slice.exr"),
        &[
            "--mode",
            "slice",
            "--slice",
            "axial",
            "--slice-index",
            "3",
            "--size",
            "16x16",
            "--window",
            "127.5,255",
        ],
    );
    let red = r.channel("R").unwrap();
    let inside: Vec<f32> = red.data.iter().copied().filter(|&x| x > 0.0).collect();
    assert!(!inside.is_empty());
    let g: f64 = 120.0 / 255.0;
    let want = ((g + 0.055) / 1.055).powf(2.4) as f32;
    for x in &inside {
        assert!(
            (x - want).abs() < 1e-5,
            "slice value {x}, expected {want} (the light of grey {g})"
        );
    }
}

#[test]
fn one_pixel_and_largest_images() {
    let d = tempfile::tempdir().unwrap();
    let v = ramp(8 * 8 * 8, |i| (i % 200) as u8 + 20);
    let vbk = convert(d.path(), "small", [8, 8, 8], "u8", &v, &[]);
    for m in MODES {
        render_ok(
            &vbk,
            &d.path().join(format!("{m}1.exr")),
            &["--mode", m, "--size", "1x1"],
        );
    }
    // beyond the film limit (2^26 pixels): refused naming the limit, nothing written
    let big = d.path().join("big.png");
    let o = volbrick(&["render", s(&vbk), "-o", s(&big), "--size", "8193x8192"]);
    assert_eq!(
        o.status.code(),
        Some(2),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("--size") || err.contains("size"), "{err}");
    assert!(!big.exists());
    // 8192×8192 is the film limit itself (2^26 pixels): rendered, a full-size PNG
    let most = d.path().join("most.png");
    let o = volbrick(&[
        "render",
        s(&vbk),
        "-o",
        s(&most),
        "--size",
        "8192x8192",
        "--quiet",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(image::image_dimensions(&most).unwrap(), (8192, 8192));
    // 1×8192 and 8192×1: the longest sides the film allows
    for size in ["1x8192", "8192x1"] {
        render_ok(
            &vbk,
            &d.path().join(format!("{size}.exr")),
            &["--size", size],
        );
    }
}
