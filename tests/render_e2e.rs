//! End to end: a synthetic raw volume → `volbrick convert` → `volbrick render`.
use crate::common;
use common::{ok, s, sphere, volbrick};
use std::path::Path;

fn png(p: &Path) -> image::RgbaImage {
    image::open(p).unwrap().to_rgba8()
}

#[test]
fn every_mode_renders_a_picture_from_defaults() {
    let d = tempfile::tempdir().unwrap();
    let vbk = sphere(d.path(), 16);
    for mode in ["dvr", "tf2d", "iso", "clearview", "mip", "slice"] {
        let out = d.path().join(format!("{mode}.png"));
        let o = volbrick(&[
            "render",
            s(&vbk),
            "-o",
            s(&out),
            "--mode",
            mode,
            "--size",
            "64x48",
            "--stats",
        ]);
        assert!(
            o.status.success(),
            "{mode}: {}",
            String::from_utf8_lossy(&o.stderr)
        );
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(
            err.contains("read=") && err.contains("cache_hits="),
            "{err}"
        );
        let img = png(&out);
        assert_eq!(img.dimensions(), (64, 48));
        let bright = img.pixels().filter(|p| p.0[0] > 10).count();
        assert!(bright > 50, "{mode}: {bright} bright pixels");
    }
    // slice without --size: the plane's voxel dims
    let out = d.path().join("slice_default.png");
    ok(&["render", s(&vbk), "-o", s(&out), "--mode", "slice"]);
    assert_eq!(png(&out).dimensions(), (40, 40));
    // exists without --force → exit 1; with --force → 0
    assert_eq!(
        volbrick(&["render", s(&vbk), "-o", s(&out), "--mode", "slice"])
            .status
            .code(),
        Some(1)
    );
    ok(&[
        "render",
        s(&vbk),
        "-o",
        s(&out),
        "--mode",
        "slice",
        "--force",
    ]);
    // bad flag value → usage error 2
    assert_eq!(
        volbrick(&["render", s(&vbk), "-o", s(&out), "--mode", "nope"])
            .status
            .code(),
        Some(2)
    );
    assert_eq!(
        volbrick(&["render", s(&vbk), "-o", "x.jpg"]).status.code(),
        Some(2)
    );
}

/// An EXR of many chunks (a 320×240 image: 20 RLE tiles of 64×64) is the same file, byte for
/// byte, on every run and thread count: the chunks are written in order, not as the parallel
/// compressor finishes them.
#[test]
fn exr_files_are_byte_identical_across_runs_and_threads() {
    let d = tempfile::tempdir().unwrap();
    let vbk = sphere(d.path(), 16);
    let run = |name: &str, threads: &str| -> Vec<u8> {
        let out = d.path().join(name);
        ok(&[
            "render",
            s(&vbk),
            "-o",
            s(&out),
            "--size",
            "320x240",
            "--depth",
            "--threads",
            threads,
            "--quiet",
        ]);
        std::fs::read(&out).unwrap()
    };
    let first = run("r0.exr", "4");
    for i in 1..6 {
        let threads = ["1", "2", "3", "4", "8"][i - 1];
        assert!(
            first == run(&format!("r{i}.exr"), threads),
            "run {i} ({threads} threads) wrote other bytes"
        );
    }
}

#[test]
fn iso_depth_from_container_and_brick_size_and_threads_do_not_matter() {
    let d = tempfile::tempdir().unwrap();
    let a = sphere(d.path(), 16);
    let b = sphere(d.path(), 32);
    let args = |vbk: &Path, out: &Path, threads: &str| {
        ok(&[
            "render",
            s(vbk),
            "-o",
            s(out),
            "--mode",
            "iso",
            "--isovalue",
            "110",
            "--projection",
            "orthographic",
            "--ortho-height",
            "40",
            "--size",
            "40x40",
            "--distance",
            "100",
            "--depth",
            "--threads",
            threads,
        ]);
    };
    let (ea, eb, ec) = (
        d.path().join("a.exr"),
        d.path().join("b.exr"),
        d.path().join("c.exr"),
    );
    args(&a, &ea, "1");
    args(&b, &eb, "2");
    args(&a, &ec, "2");
    let fa = std::fs::read(&ea).unwrap();
    assert_eq!(fa, std::fs::read(&eb).unwrap(), "brick size 16 vs 32");
    assert_eq!(fa, std::fs::read(&ec).unwrap(), "threads 1 vs 2");
    use exr::prelude::*;
    let im = read_all_flat_layers_from_file(&ea).unwrap();
    let ch = &im.layer_data[0].channel_data.list;
    let z = ch.iter().find(|c| c.name.to_string() == "Z").unwrap();
    let z: Vec<f32> = z.sample_data.values_as_f32().collect();
    // pixel (20, 20) is 0.5 voxel off the centre in x and z: depth 100 − √(14² − 0.5)
    let want = 100.0 - (196.0f32 - 0.5).sqrt();
    assert!(
        (z[20 * 40 + 20] - want).abs() < 0.15,
        "{} vs {want}",
        z[20 * 40 + 20]
    );
    assert!(z[0].is_infinite());
}

