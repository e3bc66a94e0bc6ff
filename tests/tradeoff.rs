//! `volbrick tradeoff`: rows, reference search, error ordering, Pareto front, plot, and usage
//! errors, on small volumes.
use crate::common;
use common::{ok, s, sphere, volbrick};
use serde_json::Value;
use std::path::Path;

fn json(args: &[&str]) -> Value {
    serde_json::from_str(&ok(args)).unwrap()
}

fn rmse_of(rows: &[Value], knob: &str, value: &str) -> f64 {
    rows.iter()
        .find(|r| r["knobs"][knob] == value)
        .unwrap_or_else(|| panic!("no row {knob}={value}"))["rmse"]
        .as_f64()
        .unwrap()
}

#[test]
fn error_falls_with_the_sampling_rate_against_a_converged_reference() {
    let d = tempfile::tempdir().unwrap();
    let vbk = sphere(d.path(), 16);
    let plot = d.path().join("plot.png");
    let j = json(&[
        "tradeoff",
        s(&vbk),
        "--knob",
        "sampling-rate=0.25,1,4",
        "--runs",
        "2",
        "--json",
        "--plot",
        s(&plot),
        "--quiet",
        "--lod",
        "0",
        "--size",
        "48x48",
        "--shading",
        "off",
    ]);
    // the reference: level 0, rates doubling from 4× the scene's until the change is < 1 %
    let r = &j["reference"];
    assert_eq!(r["kind"], "converged");
    let search = r["search"].as_array().unwrap();
    assert!(search.len() >= 2, "{r}");
    assert_eq!(search[0][0].as_f64().unwrap(), 4.0);
    for w in search.windows(2) {
        assert_eq!(w[1][0].as_f64().unwrap(), 2.0 * w[0][0].as_f64().unwrap());
    }
    assert_eq!(r["converged"], true);
    let (a, b) = (
        search[search.len() - 2][1].as_f64().unwrap(),
        search[search.len() - 1][1].as_f64().unwrap(),
    );
    assert!((a - b).abs() <= 0.01 * a.max(b), "last change {a} → {b}");
    assert_eq!(
        r["sampling_rate"].as_f64().unwrap(),
        search.last().unwrap()[0].as_f64().unwrap()
    );

    let rows = j["rows"].as_array().unwrap();
    assert_eq!(rows.len(), 4, "default + 3 rows");
    assert_eq!(rows[0]["default"], true);
    assert!(rows[1..].iter().all(|r| r["default"] == false));
    // first-order convergence: 4× the rate gives at least 2× less error (closed-form cube test
    // in src/render/tests.rs shows the order)
    let (e025, e1, e4) = (
        rmse_of(rows, "sampling-rate", "0.25"),
        rmse_of(rows, "sampling-rate", "1"),
        rmse_of(rows, "sampling-rate", "4"),
    );
    assert!(e025 > 2.0 * e1 && e1 > 2.0 * e4, "rmse {e025} {e1} {e4}");
    // the default scene is rate 1 at level 0: the same image as that row
    assert_eq!(rows[0]["rmse"], rmse_of(rows, "sampling-rate", "1"));
    for r in rows {
        assert!(r["frame_ms"].as_f64().unwrap() > 0.0);
        assert!(r["process_ms"].as_f64().unwrap() > 0.0);
        assert!(r["bricks_decoded"].as_u64().unwrap() > 0);
        assert!(r["ssim"].as_f64().unwrap() <= 1.0);
        assert!((0.0..=1.0).contains(&r["flip"].as_f64().unwrap()));
    }
    // the Pareto front, recomputed here: no other row both faster and more accurate
    for (i, r) in rows.iter().enumerate() {
        let (t, e) = (r["frame_ms"].as_f64().unwrap(), r["rmse"].as_f64().unwrap());
        let dominated = rows.iter().enumerate().any(|(k, o)| {
            let (to, eo) = (o["frame_ms"].as_f64().unwrap(), o["rmse"].as_f64().unwrap());
            k != i && to <= t && eo <= e && (to < t || eo < e)
        });
        assert_eq!(r["pareto"].as_bool().unwrap(), !dominated, "row {i}");
    }
    assert_eq!(image::image_dimensions(&plot).unwrap(), (760, 500));
}

