//! Fault injection, each trial checked against an independent expectation (the bytes of an
//! undisturbed run): SIGKILL at random moments of `convert`; random flips and truncations of
//! containers of several codecs through `verify`, `render` and `extract`; flips in every
//! compressed payload encoding of every reader; a full disk (RLIMIT_FSIZE), a read-only folder
//! and a missing folder; concurrent commands racing for one output. Trial counts and outcomes
//! are printed (run with `--nocapture`) and recorded in docs/reliability.md.
use crate::common;
use common::*;
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

/// xorshift64: the trials are random but reproducible.
struct Rng(u64);
impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        self.0
    }
    fn below(&mut self, n: u64) -> u64 {
        self.next() % n.max(1)
    }
}

fn names(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .flatten()
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .collect();
    v.sort();
    v
}

fn temps(dir: &Path) -> Vec<String> {
    names(dir)
        .into_iter()
        .filter(|n| n.starts_with('.') && n.contains(".tmp"))
        .collect()
}

/// A noisy u16 volume of `d` voxels as raw bytes (noise makes zstd work for its time).
fn noisy(path: &Path, d: [usize; 3], seed: u64) {
    let mut r = Rng(seed);
    let b: Vec<u8> = (0..d.iter().product::<usize>())
        .flat_map(|i| {
            let smooth = ((i % d[0]) as f64 / 5.0).sin() * 800.0 + 1000.0;
            ((smooth as u64 + (r.next() >> 58)) as u16).to_le_bytes()
        })
        .collect();
    std::fs::write(path, b).unwrap();
}

fn convert_cmd(inp: &Path, d: [usize; 3], out: &Path, extra: &[&str]) -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_volbrick"));
    let dims = format!("{},{},{}", d[0], d[1], d[2]);
    c.args(["convert", s(inp), "--dims", &dims, "--type", "u16"])
        .args(["--no-fsync", "-q", "-o", s(out)])
        .args(extra)
        .stdout(Stdio::null())
        .stderr(Stdio::piped());
    c
}

fn run(mut c: Command) -> Output {
    c.output().unwrap()
}

// ---- SIGKILL ------------------------------------------------------------------------------

/// 50 SIGKILLs at random moments of `convert`: never a partial file under the output name (it
/// is absent or byte-identical to an undisturbed run), an existing output (overwritten with
/// `--force`) never damaged, and the temporary files the kills leave are removed by the next
/// run to that output.
#[test]
fn sigkill_trials_never_leave_a_partial_output() {
    let dir = tempfile::tempdir().unwrap();
    let d = [128, 128, 96];
    let inp = dir.path().join("in.raw");
    noisy(&inp, d, 7);
    let reference = dir.path().join("ref.vbk");
    let t = Instant::now();
    assert!(
        run(convert_cmd(&inp, d, &reference, &["--codec", "zstd:6"]))
            .status
            .success()
    );
    let full = t.elapsed();
    let want = std::fs::read(&reference).unwrap();
    let out_dir = dir.path().join("out");
    std::fs::create_dir(&out_dir).unwrap();
    let out = out_dir.join("o.vbk");
    let mut rng = Rng(0x9E37_79B9_7F4A_7C15);
    let (mut absent, mut complete, mut old_kept, mut finished) = (0, 0, 0, 0);
    let mut max_temps = 0;
    let trials = 50;
    for i in 0..trials {
        // even trials overwrite an existing good output with --force; odd ones start clean
        let overwrite = i % 2 == 0;
        if overwrite {
            std::fs::copy(&reference, &out).unwrap();
        } else {
            let _ = std::fs::remove_file(&out);
        }
        let extra: &[&str] = if overwrite {
            &["--codec", "zstd:6", "--force"]
        } else {
            &["--codec", "zstd:6"]
        };
        let mut c = convert_cmd(&inp, d, &out, extra);
        c.stderr(Stdio::null());
        let mut child = c.spawn().unwrap();
        let delay = Duration::from_micros(rng.below(full.as_micros() as u64 * 11 / 10));
        std::thread::sleep(delay);
        let _ = child.kill(); // SIGKILL
        let st = child.wait().unwrap();
        if st.success() {
            finished += 1;
        }
        match std::fs::read(&out) {
            Ok(b) => {
                assert!(
                    b == want,
                    "trial {i}: partial or damaged output ({} bytes)",
                    b.len()
                );
                if overwrite && !st.success() {
                    old_kept += 1;
                } else {
                    complete += 1;
                }
            }
            Err(_) => {
                assert!(!overwrite, "trial {i}: the existing output vanished");
                absent += 1;
            }
        }
        max_temps = max_temps.max(temps(&out_dir).len());
    }
    // the next run to the output removes every stale temporary file
    assert!(run(convert_cmd(&inp, d, &out, &["--force"]))
        .status
        .success());
    assert_eq!(temps(&out_dir), Vec::<String>::new());
    eprintln!(
        "sigkill: {trials} trials (convert {full:?}): {absent} absent, {complete} complete, \
         {old_kept} existing output kept, {finished} finished before the kill; at most \
         {max_temps} stale temporary files at once, none after the next run"
    );
}

