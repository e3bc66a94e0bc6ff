//! The names, JSON keys and exit codes that docs/cli-contract.md promises, checked in one place.
use crate::common;
use common::*;

fn sample(dir: &std::path::Path) -> std::path::PathBuf {
    let inp = dir.join("v.raw");
    let b: Vec<u8> = (0..40 * 30 * 20u32)
        .flat_map(|i| ((i % 997) as u16).to_le_bytes())
        .collect();
    std::fs::write(&inp, b).unwrap();
    let out = dir.join("v.vbk");
    ok(&[
        "convert",
        s(&inp),
        "--dims",
        "40,30,20",
        "--type",
        "u16",
        "--brick-size",
        "16",
        "-q",
        "--no-fsync",
        "-o",
        s(&out),
    ]);
    out
}

#[test]
fn inspect_json_has_every_contract_key() {
    let dir = tempfile::tempdir().unwrap();
    let v = sample(dir.path());
    let j: serde_json::Value =
        serde_json::from_str(&ok(&["inspect", s(&v), "--json", "--bricks"])).unwrap();
    for k in [
        "format_version",
        "dims",
        "voxel_type",
        "components",
        "spacing",
        "origin",
        "direction",
        "value_range",
        "brick_size",
        "ghost",
        "codec",
        "levels",
    ] {
        assert!(!j[k].is_null(), "inspect --json lacks `{k}`");
    }
    assert_eq!(j["direction"].as_array().unwrap().len(), 9);
    assert_eq!(j["value_range"].as_array().unwrap().len(), 2);
    let levels = j["levels"].as_array().unwrap();
    assert!(levels.len() >= 2);
    for (i, l) in levels.iter().enumerate() {
        assert_eq!(l["level"], i, "levels are ordered finest first");
        for k in ["dims", "brick_grid", "bricks", "stored_bytes", "brick_list"] {
            assert!(!l[k].is_null(), "level {i} lacks `{k}`");
        }
        for b in l["brick_list"].as_array().unwrap() {
            for k in [
                "grid",
                "offset",
                "stored_bytes",
                "raw_bytes",
                "codec",
                "min",
                "max",
            ] {
                assert!(!b[k].is_null(), "brick of level {i} lacks `{k}`");
            }
            assert_eq!(
                b["min"].as_array().unwrap().len(),
                1,
                "one min per component"
            );
        }
    }
}

#[test]
fn usage_errors_exit_2_for_every_command() {
    for args in [
        &["convert"][..],
        &["inspect"],
        &["verify"],
        &["extract", "x.vbk"],
        &["render"],
        &["compare", "a.png"],
        &["list-series"],
        &["no-such-command"],
        &["convert", "a.raw", "-o", "b.vbk", "--filter", "median"],
        &["convert", "a.raw", "-o", "b.vbk", "--codec", "lz4"],
    ] {
        assert_eq!(volbrick(args).status.code(), Some(2), "{args:?}");
    }
}

#[test]
fn documented_flags_exist() {
    let help = |c: &str| String::from_utf8_lossy(&volbrick(&[c, "--help"]).stdout).into_owned();
    let conv = help("convert");
    for f in [
        "--format",
        "--dims",
        "--type",
        "--endian",
        "--header-bytes",
        "--components",
        "--spacing",
        "--origin",
        "--series",
        "--brick-size",
        "--filter",
        "--codec",
        "--force",
        "--threads",
        "--quiet",
        "--progress",
        "--no-fsync",
    ] {
        assert!(conv.contains(f), "convert --help lacks {f}");
    }
    assert!(help("inspect").contains("--bricks") && help("inspect").contains("--json"));
    assert!(help("extract").contains("--level") && help("extract").contains("--region"));
    let r = help("render");
    for f in ["--mode", "--size", "--threads", "--stats", "--scene"] {
        assert!(r.contains(f), "render --help lacks {f}");
    }
    let c = help("compare");
    for f in ["--metric", "--threshold", "--diff", "--json"] {
        assert!(c.contains(f), "compare --help lacks {f}");
    }
    assert!(help("list-series").contains("--json"));
}

#[test]
fn extracted_headers_use_lps_and_level_geometry() {
    let dir = tempfile::tempdir().unwrap();
    let v = sample(dir.path());
    let n = dir.path().join("l1.nhdr");
    ok(&["extract", s(&v), "--level", "1", "-o", s(&n)]);
    let h = std::fs::read_to_string(&n).unwrap();
    assert!(h.contains("space: left-posterior-superior"), "{h}");
    assert!(h.contains("sizes: 20 15 10"), "{h}");
    assert!(
        h.contains("space directions: (2.0,0.0,0.0) (0.0,2.0,0.0) (0.0,0.0,2.0)"),
        "{h}"
    );
    assert!(h.contains("space origin: (0.5,0.5,0.5)"), "{h}");
    assert!(dir.path().join("l1.raw").exists());
    let m = dir.path().join("l1.mha");
    ok(&["extract", s(&v), "--level", "1", "-o", s(&m)]);
    let t = String::from_utf8_lossy(&std::fs::read(&m).unwrap()[..400]).into_owned();
    assert!(
        t.contains("ElementSpacing = 2.0 2.0 2.0") && t.contains("Offset = 0.5 0.5 0.5"),
        "{t}"
    );
    assert!(
        t.contains("DimSize = 20 15 10") && t.contains("ElementDataFile = LOCAL"),
        "{t}"
    );
}