#[test]
fn turntable_frames_use_the_cache() {
    let d = tempfile::tempdir().unwrap();
    let vbk = sphere(d.path(), 16);
    let out = d.path().join("turn.png");
    let o = volbrick(&[
        "render",
        s(&vbk),
        "-o",
        s(&out),
        "--frames",
        "3",
        "--size",
        "32x32",
        "--lod",
        "0",
        "--stats",
        "--quiet",
    ]);
    assert!(o.status.success());
    for i in 0..3 {
        assert!(d.path().join(format!("turn_{i:04}.png")).exists());
    }
    let err = String::from_utf8_lossy(&o.stderr);
    let lines: Vec<&str> = err.lines().filter(|l| l.starts_with("stats")).collect();
    assert_eq!(lines.len(), 3);
    assert!(lines[1].contains(" read=0 "), "{}", lines[1]);
}

#[test]
fn scene_file_with_flag_overrides_and_auto_lod() {
    let d = tempfile::tempdir().unwrap();
    let vbk = sphere(d.path(), 16);
    let scene = d.path().join("s.toml");
    std::fs::write(
        &scene,
        "mode = \"iso\"\nisovalue = 110.0\nsize = [24, 24]\n[camera]\nazimuth = 40.0\nelevation = 10.0\n",
    )
    .unwrap();
    let out = d.path().join("s.png");
    let o = volbrick(&[
        "render",
        s(&vbk),
        "-o",
        s(&out),
        "--scene",
        s(&scene),
        "--size",
        "20x16",
        "--stats",
        "--print-scene",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(png(&out).dimensions(), (20, 16));
    let printed: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(printed["mode"], "iso");
    assert_eq!(printed["size"], serde_json::json!([20, 16]));
    assert_eq!(printed["camera"]["azimuth"], 40.0);
    // a 20×16 image of a 40³ volume: one pixel spans several voxels, so auto LoD is coarser
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!err.contains("level=0 "), "{err}");
    // a bad scene field fails with exit 1 and names the file
    std::fs::write(&scene, "mode = \"iso\"\nsise = [1, 1]\n").unwrap();
    let o = volbrick(&[
        "render",
        s(&vbk),
        "-o",
        s(&d.path().join("t.png")),
        "--scene",
        s(&scene),
    ]);
    assert_eq!(o.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&o.stderr).contains("s.toml"));
}