// ---- container corruption ----------------------------------------------------------------

/// The checksummed byte ranges of a container: its header, index and metadata blocks (from the
/// superblock) and every brick payload (from `inspect --bricks`).
fn checksummed(path: &Path) -> Vec<(u64, u64)> {
    let b = std::fs::read(path).unwrap();
    let u = |i: usize| u64::from_le_bytes(b[16 + 8 * i..24 + 8 * i].try_into().unwrap());
    let mut v = vec![(u(0), u(1)), (u(2), u(3)), (u(4), u(5))];
    let j: serde_json::Value =
        serde_json::from_str(&ok(&["inspect", s(path), "--json", "--bricks"])).unwrap();
    for l in j["levels"].as_array().unwrap() {
        for br in l["brick_list"].as_array().unwrap() {
            let n = br["stored_bytes"].as_u64().unwrap();
            if n > 0 {
                v.push((br["offset"].as_u64().unwrap(), n));
            }
        }
    }
    v
}

/// Every level's voxels, read through the library (None when reading fails).
fn all_voxels(path: &Path) -> Option<Vec<Vec<u8>>> {
    use std::sync::Arc;
    use volbrick::container::{ContainerReader, RegionSource};
    use volbrick::source::VolumeSource;
    let r = Arc::new(ContainerReader::open(path).ok()?);
    let mut out = Vec::new();
    for l in 0..r.header().plan.levels().len() {
        let mut src = RegionSource::level(r.clone(), l).ok()?;
        let h = src.header().clone();
        let mut buf = vec![0u8; h.total_bytes() as usize];
        src.read_slab(0..h.dims[2], &mut buf).ok()?;
        out.push(buf);
    }
    Some(out)
}

