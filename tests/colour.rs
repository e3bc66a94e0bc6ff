//! Colour and two-component volumes (docs/render.md, "Colour and two-component volumes"),
//! from fixtures written by pynrrd, SimpleITK and tifffile (fixtures/colour, generator beside
//! them): `inspect` shows each component's range; a constant colour renders that colour, with
//! the opacity of the closed-form compositing; a pair picks the regions of its 2D TF; an RGB
//! slice shows the stored colour.

use crate::common;
use common::{ok, s};
use std::path::{Path, PathBuf};

fn fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("fixtures/colour")
        .join(name)
}

fn reference() -> serde_json::Value {
    serde_json::from_slice(&std::fs::read(fixture("reference.json")).unwrap()).unwrap()
}

fn convert(input: &Path, dir: &Path, name: &str) -> PathBuf {
    let out = dir.join(format!("{name}.vbk"));
    ok(&[
        "convert",
        s(input),
        "-o",
        s(&out),
        "--brick-size",
        "16",
        "--quiet",
        "--no-fsync",
    ]);
    out
}

fn srgb_decode(c: f64) -> f64 {
    if c <= 0.040_45 {
        c / 12.92
    } else {
        ((c + 0.055) / 1.055).powf(2.4)
    }
}

/// R, G, B, A channels of an EXR.
fn exr(path: &Path) -> (usize, [Vec<f32>; 4]) {
    use exr::prelude::*;
    let im = read_all_flat_layers_from_file(path).unwrap();
    let w = im.layer_data[0].size.0;
    let l = &im.layer_data[0].channel_data.list;
    let ch = |name: &str| -> Vec<f32> {
        let c = l.iter().find(|c| c.name.to_string() == name).unwrap();
        c.sample_data.values_as_f32().collect()
    };
    (w, [ch("R"), ch("G"), ch("B"), ch("A")])
}

fn range_of(json: &serde_json::Value) -> Vec<[f64; 2]> {
    json.as_array()
        .unwrap()
        .iter()
        .map(|r| [r[0].as_f64().unwrap(), r[1].as_f64().unwrap()])
        .collect()
}

#[test]
fn inspect_shows_each_components_range() {
    let d = tempfile::tempdir().unwrap();
    let refs = reference();
    let mut cases: Vec<(PathBuf, usize, Vec<[f64; 2]>)> = refs
        .as_object()
        .unwrap()
        .iter()
        .map(|(name, r)| {
            (
                fixture(name),
                r["components"].as_u64().unwrap() as usize,
                range_of(&r["component_ranges"]),
            )
        })
        .collect();
    // NIfTI RGB24 written by nibabel, with nibabel's voxels beside it (interleaved u8 RGB)
    let nii = Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/nifti/nib_rgb24.nii");
    let raw = std::fs::read(nii.with_extension("ref.raw")).unwrap();
    let mut want = vec![[f64::INFINITY, f64::NEG_INFINITY]; 3];
    for (i, &b) in raw.iter().enumerate() {
        let r = &mut want[i % 3];
        r[0] = r[0].min(b as f64);
        r[1] = r[1].max(b as f64);
    }
    cases.push((nii, 3, want));
    for (i, (input, n, want)) in cases.iter().enumerate() {
        let vbk = convert(input, d.path(), &format!("c{i}"));
        let j: serde_json::Value =
            serde_json::from_str(&ok(&["inspect", s(&vbk), "--json"])).unwrap();
        assert_eq!(j["components"].as_u64().unwrap() as usize, *n, "{input:?}");
        assert_eq!(&range_of(&j["component_ranges"]), want, "{input:?}");
        let text = ok(&["inspect", s(&vbk)]);
        for (k, r) in want.iter().enumerate() {
            let line = format!("component {k}  {} .. {}", r[0], r[1]);
            assert!(text.contains(&line), "{input:?}: no `{line}` in\n{text}");
        }
        let html = d.path().join(format!("c{i}.html"));
        ok(&["inspect", s(&vbk), "--html", s(&html)]);
        let page = std::fs::read_to_string(&html).unwrap();
        let row = format!("0: {} .. {}", want[0][0], want[0][1]);
        assert!(
            page.contains("component ranges") && page.contains(&row),
            "{input:?}: page"
        );
    }
}

