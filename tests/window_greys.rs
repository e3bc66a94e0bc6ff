//! Window/level maps linearly to display grey in `slice` and `mip` PNGs (docs/render.md,
//! "Window greys"): a ramp volume through a given window gives PNG greys equal to
//! `(value − low) / width × 255` to ±0.5; `--window-greys linear` keeps the old sRGB-encoded
//! light; EXR holds the linear light that displays as the PNG's grey.

use crate::common;
use common::{ok, s};

const NX: usize = 64;
const NY: usize = 4;
const NZ: usize = 6;
/// Window level 300, width 400: low 100, high 500.
const LOW: f64 = 100.0;
const WIDTH: f64 = 400.0;

/// A u16 ramp along x (value 10·x), constant along y and z, as a container.
fn ramp(dir: &std::path::Path) -> std::path::PathBuf {
    let mut bytes = Vec::new();
    for _z in 0..NZ {
        for _y in 0..NY {
            for x in 0..NX {
                bytes.extend_from_slice(&(10 * x as u16).to_le_bytes());
            }
        }
    }
    let raw = dir.join("ramp.raw");
    std::fs::write(&raw, bytes).unwrap();
    let vbk = dir.join("ramp.vbk");
    let dims = format!("{NX},{NY},{NZ}");
    ok(&[
        "convert",
        s(&raw),
        "-o",
        s(&vbk),
        "--dims",
        &dims,
        "--type",
        "u16",
        "--brick-size",
        "16",
        "--quiet",
        "--no-fsync",
    ]);
    vbk
}

fn png(path: &std::path::Path) -> image::RgbaImage {
    image::open(path).unwrap().to_rgba8()
}

/// The display grey of value `v` under the window: `(v − low) / width × 255`, clamped.
fn expected(v: f64) -> f64 {
    ((v - LOW) / WIDTH).clamp(0.0, 1.0) * 255.0
}

fn srgb_encode(c: f64) -> f64 {
    if c <= 0.003_130_8 {
        12.92 * c
    } else {
        1.055 * c.powf(1.0 / 2.4) - 0.055
    }
}

fn srgb_decode(c: f64) -> f64 {
    if c <= 0.040_45 {
        c / 12.92
    } else {
        ((c + 0.055) / 1.055).powf(2.4)
    }
}

/// Every pixel of `img` is opaque grey and column x shows `grey(x)` to ±`tol`.
fn check_columns(img: &image::RgbaImage, what: &str, tol: f64, grey: impl Fn(usize) -> f64) {
    assert_eq!(img.width() as usize, NX, "{what}: width");
    for (x, y, p) in img.enumerate_pixels() {
        let want = grey(x as usize);
        assert_eq!(p[3], 255, "{what}: pixel ({x},{y}) alpha");
        assert!(
            p[0] == p[1] && p[1] == p[2],
            "{what}: ({x},{y}) {p:?} not grey"
        );
        assert!(
            (p[0] as f64 - want).abs() <= tol,
            "{what}: pixel ({x},{y}) grey {} but the window maps value {} to {want}",
            p[0],
            10 * x
        );
    }
}

const WINDOW: &str = "300,400";

#[test]
fn slice_and_mip_pngs_show_the_linear_window_mapping() {
    let d = tempfile::tempdir().unwrap();
    let vbk = ramp(d.path());
    // slice: default size, one pixel per voxel, nearest: column x is voxel x
    let out = d.path().join("slice.png");
    ok(&[
        "render",
        s(&vbk),
        "-o",
        s(&out),
        "--mode",
        "slice",
        "--slice",
        "coronal",
        "--interp",
        "nearest",
        "--window",
        WINDOW,
    ]);
    let img = png(&out);
    assert_eq!(img.height() as usize, NZ);
    check_columns(&img, "slice", 0.5, |x| expected(10.0 * x as f64));
    // the window's midpoint (value 300, x = 30) shows as 127.5 ± 0.5, not 188
    assert!((127..=128).contains(&img.get_pixel(30, 0)[0]));

    // mip from anterior, orthographic, one pixel per voxel: the ray of column x runs along y at
    // voxel x (the camera's right is +x), where the ramp is 10·x
    let size = format!("{NX}x{NZ}");
    let h = NZ.to_string();
    let mip = |greys: &str, name: &str| {
        let out = d.path().join(name);
        ok(&[
            "render",
            s(&vbk),
            "-o",
            s(&out),
            "--mode",
            "mip",
            "--projection",
            "orthographic",
            "--ortho-height",
            &h,
            "--size",
            &size,
            "--window",
            WINDOW,
            "--window-greys",
            greys,
        ]);
        out
    };
    let img = png(&mip("display", "mip.png"));
    check_columns(&img, "mip", 0.5, |x| expected(10.0 * x as f64));
    // the default is display
    let dflt = d.path().join("mip_default.png");
    ok(&[
        "render",
        s(&vbk),
        "-o",
        s(&dflt),
        "--mode",
        "mip",
        "--projection",
        "orthographic",
        "--ortho-height",
        &h,
        "--size",
        &size,
        "--window",
        WINDOW,
    ]);
    assert_eq!(
        png(&dflt),
        img,
        "mip default differs from --window-greys display"
    );

    // linear: the old rule, the window's output as light, sRGB-encoded
    let img = png(&mip("linear", "mip_linear.png"));
    check_columns(&img, "mip linear", 0.5, |x| {
        255.0 * srgb_encode(expected(10.0 * x as f64) / 255.0)
    });
    assert_eq!(img.get_pixel(30, 0)[0], 188);
}

#[test]
fn exr_holds_the_light_that_displays_as_the_png_grey() {
    let d = tempfile::tempdir().unwrap();
    let vbk = ramp(d.path());
    for greys in ["display", "linear"] {
        let out = d.path().join(format!("slice_{greys}.exr"));
        ok(&[
            "render",
            s(&vbk),
            "-o",
            s(&out),
            "--mode",
            "slice",
            "--slice",
            "coronal",
            "--interp",
            "nearest",
            "--window",
            WINDOW,
            "--window-greys",
            greys,
        ]);
        use exr::prelude::*;
        let im = read_all_flat_layers_from_file(&out).unwrap();
        let ch = |name: &str| -> Vec<f32> {
            let l = &im.layer_data[0].channel_data.list;
            let c = l.iter().find(|c| c.name.to_string() == name).unwrap();
            c.sample_data.values_as_f32().collect()
        };
        let (r, a) = (ch("R"), ch("A"));
        assert_eq!(r.len(), NX * NZ);
        for (i, (&p, &al)) in r.iter().zip(&a).enumerate() {
            let x = i % NX;
            let g = expected(10.0 * x as f64) / 255.0;
            let want = if greys == "display" {
                srgb_decode(g)
            } else {
                g
            };
            assert!(
                (p as f64 - want).abs() <= 1e-6 && al == 1.0,
                "{greys} EXR pixel {i}: R {p} A {al}, want R {want}"
            );
        }
    }
}