/// 1200 random single-byte flips and truncations of containers written with three codecs
/// (none, zstd shuffled, zstd unshuffled): a flip in checksummed bytes always fails `verify`;
/// a flip `verify` accepts reads the original voxels; a truncation always fails. On every 6th
/// trial `render` and `extract` run too: they refuse the corrupt brick naming it (exit 1) or
/// give the undisturbed output; with `--skip-corrupt` they succeed and name what they left out
/// whenever their output differs. Never a panic, never a silently wrong image.
#[test]
fn container_flips_and_truncations_are_detected() {
    use volbrick::container::ContainerReader;
    let dir = tempfile::tempdir().unwrap();
    let d = [48, 40, 36];
    let inp = dir.path().join("in.raw");
    noisy(&inp, d, 11);
    let mut rng = Rng(0x2545_F491_4F6C_DD1D);
    let (mut trials, mut detected, mut benign, mut truncs) = (0u32, 0u32, 0u32, 0u32);
    let (mut cli_runs, mut refused, mut skipped_named) = (0u32, 0u32, 0u32);
    for codec in [
        &["--codec", "none"][..],
        &["--codec", "zstd:3"][..],
        &["--codec", "zstd:3", "--no-shuffle"][..],
    ] {
        let good = dir.path().join("good.vbk");
        let _ = std::fs::remove_file(&good);
        let mut extra = vec!["--brick-size", "16"];
        extra.extend_from_slice(codec);
        assert!(run(convert_cmd(&inp, d, &good, &extra)).status.success());
        let bytes = std::fs::read(&good).unwrap();
        let ranges = checksummed(&good);
        let want = all_voxels(&good).unwrap();
        let good_png = dir.path().join("good.png");
        let good_raw = dir.path().join("good.raw");
        let render = |src: &Path, out: &Path, skip: bool| {
            let mut a = vec!["render", s(src), "-o", s(out), "--size", "48x48", "--force"];
            a.extend(["--quiet", "--lod", "0"]);
            if skip {
                a.push("--skip-corrupt");
            }
            volbrick(&a)
        };
        let extract = |src: &Path, out: &Path, skip: bool| {
            let mut a = vec!["extract", s(src), "-o", s(out), "--force"];
            if skip {
                a.push("--skip-corrupt");
            }
            volbrick(&a)
        };
        assert!(render(&good, &good_png, false).status.success());
        assert!(extract(&good, &good_raw, false).status.success());
        let (gp, gr) = (
            std::fs::read(&good_png).unwrap(),
            std::fs::read(&good_raw).unwrap(),
        );
        let bad = dir.path().join("bad.vbk");
        for t in 0..400 {
            trials += 1;
            let mut b = bytes.clone();
            let truncate = t % 10 == 9;
            let at = rng.below(b.len() as u64);
            if truncate {
                b.truncate(at as usize);
                truncs += 1;
            } else {
                b[at as usize] ^= 1 << rng.below(8);
            }
            std::fs::write(&bad, &b).unwrap();
            let rep = ContainerReader::open_lenient(&bad).map(|r| r.verify());
            let reported = !matches!(&rep, Ok(r) if r.ok());
            let in_sum = !truncate && ranges.iter().any(|&(o, n)| at >= o && at < o + n);
            if truncate || in_sum {
                assert!(
                    reported,
                    "{codec:?} trial {t}: flip at {at} (truncate {truncate}) not detected"
                );
            }
            if reported {
                detected += 1;
                let o = volbrick(&["verify", s(&bad)]);
                assert_eq!(o.status.code(), Some(1), "{codec:?} trial {t}: verify exit");
            } else {
                benign += 1;
                assert!(
                    all_voxels(&bad).as_ref() == Some(&want),
                    "{codec:?} trial {t}: flip at {at} passes verify but changes voxels"
                );
            }
            if t % 6 != 0 {
                continue;
            }
            cli_runs += 1;
            let (png, raw) = (dir.path().join("t.png"), dir.path().join("t.raw"));
            for (o, made, good_out, what) in [
                (render(&bad, &png, false), &png, &gp, "render"),
                (extract(&bad, &raw, false), &raw, &gr, "extract"),
            ] {
                let err = String::from_utf8_lossy(&o.stderr);
                assert!(!err.contains("panicked"), "{what}: {err}");
                match o.status.code() {
                    Some(0) => assert!(
                        std::fs::read(made).unwrap() == *good_out,
                        "{codec:?} trial {t}: {what} succeeded with a wrong output"
                    ),
                    Some(1) => {
                        refused += 1;
                        assert!(!made.exists() || std::fs::remove_file(made).is_ok());
                    }
                    c => panic!("{what}: exit {c:?}: {err}"),
                }
                let _ = std::fs::remove_file(made);
            }
            for (o, made, good_out, what) in [
                (render(&bad, &png, true), &png, &gp, "render --skip-corrupt"),
                (
                    extract(&bad, &raw, true),
                    &raw,
                    &gr,
                    "extract --skip-corrupt",
                ),
            ] {
                let err = String::from_utf8_lossy(&o.stderr);
                assert!(!err.contains("panicked"), "{what}: {err}");
                if o.status.code() == Some(0) {
                    if std::fs::read(made).unwrap() != *good_out {
                        assert!(
                            err.contains("corrupt brick"),
                            "{codec:?} trial {t}: {what} changed the output silently: {err}"
                        );
                        skipped_named += 1;
                    }
                } else {
                    // structure damaged (not a brick): nothing to skip, still an error
                    assert_eq!(o.status.code(), Some(1), "{what}: {err}");
                    assert!(!made.exists());
                }
                let _ = std::fs::remove_file(made);
            }
        }
    }
    assert!(trials >= 1000);
    eprintln!(
        "container corruption: {trials} trials ({truncs} truncations), {detected} detected, \
         {benign} in unchecked padding with identical voxels; {cli_runs} render+extract rounds: \
         {refused} refusals, {skipped_named} --skip-corrupt outputs that differ and name the \
         bricks left out"
    );
}