/// Ray of the centre pixel of an orthographic view from anterior through a box of `dims`
/// voxels (spacing 1): samples at `t = k + ½` (no jitter, step 1) within `[2r − ny/2,
/// 2r + ny/2]`, `r` the half diagonal (the default orthographic distance is 2r).
fn centre_samples(dims: [f64; 3]) -> i64 {
    let r = 0.5 * (dims[0] * dims[0] + dims[1] * dims[1] + dims[2] * dims[2]).sqrt();
    let (t0, t1) = (2.0 * r - 0.5 * dims[1], 2.0 * r + 0.5 * dims[1]);
    ((t1 - 0.5).floor() - (t0 - 0.5).ceil()) as i64 + 1
}

const VIEW: [&str; 12] = [
    "--mode",
    "dvr",
    "--projection",
    "orthographic",
    "--lod",
    "0",
    "--no-jitter",
    "--shading",
    "off",
    "--size",
    "32x32",
    "--force",
];

#[test]
fn constant_rgba_renders_its_colour_with_the_composited_opacity() {
    let d = tempfile::tempdir().unwrap();
    let vbk = convert(&fixture("constant_rgba_u8.nrrd"), d.path(), "rgba");
    let col = [200.0, 120.0, 40.0].map(|v: f64| srgb_decode(v / 255.0));
    // opacity 0.3 per voxel whatever the alpha: N samples give 1 − 0.7^N
    let out = d.path().join("rgba.exr");
    let mut a = vec!["render", s(&vbk), "-o", s(&out)];
    a.extend(VIEW);
    a.extend([
        "--background",
        "0,0,0,0",
        "--tf-point",
        "0:1,1,1:0.3",
        "--tf-point",
        "255:1,1,1:0.3",
    ]);
    ok(&a);
    let (w, [r, g, b, al]) = exr(&out);
    let n = centre_samples([16.0, 12.0, 10.0]);
    assert_eq!(n, 12);
    let c = 16 * w + 16;
    let want_a = 1.0 - 0.7f64.powi(n as i32);
    assert!(
        (al[c] as f64 - want_a).abs() < 1e-5,
        "alpha {} want {want_a}",
        al[c]
    );
    let mut lit = 0;
    for i in 0..al.len() {
        if al[i] > 0.0 {
            lit += 1;
            for (k, ch) in [&r, &g, &b].iter().enumerate() {
                let straight = ch[i] as f64 / al[i] as f64;
                assert!(
                    (straight - col[k]).abs() < 1e-5,
                    "pixel {i} channel {k}: {straight}"
                );
            }
        } else {
            assert_eq!([r[i], g[i], b[i]], [0.0; 3]);
        }
    }
    assert!(lit > 100, "{lit} pixels lit");

    // the opacity from the alpha channel: the default TF is alpha / 255, here 160/255 per Δ0,
    // with Δ0 = 100 voxels (each step of 1 is a hundredth of it)
    let out = d.path().join("rgba_alpha.exr");
    let mut a = vec!["render", s(&vbk), "-o", s(&out)];
    a.extend(VIEW);
    a.extend(["--background", "0,0,0,0", "--opacity-unit", "100"]);
    ok(&a);
    let (_, [_, _, _, al]) = exr(&out);
    let want_a = 1.0 - (1.0 - 160.0 / 255.0f64).powf(n as f64 / 100.0);
    assert!(
        (al[c] as f64 - want_a).abs() < 1e-4,
        "alpha {} want {want_a}",
        al[c]
    );

    // opaque: the PNG shows the stored colour on the default black background
    let out = d.path().join("rgba.png");
    let mut a = vec!["render", s(&vbk), "-o", s(&out)];
    a.extend(VIEW);
    a.extend(["--tf-point", "0:1,1,1:1", "--tf-point", "255:1,1,1:1"]);
    ok(&a);
    let img = image::open(&out).unwrap().to_rgba8();
    assert_eq!(img.get_pixel(16, 16).0, [200, 120, 40, 255]);
}