/// `--layout four` through the binary: one PNG of the asked size with four non-empty panels, a
/// `--stats` line per panel, the top-left panel equal to a plain render at the panel size, and
/// `--no-simd` giving the same file; a bad layout name is a usage error.
#[test]
fn four_view_layout_from_the_command_line() {
    let d = tempfile::tempdir().unwrap();
    let vbk = sphere(d.path(), 16);
    let four = d.path().join("four.png");
    let o = volbrick(&[
        "render",
        s(&vbk),
        "-o",
        s(&four),
        "--layout",
        "four",
        "--size",
        "80x60",
        "--stats",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let err = String::from_utf8_lossy(&o.stderr);
    for p in ["panel=3d", "panel=mip", "panel=axial", "panel=coronal"] {
        assert!(err.contains(p), "{p} missing in {err}");
    }
    let img = png(&four);
    assert_eq!(img.dimensions(), (80, 60));
    for (x0, y0) in [(0, 0), (40, 0), (0, 30), (40, 30)] {
        let bright = (y0..y0 + 30)
            .flat_map(|y| (x0..x0 + 40).map(move |x| (x, y)))
            .filter(|&(x, y)| img.get_pixel(x, y).0[0] > 10)
            .count();
        assert!(bright > 30, "panel at {x0},{y0}: {bright} bright pixels");
    }
    let single = d.path().join("single.png");
    ok(&["render", s(&vbk), "-o", s(&single), "--size", "40x30"]);
    let one = png(&single);
    for y in 0..30 {
        for x in 0..40 {
            assert_eq!(
                img.get_pixel(x, y),
                one.get_pixel(x, y),
                "3d panel pixel {x},{y}"
            );
        }
    }
    let scalar = d.path().join("scalar.png");
    ok(&[
        "render",
        s(&vbk),
        "-o",
        s(&scalar),
        "--layout",
        "four",
        "--size",
        "80x60",
        "--no-simd",
    ]);
    assert_eq!(
        std::fs::read(&four).unwrap(),
        std::fs::read(&scalar).unwrap()
    );
    assert_eq!(
        volbrick(&[
            "render",
            s(&vbk),
            "-o",
            s(&four),
            "--layout",
            "six",
            "--force"
        ])
        .status
        .code(),
        Some(2)
    );
}

/// Runs volbrick with `TMPDIR` set (the temporary container of a non-container input goes
/// there).
fn volbrick_tmp(args: &[&str], tmp: &Path) -> std::process::Output {
    std::process::Command::new(env!("CARGO_BIN_EXE_volbrick"))
        .args(args)
        .env("TMPDIR", tmp)
        .output()
        .expect("run volbrick")
}

/// An input `convert` reads by itself (a NRRD written by hand, a DICOM series chosen with
/// `--series`) renders directly to the same file as `convert` followed by `render`, and the
/// temporary container is gone afterwards.
#[test]
fn non_container_inputs_render_like_their_conversion() {
    let d = tempfile::tempdir().unwrap();
    let tmp = tempfile::tempdir().unwrap();
    let series = "1.2.826.0.1.3680043.8.498.77039640622952254053442305861432065680";
    let cases: [(&str, &[&str]); 2] = [
        ("fixtures/nrrd/hand_aliases.nrrd", &[]),
        ("fixtures/dicom/series", &["--series", series]),
    ];
    for (i, (input, extra)) in cases.iter().enumerate() {
        let vbk = d.path().join(format!("c{i}.vbk"));
        let mut conv = vec!["convert", input, "-o", s(&vbk), "--quiet", "--no-fsync"];
        conv.extend_from_slice(extra);
        ok(&conv);
        for mode in ["dvr", "iso", "mip"] {
            let a = d.path().join(format!("a{i}{mode}.png"));
            let b = d.path().join(format!("b{i}{mode}.png"));
            ok(&[
                "render",
                s(&vbk),
                "-o",
                s(&a),
                "--mode",
                mode,
                "--size",
                "48x40",
            ]);
            let mut direct = vec![
                "render",
                input,
                "-o",
                s(&b),
                "--mode",
                mode,
                "--size",
                "48x40",
            ];
            direct.extend_from_slice(extra);
            let o = volbrick_tmp(&direct, tmp.path());
            assert!(
                o.status.success(),
                "{input} {mode}: {}",
                String::from_utf8_lossy(&o.stderr)
            );
            assert!(
                String::from_utf8_lossy(&o.stderr).contains("not a container"),
                "{input}: says what it does"
            );
            assert_eq!(
                std::fs::read(&a).unwrap(),
                std::fs::read(&b).unwrap(),
                "{input} {mode}: direct render differs from convert + render"
            );
            assert_eq!(
                std::fs::read_dir(tmp.path()).unwrap().count(),
                0,
                "{input}: temporary container left behind"
            );
        }
    }
}

/// Inputs that are neither containers nor convertible fail with exit 1, a message naming the
/// file and the way out, no output, and no temporary files: raw voxels (no header), a
/// truncated NRRD, a DICOM folder of several series without `--series`, a missing path.
#[test]
fn non_container_inputs_that_cannot_be_read_fail_cleanly() {
    let d = tempfile::tempdir().unwrap();
    let tmp = tempfile::tempdir().unwrap();
    let raw = d.path().join("voxels.raw");
    std::fs::write(&raw, vec![7u8; 4096]).unwrap();
    let missing = d.path().join("missing.nrrd");
    let cases: [(&str, &str); 4] = [
        (s(&raw), "--dims X,Y,Z --type T"),
        ("fixtures/bad/nrrd-truncated.nrrd", "truncated"),
        ("fixtures/dicom/series", "--series"),
        (s(&missing), "no such file"),
    ];
    for (input, says) in cases {
        let out = d.path().join("x.png");
        let o = volbrick_tmp(&["render", input, "-o", s(&out)], tmp.path());
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(1), "{input}: {err}");
        assert!(err.contains(input), "{input}: names the file: {err}");
        assert!(err.contains(says), "{input}: says `{says}`: {err}");
        assert!(!out.exists(), "{input}: no output");
        assert_eq!(
            std::fs::read_dir(tmp.path()).unwrap().count(),
            0,
            "{input}: temp left"
        );
    }
}

/// 16-bit containers (u16 and i16, values out to the type limits) render the same EXR, byte for
/// byte, as an f32 container holding the same values: the bricks stay 16-bit in memory (read by
/// one copy of the little-endian words), the f32 container goes through the float path.
#[test]
fn sixteen_bit_containers_render_like_their_f32_copy() {
    let d = tempfile::tempdir().unwrap();
    let (nx, ny, nz) = (23usize, 19usize, 17usize);
    for (ty, lo, hi) in [("u16", 0.0f64, 65535.0f64), ("i16", -32768.0, 32767.0)] {
        let mut ints = Vec::new();
        let mut floats = Vec::new();
        for z in 0..nz {
            for y in 0..ny {
                for x in 0..nx {
                    let r2 = (x as f64 - 11.0).powi(2)
                        + (y as f64 - 9.0).powi(2)
                        + (z as f64 - 8.0).powi(2);
                    let t = (-r2 / 40.0).exp();
                    // the corners hold the type limits
                    let v = if (x, y, z) == (0, 0, 0) {
                        lo
                    } else if (x, y, z) == (nx - 1, ny - 1, nz - 1) {
                        hi
                    } else {
                        (lo + t * (hi - lo)).round()
                    };
                    if ty == "u16" {
                        ints.extend_from_slice(&(v as u16).to_le_bytes());
                    } else {
                        ints.extend_from_slice(&(v as i16).to_le_bytes());
                    }
                    floats.extend_from_slice(&(v as f32).to_le_bytes());
                }
            }
        }
        let dims = format!("{nx},{ny},{nz}");
        let mut vbks = Vec::new();
        for (name, bytes, t) in [("int", &ints, ty), ("float", &floats, "f32")] {
            let raw = d.path().join(format!("{ty}_{name}.raw"));
            std::fs::write(&raw, bytes).unwrap();
            let vbk = d.path().join(format!("{ty}_{name}.vbk"));
            ok(&[
                "convert",
                s(&raw),
                "-o",
                s(&vbk),
                "--dims",
                &dims,
                "--type",
                t,
                "--brick-size",
                "16",
                "--quiet",
                "--no-fsync",
            ]);
            vbks.push(vbk);
        }
        let mid = format!("{}", 0.5 * (lo + hi));
        let tf = [
            format!("{}:1,0.5,0.2:0", lo + 0.1 * (hi - lo)),
            format!("{}:1,1,1:0.8", hi),
        ];
        let window = format!("{},{}", 0.5 * (lo + hi), hi - lo);
        let scenes: [Vec<&str>; 4] = [
            vec![
                "--mode",
                "dvr",
                "--tf-point",
                &tf[0],
                "--tf-point",
                &tf[1],
                "--shading",
                "on",
            ],
            vec!["--mode", "mip", "--window", &window],
            vec!["--mode", "iso", "--isovalue", &mid],
            vec![
                "--mode", "slice", "--interp", "nearest", "--window", &window,
            ],
        ];
        for sc in &scenes {
            let mut outs = Vec::new();
            for (i, vbk) in vbks.iter().enumerate() {
                let out = d.path().join(format!("{ty}{i}.exr"));
                let mut args = vec![
                    "render",
                    s(vbk),
                    "-o",
                    s(&out),
                    "--size",
                    "40x36",
                    "--force",
                    "--depth",
                ];
                args.extend(sc.iter().copied());
                ok(&args);
                outs.push(std::fs::read(&out).unwrap());
            }
            assert!(
                outs[0] == outs[1],
                "{ty} {sc:?}: 16-bit and f32 containers differ"
            );
        }
    }
}