// ---- compressed payloads -----------------------------------------------------------------

/// Reads every voxel of `path` through the library (what `convert` reads), catching panics.
fn read_input(path: &Path) -> std::thread::Result<Result<Vec<u8>, String>> {
    let p = path.to_path_buf();
    std::panic::catch_unwind(move || {
        let mut src =
            volbrick::input::open_input(&[p], &Default::default()).map_err(|e| e.to_string())?;
        let h = src.header().clone();
        let mut buf = vec![0u8; h.total_bytes() as usize];
        src.read_slab(0..h.dims[2], &mut buf)
            .map_err(|e| e.to_string())?;
        Ok(buf)
    })
}

/// Byte offset where the compressed payload of `bytes` begins, per format.
fn payload_start(name: &str, bytes: &[u8]) -> usize {
    let find = |pat: &[u8]| {
        bytes
            .windows(pat.len())
            .position(|w| w == pat)
            .map(|p| p + pat.len())
            .unwrap()
    };
    if name.ends_with(".nrrd") {
        find(b"\n\n")
    } else if name.ends_with(".mha") {
        find(b"ElementDataFile = LOCAL\n")
    } else if name.ends_with(".nii.gz") {
        10 // after the gzip member header (its MTIME/OS bytes are not checksummed)
    } else {
        8 // TIFF: everything after the byte-order header
    }
}

/// Flips bytes of the compressed payload of every compressed encoding of every reader. Where
/// the encoding carries a checksum (gzip CRC32 + ISIZE for NRRD gzip and NIfTI .nii.gz, zlib
/// Adler-32 for MetaImage, bzip2 block and stream CRCs) a flip is always an error, unless it hit
/// bits that do not change the decoded stream (then the voxels are the original ones). TIFF
/// deflate strips are zlib streams whose Adler-32 the reader verifies (every strip flip is an
/// error: `deflate_strip_flips_are_errors` in formats/tiff/tests), but TIFF's tags (predictor,
/// sample format, …) carry no checksum, and LZW and PackBits strips none at all
/// (docs/reliability.md): a flip there never panics and is an error or a conversion whose
/// voxels differ, counted here.
#[test]
fn compressed_payload_flips_are_errors() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures");
    let dir = tempfile::tempdir().unwrap();
    let mut rng = Rng(0xD1B5_4A32_D192_ED03);
    let cases: [(&str, bool); 8] = [
        ("nrrd/pynrrd_gzip_i16.nrrd", true),
        ("nrrd/pynrrd_bzip2_i16.nrrd", true),
        ("metaimage/sitk_i16_z.mha", true),
        ("nifti/sitk_i16.nii.gz", true),
        ("nifti/nib_i32.nii.gz", true),
        ("tiff/mp_i16_deflate.tif", false),
        ("tiff/mp_u16_lzw.tif", false),
        ("tiff/mp_u8_packbits.tif", false),
    ];
    let mut total = 0;
    for (rel, checksummed) in cases {
        let src = root.join(rel);
        let name = src.file_name().unwrap().to_string_lossy().into_owned();
        let bytes = std::fs::read(&src).unwrap();
        let want = read_input(&src).unwrap().unwrap();
        let start = payload_start(&name, &bytes);
        let flipped = dir.path().join(&name);
        let (mut errors, mut same, mut different) = (0, 0, 0);
        let n = 150;
        for t in 0..n {
            let mut b = bytes.clone();
            let at = start + rng.below((b.len() - start) as u64) as usize;
            b[at] ^= 1 << rng.below(8);
            std::fs::write(&flipped, &b).unwrap();
            match read_input(&flipped) {
                Err(_) => panic!("{name} trial {t}: flip at {at} panicked"),
                Ok(Err(e)) => {
                    assert!(
                        e.contains(&name),
                        "{name}: error does not name the file: {e}"
                    );
                    errors += 1;
                }
                Ok(Ok(v)) if v == want => same += 1,
                Ok(Ok(_)) => {
                    assert!(
                        !checksummed,
                        "{name} trial {t}: flip at {at} accepted with wrong voxels"
                    );
                    different += 1;
                }
            }
        }
        total += n;
        eprintln!(
            "payload flips {name}: {n} trials: {errors} errors, {same} identical voxels, \
             {different} accepted with different voxels (no checksum)"
        );
    }
    assert!(total >= 1000);
}