#[test]
fn constant_rgb_takes_its_opacity_from_the_luminance() {
    let d = tempfile::tempdir().unwrap();
    let vbk = convert(&fixture("constant_rgb_u16.mha"), d.path(), "rgb16");
    let out = d.path().join("rgb.exr");
    let mut a = vec!["render", s(&vbk), "-o", s(&out)];
    a.extend(VIEW);
    a.extend([
        "--background",
        "0,0,0,0",
        "--tf-point",
        "0:1,0,0:0",
        "--tf-point",
        "131070:1,0,0:1",
    ]);
    ok(&a);
    let (w, [r, g, b, al]) = exr(&out);
    let lum: f64 = 0.2126 * 50000.0 + 0.7152 * 30000.0 + 0.0722 * 10000.0;
    let alpha = lum / 131070.0;
    let n = centre_samples([12.0; 3]);
    let c = 16 * w + 16;
    let want_a = 1.0 - (1.0 - alpha).powi(n as i32);
    assert!(
        (al[c] as f64 - want_a).abs() < 1e-4,
        "alpha {} want {want_a}",
        al[c]
    );
    let col = [50000.0, 30000.0, 10000.0].map(|v: f64| srgb_decode(v / 65535.0));
    for (k, ch) in [&r, &g, &b].iter().enumerate() {
        let straight = ch[c] as f64 / al[c] as f64;
        assert!(
            (straight - col[k]).abs() < 1e-5,
            "channel {k}: {straight} (TF colour unused)"
        );
    }
    // linear volume colours: the stored values are light
    let out = d.path().join("rgb_linear.exr");
    let mut a = vec!["render", s(&vbk), "-o", s(&out)];
    a.extend(VIEW);
    a.extend([
        "--background",
        "0,0,0,0",
        "--volume-colors",
        "linear",
        "--tf-point",
        "0:1,1,1:0.5",
    ]);
    ok(&a);
    let (_, [r, _, _, al]) = exr(&out);
    assert!((r[c] as f64 / al[c] as f64 - 50000.0 / 65535.0).abs() < 1e-5);
}

#[test]
fn a_pair_with_a_2d_tf_picks_the_expected_region() {
    let d = tempfile::tempdir().unwrap();
    let vbk = convert(&fixture("quadrants_pair_u8.nrrd"), d.path(), "pair");
    // component 0 in [150, 250] (x ≥ 16) and component 1 in [0, 20] (z < 4): red, opaque
    let scene = d.path().join("pair.json");
    std::fs::write(
        &scene,
        r#"{ "tf2d": [ { "kind": "rectangle", "value": [150, 250], "gradient": [0, 20],
                         "color": [1, 0, 0], "opacity": 1 } ] }"#,
    )
    .unwrap();
    let out = d.path().join("pair.exr");
    ok(&[
        "render",
        s(&vbk),
        "-o",
        s(&out),
        "--scene",
        s(&scene),
        "--mode",
        "tf2d",
        "--projection",
        "orthographic",
        "--ortho-height",
        "8",
        "--size",
        "32x8",
        "--lod",
        "0",
        "--no-jitter",
        "--shading",
        "off",
        "--background",
        "0,0,0,0",
    ]);
    let (w, [r, g, b, al]) = exr(&out);
    assert_eq!(w, 32);
    let (mut inside, mut outside) = (0, 0);
    for py in 0..8usize {
        let z = 7 - py; // row 0 is the top (superior)
        for x in 0..32usize {
            let i = py * w + x;
            if x >= 18 && z <= 2 {
                inside += 1;
                assert!(
                    al[i] > 0.999 && r[i] > 0.999 && g[i] == 0.0 && b[i] == 0.0,
                    "({x}, z {z}) should be red: {} {} {} {}",
                    r[i],
                    g[i],
                    b[i],
                    al[i]
                );
            } else if x <= 13 || z >= 5 {
                outside += 1;
                assert_eq!(al[i], 0.0, "({x}, z {z}) should be empty");
            }
        }
    }
    assert!(inside >= 40 && outside >= 150, "{inside} {outside}");
}

#[test]
fn rgb_slices_show_the_stored_colour() {
    let d = tempfile::tempdir().unwrap();
    let vbk = convert(&fixture("gradient_rgb_u8.tif"), d.path(), "grad");
    let out = d.path().join("slice.png");
    ok(&[
        "render",
        s(&vbk),
        "-o",
        s(&out),
        "--mode",
        "slice",
        "--slice-index",
        "2",
        "--interp",
        "nearest",
    ]);
    let img = image::open(&out).unwrap().to_rgba8();
    assert_eq!((img.width(), img.height()), (16, 8));
    for (x, y, p) in img.enumerate_pixels() {
        // axial rows run along +y: pixel (x, y) is voxel (x, y, 2)
        assert_eq!(
            p.0,
            [16 * x as u8, 32 * y as u8, 120, 255],
            "pixel ({x},{y})"
        );
    }
}
