//! 64-bit volumes whose values f32 cannot hold (a ramp over ±1e300, a ramp of subnormal values
//! 0 … 1e-310) render in every mode, with their windows and TF points in data units: the
//! renderer maps them to sample units in f64 before the f32 sample (`ValueMap`, docs/render.md).
//! Expectations are closed forms of the ramp: the window's grey `g = (v − lo) / width` in
//! linear light, the ramp's extremes as the MIP maximum, and where the isosurface and the TF's
//! opacity can be.
use crate::common;
use common::{ok, s};
use std::path::{Path, PathBuf};
use volbrick::compare::raster::{load, Raster};

const NX: usize = 33;
const NY: usize = 9;
const NZ: usize = 7;

/// An f64 ramp along x from `lo` to `hi`, converted; returns the container.
fn ramp(dir: &Path, name: &str, lo: f64, hi: f64) -> PathBuf {
    let mut bytes = Vec::with_capacity(NX * NY * NZ * 8);
    for _z in 0..NZ {
        for _y in 0..NY {
            for x in 0..NX {
                let v = lo + (hi - lo) / (NX - 1) as f64 * x as f64;
                // the ends exactly (no rounding past the range)
                let v = if x == 0 {
                    lo
                } else if x == NX - 1 {
                    hi
                } else {
                    v
                };
                bytes.extend_from_slice(&v.to_le_bytes());
            }
        }
    }
    let raw = dir.join(format!("{name}.raw"));
    std::fs::write(&raw, bytes).unwrap();
    let out = dir.join(format!("{name}.vbk"));
    let dims = format!("{NX},{NY},{NZ}");
    ok(&[
        "convert",
        s(&raw),
        "-o",
        s(&out),
        "--dims",
        &dims,
        "--type",
        "f64",
        "--quiet",
        "--no-fsync",
    ]);
    out
}

fn render(vbk: &Path, out: &Path, args: &[&str]) -> Raster {
    let mut a = vec!["render", s(vbk), "-o", s(out), "--force", "--quiet"];
    a.extend_from_slice(args);
    ok(&a);
    load(out).unwrap()
}

fn channel<'a>(r: &'a Raster, name: &str) -> &'a [f32] {
    &r.channels.iter().find(|c| c.name == name).unwrap().data
}

/// The centre pixel of channel `name`.
fn centre(r: &Raster, name: &str) -> f32 {
    channel(r, name)[(r.height / 2) * r.width + r.width / 2]
}