// ---- full disk, read-only and missing folders ---------------------------------------------

/// A command run with `RLIMIT_FSIZE` = `limit` bytes and SIGXFSZ ignored, so that writing past
/// it fails with EFBIG the way a full disk fails with ENOSPC.
fn with_fsize_limit(args: &[&str], limit: u64) -> Output {
    use std::os::unix::process::CommandExt;
    let mut c = Command::new(env!("CARGO_BIN_EXE_volbrick"));
    c.args(args);
    // SAFETY: between fork and exec only async-signal-safe calls (setrlimit, signal) run.
    unsafe {
        c.pre_exec(move || {
            let lim = libc::rlimit {
                rlim_cur: limit,
                rlim_max: limit,
            };
            if libc::setrlimit(libc::RLIMIT_FSIZE, &lim) != 0 {
                return Err(std::io::Error::last_os_error());
            }
            libc::signal(libc::SIGXFSZ, libc::SIG_IGN);
            Ok(())
        });
    }
    c.output().unwrap()
}

/// `bin` (a copy of the binary that `nobody` can reach, see `common::reachable_binary`) run as user
/// `nobody` when this test runs as root (root ignores folder permissions), else as this user.
fn unprivileged(bin: &Path, args: &[&str]) -> Output {
    use std::os::unix::process::CommandExt;
    let mut c = Command::new(bin);
    c.args(args);
    // SAFETY: geteuid has no preconditions.
    if unsafe { libc::geteuid() } == 0 {
        c.uid(65534).gid(65534);
    }
    c.output().unwrap()
}

/// A full disk (RLIMIT_FSIZE), a read-only folder and a missing folder, for convert, extract
/// and render: exit 1, a message naming the output, and nothing left behind.
#[test]
fn full_disk_readonly_and_missing_folders_fail_cleanly() {
    use std::os::unix::fs::PermissionsExt;
    let (dir, bin) = reachable_binary("volbrick-faults-");
    let d = [96, 96, 64];
    let inp = dir.path().join("in.raw");
    noisy(&inp, d, 3);
    std::fs::set_permissions(&inp, std::fs::Permissions::from_mode(0o644)).unwrap();
    let vbk = dir.path().join("v.vbk");
    assert!(run(convert_cmd(&inp, d, &vbk, &["--codec", "none"]))
        .status
        .success());
    std::fs::set_permissions(&vbk, std::fs::Permissions::from_mode(0o644)).unwrap();
    let before = names(dir.path());
    let full = dir.path().join("full");
    std::fs::create_dir(&full).unwrap();
    let ro = dir.path().join("ro");
    std::fs::create_dir(&ro).unwrap();
    std::fs::set_permissions(&ro, std::fs::Permissions::from_mode(0o555)).unwrap();
    let missing = dir.path().join("missing").join("deeper");
    let dims = "96,96,64";
    let cmds = |out: &Path| -> Vec<Vec<String>> {
        let o = out.to_string_lossy().into_owned();
        let (i, v) = (s(&inp).to_string(), s(&vbk).to_string());
        vec![
            vec![
                "convert",
                &i,
                "--dims",
                dims,
                "--type",
                "u16",
                "-q",
                "-o",
                &format!("{o}.vbk"),
            ],
            vec!["extract", &v, "-o", &format!("{o}.nrrd")],
            vec![
                "render",
                &v,
                "-o",
                &format!("{o}.exr"),
                "--size",
                "256x256",
                "--quiet",
            ],
        ]
        .into_iter()
        .map(|c| c.into_iter().map(String::from).collect())
        .collect()
    };
    let mut n = 0;
    for (place, out) in [
        ("full disk", full.join("o")),
        ("read-only folder", ro.join("o")),
        ("missing folder", missing.join("o")),
    ] {
        for c in cmds(&out) {
            let args: Vec<&str> = c.iter().map(String::as_str).collect();
            let o = match place {
                "full disk" => with_fsize_limit(&args, 64 << 10),
                "read-only folder" => unprivileged(&bin, &args),
                _ => volbrick(&args),
            };
            let err = String::from_utf8_lossy(&o.stderr);
            assert_eq!(o.status.code(), Some(1), "{place} {args:?}: {err}");
            assert!(
                err.contains(s(out.parent().unwrap())),
                "{place} {args:?}: {err}"
            );
            assert!(!err.contains("panicked"), "{place}: {err}");
            let parent = out.parent().unwrap();
            if parent.exists() {
                assert_eq!(
                    names(parent),
                    Vec::<String>::new(),
                    "{place} {args:?}: left files"
                );
            }
            n += 1;
        }
    }
    assert_eq!(
        names(dir.path()).len(),
        before.len() + 2,
        "{:?}",
        names(dir.path())
    );
    eprintln!("full disk / read-only / missing folder: {n} trials, all exit 1, nothing left");
}

