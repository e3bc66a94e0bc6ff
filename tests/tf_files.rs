//! `render --tf-file` (ParaView colour map JSON, 3D Slicer `.vp`) against the same transfer
//! function given as `--tf-point` flags, `--tf-colors linear|display`, and bad files.
use crate::common;
use common::{ok, s, sphere, volbrick};
use std::path::{Path, PathBuf};

fn fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("fixtures/tf")
        .join(name)
}

fn render(vbk: &Path, out: &Path, args: &[&str]) {
    let mut a = vec![
        "render",
        s(vbk),
        "-o",
        s(out),
        "--size",
        "48x48",
        "--shading",
        "off",
        "--quiet",
    ];
    a.extend_from_slice(args);
    ok(&a);
}

/// Largest absolute difference of two images (`volbrick compare`).
fn max_abs(a: &Path, b: &Path) -> f64 {
    let o = volbrick(&["compare", s(a), s(b), "--json", "--threshold", "1"]);
    let j: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    j["metrics"]["max-abs"]["value"].as_f64().unwrap()
}

/// ParaView's functions merged at every abscissa of either (colour at 90 and 150 and opacity at
/// 110 interpolated by hand from the file's points).
const PARAVIEW_POINTS: [&str; 5] = [
    "20:0.1,0.2,0.6:0",
    "90:0.7222222222222222,0.43333333333333335,0.28888888888888886:0.05",
    "110:0.9,0.5,0.2:0.23333333333333334",
    "150:0.9444444444444444,0.7222222222222222,0.5111111111111111:0.6",
    "200:1,1,0.9:0.9",
];

/// Slicer's: opacity at 120 and colour at 100 and 160 interpolated by hand.
const SLICER_POINTS: [&str; 5] = [
    "20:0.3,0.1,0.1:0",
    "100:0.7,0.5,0.33999999999999997:0.02",
    "120:0.8,0.6,0.4:0.14666666666666667",
    "160:0.9,0.775,0.65:0.4",
    "200:1,0.95,0.9:0.8",
];

fn with_points(points: &[&str]) -> Vec<String> {
    points
        .iter()
        .flat_map(|p| ["--tf-point".to_string(), p.to_string()])
        .collect()
}

#[test]
fn paraview_json_renders_like_its_tf_points() {
    let d = tempfile::tempdir().unwrap();
    let vbk = sphere(d.path(), 64);
    let pv = fixture("paraview_sphere.json");
    let pts = with_points(&PARAVIEW_POINTS);
    let pts: Vec<&str> = pts.iter().map(String::as_str).collect();
    for colors in ["linear", "display"] {
        let a = d.path().join(format!("pv-{colors}.exr"));
        let b = d.path().join(format!("flags-{colors}.exr"));
        render(&vbk, &a, &["--tf-file", s(&pv), "--tf-colors", colors]);
        let mut f = pts.clone();
        f.extend(["--tf-colors", colors]);
        render(&vbk, &b, &f);
        let m = max_abs(&a, &b);
        assert!(m <= 1e-5, "{colors}: max-abs {m}");
    }
    // display is the default for a file: the same image as --tf-colors display
    let dflt = d.path().join("pv-default.exr");
    render(&vbk, &dflt, &["--tf-file", s(&pv)]);
    assert_eq!(max_abs(&dflt, &d.path().join("pv-display.exr")), 0.0);
    // and it differs from reading the same colours as linear light
    assert!(max_abs(&dflt, &d.path().join("pv-linear.exr")) > 0.01);
}

#[test]
fn slicer_vp_renders_like_its_tf_points_with_vtk_unit_distance() {
    let d = tempfile::tempdir().unwrap();
    let vbk = sphere(d.path(), 64);
    let vp = fixture("slicer_sphere.vp");
    let a = d.path().join("vp.exr");
    let b = d.path().join("flags.exr");
    render(&vbk, &a, &["--tf-file", s(&vp)]);
    let pts = with_points(&SLICER_POINTS);
    let mut f: Vec<&str> = pts.iter().map(String::as_str).collect();
    // VTK's ScalarOpacityUnitDistance: 1 world unit; Slicer picked the colours on screen
    f.extend(["--opacity-unit", "1", "--tf-colors", "display"]);
    render(&vbk, &b, &f);
    let m = max_abs(&a, &b);
    assert!(m <= 1e-5, "max-abs {m}");
}

#[test]
fn display_colours_show_as_their_own_8_bit_value() {
    let d = tempfile::tempdir().unwrap();
    let vbk = sphere(d.path(), 64);
    // opaque grey 0.5 everywhere: every pixel that meets the volume is that colour
    let grey = |colors: &str| {
        let out = d.path().join(format!("grey-{colors}.png"));
        render(
            &vbk,
            &out,
            &[
                "--tf-point",
                "0:0.5,0.5,0.5:1",
                "--tf-point",
                "255:0.5,0.5,0.5:1",
                "--tf-colors",
                colors,
                "--projection",
                "orthographic",
            ],
        );
        let img = image::open(&out).unwrap().to_rgba8();
        img.get_pixel(24, 24).0
    };
    let disp = grey("display");
    assert!((disp[0] as i32 - 128).abs() <= 1, "display: {disp:?}");
    let lin = grey("linear");
    assert!((lin[0] as i32 - 188).abs() <= 1, "linear: {lin:?}");
}

#[test]
fn malformed_tf_files_are_errors_naming_file_and_field() {
    let d = tempfile::tempdir().unwrap();
    let vbk = sphere(d.path(), 64);
    let cases: [(&str, &str, &str); 5] = [
        (
            "bad_count.vp",
            "1\n0\n0.9\n0.1\n0.2\n10\n7 20 0 100 0.5 200 1\n4 0 1 255 1\n8 0 1 1 1 255 1 1 1\n",
            "line 7",
        ),
        ("short.vp", "1\n0\n0.9\n", "9"),
        (
            "no_opacity.json",
            r#"[{"Name":"x","RGBPoints":[0,0,0,0,1,1,1,1]}]"#,
            "Points",
        ),
        ("not_json.json", "{ RGBPoints: ", "JSON"),
        (
            "odd.json",
            r#"{"RGBPoints":[0,0,0],"Points":[0,0,0.5,0]}"#,
            "RGBPoints",
        ),
    ];
    for (name, text, word) in cases {
        let p = d.path().join(name);
        std::fs::write(&p, text).unwrap();
        let o = volbrick(&[
            "render",
            s(&vbk),
            "-o",
            s(&d.path().join("x.png")),
            "--tf-file",
            s(&p),
        ]);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(1), "{name}: {err}");
        assert!(err.contains(name) && err.contains(word), "{name}: {err}");
        assert!(!d.path().join("x.png").exists());
    }
    let o = volbrick(&[
        "render",
        s(&vbk),
        "-o",
        s(&d.path().join("y.png")),
        "--tf-file",
        s(&fixture("make_tf_fixtures.py")),
    ]);
    assert_eq!(o.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&o.stderr).contains(".vp"));
}