/// Checks one ramp `lo … hi` (width `w = hi − lo`) in the four modes.
fn check(lo: f64, hi: f64, name: &str) {
    let d = tempfile::tempdir().unwrap();
    let vbk = ramp(d.path(), name, lo, hi);
    let w = hi - lo;
    let mid = lo + 0.5 * w;
    let fmt = |x: f64| format!("{x:e}");

    // slice (axial, one pixel per voxel): the window [lo − w, hi + w] (level mid, width 3w) in
    // linear greys gives g = (v − lo + w) / 3w = (1 + x/(NX − 1)) / 3 along the ramp
    let window = format!("{},{}", fmt(mid), fmt(3.0 * w));
    let r = render(
        &vbk,
        &d.path().join("slice.exr"),
        &[
            "--mode",
            "slice",
            "--window",
            &window,
            "--window-greys",
            "linear",
        ],
    );
    assert_eq!((r.width, r.height), (NX, NY), "{name}: slice size");
    let red = channel(&r, "R");
    let want = |x: usize| (1.0 + x as f64 / (NX - 1) as f64) / 3.0;
    // the ramp runs left to right or right to left on screen, the same in every row
    let flip = red[0] > red[NX - 1];
    for y in 0..NY {
        for i in 0..NX {
            let x = if flip { NX - 1 - i } else { i };
            let got = red[y * NX + i] as f64;
            assert!(
                (got - want(x)).abs() < 1e-5,
                "{name}: slice pixel ({i},{y}) is {got}, want {} (voxel x = {x})",
                want(x)
            );
        }
    }

    // mip looking along x: every ray crosses the whole ramp, so its maximum is hi and the
    // window [lo − w, hi + w] gives 2/3; without --window (the value range) it gives 1
    let eye = format!(
        "{},{},{}",
        -10.0 * NX as f64,
        (NY - 1) as f64 / 2.0,
        (NZ - 1) as f64 / 2.0
    );
    let look = format!(
        "{},{},{}",
        (NX - 1) as f64 / 2.0,
        (NY - 1) as f64 / 2.0,
        (NZ - 1) as f64 / 2.0
    );
    let cam = [
        "--projection",
        "orthographic",
        "--eye",
        &eye,
        "--look-at",
        &look,
        "--up",
        "0,0,1",
        "--ortho-height",
        "20",
        "--size",
        "16x16",
        "--background",
        "0,0,0,0",
    ];
    let mut a = vec![
        "--mode",
        "mip",
        "--window",
        &window,
        "--window-greys",
        "linear",
    ];
    a.extend_from_slice(&cam);
    let r = render(&vbk, &d.path().join("mip.exr"), &a);
    let g = centre(&r, "R") as f64;
    assert!(
        (g - 2.0 / 3.0).abs() < 1e-5,
        "{name}: mip with the window: {g}, want 2/3"
    );
    let mut a = vec!["--mode", "mip", "--window-greys", "linear"];
    a.extend_from_slice(&cam);
    let r = render(&vbk, &d.path().join("mip-range.exr"), &a);
    let g = centre(&r, "R") as f64;
    assert!(
        (g - 1.0).abs() < 1e-5,
        "{name}: mip over the value range: {g}, want 1"
    );

    // iso at the ramp's middle: the ray along x meets the surface (opaque); an isovalue above
    // the maximum is never reached (transparent)
    let mut a = vec!["--mode", "iso", "--isovalue"];
    let iso = fmt(mid);
    a.push(&iso);
    a.extend_from_slice(&cam);
    let r = render(&vbk, &d.path().join("iso.exr"), &a);
    assert_eq!(centre(&r, "A"), 1.0, "{name}: iso at the middle value");
    let over = fmt(hi + w);
    let mut a = vec!["--mode", "iso", "--isovalue", &over];
    a.extend_from_slice(&cam);
    let r = render(&vbk, &d.path().join("iso-over.exr"), &a);
    assert_eq!(
        centre(&r, "A"),
        0.0,
        "{name}: iso above the maximum {over}: {:?}",
        channel(&r, "A")
    );

    // dvr with opacity only on the upper half of the range: the ray crosses it and becomes
    // (nearly) opaque; with opacity only above the maximum it stays transparent
    let p0 = format!("{}:1,1,1:0", fmt(mid));
    let p1 = format!("{}:1,1,1:1", fmt(hi));
    let mut a = vec![
        "--mode",
        "dvr",
        "--tf-point",
        &p0,
        "--tf-point",
        &p1,
        "--shading",
        "off",
    ];
    a.extend_from_slice(&cam);
    let r = render(&vbk, &d.path().join("dvr.exr"), &a);
    let alpha = centre(&r, "A");
    assert!(alpha > 0.9, "{name}: dvr alpha {alpha}");
    let q0 = format!("{}:1,1,1:0", fmt(hi + w));
    let q1 = format!("{}:1,1,1:1", fmt(hi + 2.0 * w));
    let mut a = vec![
        "--mode",
        "dvr",
        "--tf-point",
        &q0,
        "--tf-point",
        &q1,
        "--shading",
        "off",
    ];
    a.extend_from_slice(&cam);
    let r = render(&vbk, &d.path().join("dvr-over.exr"), &a);
    assert_eq!(
        centre(&r, "A"),
        0.0,
        "{name}: dvr with opacity above the maximum"
    );
}

#[test]
fn a_ramp_over_plus_minus_1e300_renders_in_every_mode() {
    check(-1e300, 1e300, "huge");
}

#[test]
fn a_ramp_of_subnormal_values_renders_in_every_mode() {
    check(0.0, 1e-310, "subnormal");
}