#[test]
fn a_given_reference_of_the_same_scene_has_zero_error() {
    let d = tempfile::tempdir().unwrap();
    let vbk = sphere(d.path(), 16);
    let reference = d.path().join("ref.exr");
    ok(&[
        "render",
        s(&vbk),
        "-o",
        s(&reference),
        "--size",
        "40x32",
        "--sampling-rate",
        "2",
        "--quiet",
    ]);
    let j = json(&[
        "tradeoff",
        s(&vbk),
        "--reference",
        s(&reference),
        "--knob",
        "sampling-rate=1,2",
        "--knob",
        "early-termination=0.001",
        "--runs",
        "1",
        "--json",
        "--quiet",
        "--size",
        "40x32",
    ]);
    assert_eq!(j["reference"]["kind"], "given");
    let rows = j["rows"].as_array().unwrap();
    assert_eq!(rows.len(), 3);
    assert_eq!(rmse_of(rows, "sampling-rate", "2"), 0.0);
    assert!(rmse_of(rows, "sampling-rate", "1") > 0.0);
    // the table form names the knobs and marks the front
    let text = ok(&[
        "tradeoff",
        s(&vbk),
        "--reference",
        s(&reference),
        "--knob",
        "sampling-rate=1,2",
        "--runs",
        "1",
        "--quiet",
        "--size",
        "40x32",
    ]);
    assert!(
        text.contains("sampling-rate") && text.contains("rmse") && text.contains('*'),
        "{text}"
    );
}

#[test]
fn codec_rows_convert_the_scan_and_do_not_change_the_image() {
    let scan = Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/sample/ct_phantom.nrrd");
    let j = json(&[
        "tradeoff",
        s(&scan),
        "--knob",
        "codec=none,zstd:1,zstd:9",
        "--runs",
        "1",
        "--json",
        "--quiet",
        "--size",
        "32x32",
        "--lod",
        "0",
    ]);
    let rows = j["rows"].as_array().unwrap();
    assert_eq!(rows.len(), 4);
    let bytes = |c: &str| {
        rows.iter().find(|r| r["knobs"]["codec"] == c).unwrap()["container_bytes"]
            .as_u64()
            .unwrap()
    };
    assert!(
        bytes("none") > bytes("zstd:1"),
        "none {} zstd:1 {}",
        bytes("none"),
        bytes("zstd:1")
    );
    // lossless codecs: every image is the same, so the same error
    let e = rows[0]["rmse"].as_f64().unwrap();
    for r in rows {
        assert_eq!(r["rmse"].as_f64().unwrap(), e);
    }
}

#[test]
fn bad_knobs_are_usage_errors_naming_the_knob() {
    let d = tempfile::tempdir().unwrap();
    let vbk = sphere(d.path(), 16);
    let cases: [(&[&str], &str); 5] = [
        (&["--knob", "speed=1,2"], "speed"),
        (&["--knob", "sampling-rate=1,x"], "sampling-rate"),
        (&["--knob", "codec=none"], "codec"),
        (
            &[
                "--knob",
                "sampling-rate=1,2,3,4,5,6,7,8,9,10,11,12,13,14,15,16",
                "--knob",
                "lod-bias=0,1,2,3,4,5,6,7,8,9,10,11,12,13,14,15,16",
            ],
            "combinations",
        ),
        (&["--runs", "0"], "--runs"),
    ];
    for (args, word) in cases {
        let mut a = vec!["tradeoff", s(&vbk), "--quiet"];
        a.extend_from_slice(args);
        let o = volbrick(&a);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains(word), "{args:?}: {err}");
    }
}

/// The `preintegrate` knob: on the sphere's 2-voxel shell a TF peak 20 values wide (of 180) is
/// crossed in one step at half a sample per voxel; pre-integration brings the error against the
/// converged image far down.
#[test]
fn preintegrate_knob_lowers_the_error_of_a_thin_peak() {
    let d = tempfile::tempdir().unwrap();
    let vbk = sphere(d.path(), 16);
    let j = json(&[
        "tradeoff",
        s(&vbk),
        "--knob",
        "preintegrate=off,on",
        "--runs",
        "1",
        "--json",
        "--quiet",
        "--lod",
        "0",
        "--size",
        "48x48",
        "--sampling-rate",
        "0.5",
        "--tf-point",
        "0:1,1,1:0",
        "--tf-point",
        "100:1,1,1:0",
        "--tf-point",
        "110:1,1,1:0.5",
        "--tf-point",
        "120:1,1,1:0",
        "--tf-point",
        "255:1,1,1:0",
    ]);
    let rows = j["rows"].as_array().unwrap();
    let (off, on) = (
        rmse_of(rows, "preintegrate", "off"),
        rmse_of(rows, "preintegrate", "on"),
    );
    assert!(on * 3.0 < off, "pre-integrated {on}, plain {off}");
}