// ---- races --------------------------------------------------------------------------------

/// Four converts started together to one output without `--force`, five rounds: exactly one
/// wins, the others exit 1 saying the output exists, the output is the undisturbed bytes and no
/// temporary file is left. The same for two extracts and two renders.
#[test]
fn concurrent_converts_exactly_one_wins() {
    let dir = tempfile::tempdir().unwrap();
    let d = [128, 128, 64];
    let inp = dir.path().join("in.raw");
    noisy(&inp, d, 5);
    let reference = dir.path().join("ref.vbk");
    assert!(run(convert_cmd(&inp, d, &reference, &[])).status.success());
    let want = std::fs::read(&reference).unwrap();
    let out_dir = dir.path().join("race");
    std::fs::create_dir(&out_dir).unwrap();
    let out = out_dir.join("o.vbk");
    let mut late_losers = 0;
    for round in 0..5 {
        let _ = std::fs::remove_file(&out);
        let children: Vec<_> = (0..4)
            .map(|_| convert_cmd(&inp, d, &out, &[]).spawn().unwrap())
            .collect();
        let results: Vec<Output> = children
            .into_iter()
            .map(|c| c.wait_with_output().unwrap())
            .collect();
        let wins = results.iter().filter(|o| o.status.success()).count();
        assert_eq!(wins, 1, "round {round}: {wins} winners");
        for o in results.iter().filter(|o| !o.status.success()) {
            let err = String::from_utf8_lossy(&o.stderr);
            assert_eq!(o.status.code(), Some(1), "{err}");
            assert!(err.contains("exists"), "round {round}: {err}");
            late_losers += 1;
        }
        assert!(
            std::fs::read(&out).unwrap() == want,
            "round {round}: output damaged"
        );
        assert_eq!(names(&out_dir), vec!["o.vbk".to_string()], "round {round}");
    }
    for (what, args) in [
        ("extract", vec!["extract", s(&reference), "-o"]),
        (
            "render",
            vec!["render", s(&reference), "--size", "64x64", "--quiet", "-o"],
        ),
    ] {
        let target: PathBuf = out_dir.join(if what == "extract" { "x.nrrd" } else { "x.png" });
        let children: Vec<_> = (0..2)
            .map(|_| {
                Command::new(env!("CARGO_BIN_EXE_volbrick"))
                    .args(&args)
                    .arg(&target)
                    .stdout(Stdio::null())
                    .stderr(Stdio::piped())
                    .spawn()
                    .unwrap()
            })
            .collect();
        let results: Vec<Output> = children
            .into_iter()
            .map(|c| c.wait_with_output().unwrap())
            .collect();
        assert_eq!(
            results.iter().filter(|o| o.status.success()).count(),
            1,
            "{what}"
        );
        for o in results.iter().filter(|o| !o.status.success()) {
            assert!(
                String::from_utf8_lossy(&o.stderr).contains("exists"),
                "{what}"
            );
        }
    }
    assert_eq!(temps(&out_dir), Vec::<String>::new());
    eprintln!("races: 5 rounds of 4 converts, 1 of 2 extracts, 1 of 2 renders: one winner each, {late_losers} convert losers said `exists`");
}
