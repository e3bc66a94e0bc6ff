//! `volbrick batch` and `batch-report` through the binary: discovery over a mixed tree,
//! byte-identity with `convert`, resume after SIGKILL, reconversion of changed items, shards,
//! manifests.
use crate::common;

use common::s;
use serde_json::Value;
use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant, SystemTime};

const FIX: &str = env!("CARGO_MANIFEST_DIR");

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_volbrick"))
}

fn run(args: &[&str]) -> Output {
    bin().args(args).output().unwrap()
}

fn text(o: &Output) -> String {
    format!(
        "exit {:?}\nstdout:\n{}\nstderr:\n{}",
        o.status.code(),
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

fn copy(from: &str, to: &Path) {
    std::fs::create_dir_all(to.parent().unwrap()).unwrap();
    std::fs::copy(Path::new(FIX).join("fixtures").join(from), to).unwrap();
}

/// The mixed tree: two DICOM series in one folder, a series split over two folders,
/// NRRD attached and detached, MHA, NIfTI, a TIFF stack, an unknown file and a broken file.
fn mixed_tree(root: &Path) {
    let fx = Path::new(FIX).join("fixtures");
    for sub in ["a", "b"] {
        for e in std::fs::read_dir(fx.join("dicom/series/two_series").join(sub)).unwrap() {
            let p = e.unwrap().path();
            copy(
                &format!(
                    "dicom/series/two_series/{sub}/{}",
                    p.file_name().unwrap().to_str().unwrap()
                ),
                &root.join("dicom/mixed").join(p.file_name().unwrap()),
            );
        }
    }
    let mut ct: Vec<PathBuf> = std::fs::read_dir(fx.join("dicom/series/ct_shuffled"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    ct.sort();
    for (i, p) in ct.iter().enumerate() {
        let part = if i < 5 { "p1" } else { "p2" };
        copy(
            &format!(
                "dicom/series/ct_shuffled/{}",
                p.file_name().unwrap().to_str().unwrap()
            ),
            &root
                .join("dicom/split")
                .join(part)
                .join(p.file_name().unwrap()),
        );
    }
    copy("nrrd/pynrrd_raw_i16.nrrd", &root.join("nrrd/attached.nrrd"));
    copy(
        "nrrd/pynrrd_detached.nhdr",
        &root.join("nrrd/pynrrd_detached.nhdr"),
    );
    copy(
        "nrrd/pynrrd_detached.raw",
        &root.join("nrrd/pynrrd_detached.raw"),
    );
    copy("metaimage/sitk_i16.mha", &root.join("mha/sitk_i16.mha"));
    copy("nifti/nib_i32.nii.gz", &root.join("nii/nib_i32.nii.gz"));
    for e in std::fs::read_dir(fx.join("tiff/slices")).unwrap() {
        let p = e.unwrap().path();
        if p.extension().is_some_and(|x| x == "tif") {
            copy(
                &format!("tiff/slices/{}", p.file_name().unwrap().to_str().unwrap()),
                &root.join("stack").join(p.file_name().unwrap()),
            );
        }
    }
    std::fs::write(root.join("notes.txt"), "not a scan\n").unwrap();
    copy("bad/nrrd-bad-sizes.nrrd", &root.join("nrrd/broken.nrrd"));
}

fn report_lines(path: &Path) -> Vec<Value> {
    std::fs::read_to_string(path)
        .unwrap_or_default()
        .lines()
        .filter(|l| !l.trim().is_empty())
        .map(|l| serde_json::from_str(l).unwrap())
        .collect()
}

fn files_under(dir: &Path) -> BTreeSet<String> {
    walk(dir)
        .into_iter()
        .map(|p| p.strip_prefix(dir).unwrap().to_string_lossy().into_owned())
        .collect()
}

fn walk(dir: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    let Ok(rd) = std::fs::read_dir(dir) else {
        return out;
    };
    for e in rd {
        let p = e.unwrap().path();
        if p.is_dir() {
            out.extend(walk(&p));
        } else {
            out.push(p);
        }
    }
    out
}

fn vbk_outputs(dir: &Path) -> BTreeMap<String, Vec<u8>> {
    walk(dir)
        .into_iter()
        .filter(|p| p.extension().is_some_and(|e| e == "vbk"))
        .map(|p| {
            (
                p.strip_prefix(dir).unwrap().to_string_lossy().into_owned(),
                std::fs::read(&p).unwrap(),
            )
        })
        .collect()
}

fn temp_files(dir: &Path) -> Vec<String> {
    walk(dir)
        .into_iter()
        .map(|p| p.file_name().unwrap().to_string_lossy().into_owned())
        .filter(|n| n.starts_with('.') && n.contains(".tmp"))
        .collect()
}

/// `volbrick convert` with the command the report gives for an item, plus `--fingerprint`.
fn convert_like(line: &Value, out: &Path) -> Vec<u8> {
    let cmd: Vec<String> = line["command"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_str().unwrap().to_string())
        .collect();
    assert_eq!(&cmd[..2], ["volbrick", "convert"]);
    let o = bin()
        .args(&cmd[1..])
        .args(["-o", s(out), "--fingerprint", "-q", "--force"])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", text(&o));
    std::fs::read(out).unwrap()
}

#[test]
fn mixed_tree_outputs_equal_convert_and_broken_file_fails() {
    let t = tempfile::tempdir().unwrap();
    let root = t.path().join("tree");
    mixed_tree(&root);
    let out = t.path().join("out");
    let o = run(&["batch", s(&root), "-o", s(&out), "--jobs", "2"]);
    assert_eq!(o.status.code(), Some(1), "{}", text(&o));
    let lines = report_lines(&out.join("batch-report.jsonl"));
    let by_status = |st: &str| -> BTreeSet<String> {
        lines
            .iter()
            .filter(|l| l["status"] == st)
            .map(|l| l["output"].as_str().unwrap().to_string())
            .collect()
    };
    // The right outputs: one per series (the two in one folder apart, the split one whole),
    // one per file, one for the stack, the detached .raw not counted.
    let want: BTreeSet<String> = [
        "dicom/mixed/CT_first_series_9b3d92c4.vbk",
        "dicom/mixed/CT_second_series_9987da7b.vbk",
        "dicom/split/CT_ct_shuffled_15be0b59.vbk",
        "mha/sitk_i16.vbk",
        "nii/nib_i32.vbk",
        "nrrd/attached.vbk",
        "nrrd/pynrrd_detached.vbk",
        "stack.vbk",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    assert_eq!(by_status("done"), want, "{}", text(&o));
    let outs = vbk_outputs(&out);
    assert_eq!(outs.keys().cloned().collect::<BTreeSet<_>>(), want);
    // The split series is one item of all 10 slices.
    let split = lines
        .iter()
        .find(|l| l["output"] == "dicom/split/CT_ct_shuffled_15be0b59.vbk")
        .unwrap();
    assert_eq!(split["dims"], serde_json::json!([24, 20, 10]));
    assert!(split["series"].as_str().unwrap().starts_with("1.2.826."));
    // Byte-identical to convert on each item.
    for l in lines.iter().filter(|l| l["status"] == "done") {
        let mine = &outs[l["output"].as_str().unwrap()];
        let theirs = convert_like(l, &t.path().join("ref.vbk"));
        assert!(
            *mine == theirs,
            "{} differs from convert {:?}",
            l["output"],
            l["command"]
        );
        for k in ["seconds", "input_bytes", "output_bytes", "levels", "type"] {
            assert!(!l[k].is_null(), "{k} missing in {l}");
        }
        assert_eq!(l["output_bytes"].as_u64().unwrap(), mine.len() as u64);
    }
    // The broken file: failed, with the message convert prints.
    let broken = lines
        .iter()
        .find(|l| l["input"].as_str().unwrap().ends_with("broken.nrrd"))
        .unwrap();
    assert_eq!(broken["status"], "failed");
    let c = run(&[
        "convert",
        broken["input"].as_str().unwrap(),
        "-o",
        s(&t.path().join("b.vbk")),
    ]);
    assert_eq!(c.status.code(), Some(1));
    let convert_msg = String::from_utf8_lossy(&c.stderr).trim().to_string();
    assert_eq!(
        convert_msg,
        format!("volbrick: error: {}", broken["error"].as_str().unwrap())
    );
    // The unknown file is listed with a reason; the detached data file is not listed.
    let unknown: Vec<&Value> = lines
        .iter()
        .filter(|l| l["status"] == "skipped-unknown")
        .collect();
    assert_eq!(unknown.len(), 1, "{unknown:?}");
    assert!(unknown[0]["input"].as_str().unwrap().ends_with("notes.txt"));
    assert!(!unknown[0]["warnings"][0].as_str().unwrap().is_empty());
    // batch-report agrees and exits 1 (one failure).
    let r = run(&["batch-report", s(&out), "--json"]);
    assert_eq!(r.status.code(), Some(1), "{}", text(&r));
    let m: Value = serde_json::from_slice(&r.stdout).unwrap();
    assert_eq!(m["counts"]["done"], 8);
    assert_eq!(m["counts"]["failed"], 1);
    assert_eq!(m["missing"].as_array().unwrap().len(), 0);

    // --dry-run lists the same work and changes nothing.
    let dry_out = t.path().join("dry");
    let d = run(&["batch", s(&root), "-o", s(&dry_out), "--dry-run", "--json"]);
    assert!(d.status.success(), "{}", text(&d));
    assert!(!dry_out.exists());
    let listed: BTreeSet<(String, String)> = String::from_utf8_lossy(&d.stdout)
        .lines()
        .map(|l| serde_json::from_str::<Value>(l).unwrap())
        .filter(|v| v.get("output").is_some())
        .map(|v| {
            (
                v["input"].as_str().unwrap().to_string(),
                v["output"].as_str().unwrap().to_string(),
            )
        })
        .collect();
    let ran: BTreeSet<(String, String)> = lines
        .iter()
        .filter(|l| l["status"] == "done" || l["status"] == "failed")
        .map(|l| {
            (
                l["input"].as_str().unwrap().to_string(),
                l["output"].as_str().unwrap().to_string(),
            )
        })
        .collect();
    assert_eq!(listed, ran);
    // The table form names format, dims and type.
    let d = run(&["batch", s(&root), "-o", s(&dry_out), "--dry-run"]);
    let table = String::from_utf8_lossy(&d.stdout);
    assert!(table.contains("11×9×6") && table.contains("i16") && table.contains("nrrd"));
}

/// An attached NRRD of noise (u16), for items that take a moment to convert.
fn noise_nrrd(path: &Path, n: usize, seed: u64) {
    let mut x = seed | 1;
    let mut data = format!(
        "NRRD0004\ntype: uint16\ndimension: 3\nsizes: {n} {n} {n}\nencoding: raw\nendian: little\n\n"
    )
    .into_bytes();
    for _ in 0..n * n * n {
        x ^= x << 13;
        x ^= x >> 7;
        x ^= x << 17;
        data.extend_from_slice(&((x >> 50) as u16).to_le_bytes());
    }
    std::fs::create_dir_all(path.parent().unwrap()).unwrap();
    std::fs::write(path, data).unwrap();
}

fn noise_tree(root: &Path, count: usize) {
    for i in 0..count {
        noise_nrrd(
            &root.join(format!("d{}/v{i}.nrrd", i % 3)),
            80,
            1000 + i as u64,
        );
    }
}

fn mtimes(dir: &Path) -> BTreeMap<String, SystemTime> {
    walk(dir)
        .into_iter()
        .filter(|p| p.extension().is_some_and(|e| e == "vbk"))
        .map(|p| {
            (
                p.strip_prefix(dir).unwrap().to_string_lossy().into_owned(),
                std::fs::metadata(&p).unwrap().modified().unwrap(),
            )
        })
        .collect()
}

#[test]
fn sigkill_then_rerun_completes_without_redoing_finished_items() {
    let t = tempfile::tempdir().unwrap();
    let root = t.path().join("tree");
    noise_tree(&root, 8);
    let args = |out: &Path| -> Vec<String> {
        [
            "batch",
            s(&root),
            "-o",
            s(out),
            "--jobs",
            "2",
            "--codec",
            "zstd:12",
            "-q",
        ]
        .iter()
        .map(|s| s.to_string())
        .collect()
    };
    // The reference: one uninterrupted run.
    let reference = t.path().join("ref");
    let o = bin().args(args(&reference)).output().unwrap();
    assert!(o.status.success(), "{}", text(&o));
    let want = vbk_outputs(&reference);
    assert_eq!(want.len(), 8);

    let out = t.path().join("out");
    let report = out.join("batch-report.jsonl");
    // Kill points: while the first output is being written, after 2 items, after 5.
    enum At {
        Temp,
        Lines(usize),
    }
    for at in [At::Temp, At::Lines(2), At::Lines(5)] {
        let before = mtimes(&out);
        let lines_before = report_lines(&report).len();
        let mut child = bin()
            .args(args(&out))
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap();
        let t0 = Instant::now();
        loop {
            let hit = match at {
                At::Temp => !temp_files(&out).is_empty(),
                At::Lines(n) => report_lines(&report).len() >= lines_before + n,
            };
            if hit || t0.elapsed() > Duration::from_secs(60) {
                break;
            }
            if let Ok(Some(_)) = child.try_wait() {
                break;
            }
            std::thread::sleep(Duration::from_millis(2));
        }
        let _ = child.kill(); // SIGKILL: no handler runs
        let _ = child.wait();
        // What was complete before this run is untouched.
        let after = mtimes(&out);
        for (k, m) in &before {
            assert_eq!(after.get(k), Some(m), "{k} was rewritten");
        }
    }
    let before = mtimes(&out);
    // The kills came midway: some items were left to do.
    assert!(before.len() < 8, "every item finished before the last kill");
    let o = bin().args(args(&out)).output().unwrap();
    assert!(o.status.success(), "{}", text(&o));
    // Complete, identical outputs; no temporary file left.
    assert_eq!(vbk_outputs(&out), want);
    assert_eq!(temp_files(&out), Vec::<String>::new());
    // Finished items were not converted again: their files kept their mtimes, and no item has
    // two `done` lines in the report.
    let after = mtimes(&out);
    for (k, m) in &before {
        assert_eq!(after.get(k), Some(m), "{k} was converted again");
    }
    let lines = report_lines(&report);
    let mut done: BTreeMap<String, usize> = BTreeMap::new();
    for l in &lines {
        if l["status"] == "done" {
            *done
                .entry(l["output"].as_str().unwrap().into())
                .or_default() += 1;
        }
    }
    assert!(done.values().all(|&n| n == 1), "{done:?}");
    let last_run: Vec<&Value> = lines.iter().rev().take(8).collect();
    let skipped = last_run
        .iter()
        .filter(|l| l["status"] == "skipped-complete")
        .count();
    assert_eq!(skipped, before.len(), "{last_run:?}");
    let r = run(&["batch-report", s(&out)]);
    assert!(r.status.success(), "{}", text(&r));
}

#[test]
fn touched_input_and_changed_option_are_converted_again() {
    let t = tempfile::tempdir().unwrap();
    let root = t.path().join("tree");
    mixed_tree(&root);
    std::fs::remove_file(root.join("nrrd/broken.nrrd")).unwrap();
    let out = t.path().join("out");
    let o = run(&["batch", s(&root), "-o", s(&out), "-q"]);
    assert!(o.status.success(), "{}", text(&o));
    let first = mtimes(&out);
    std::thread::sleep(Duration::from_millis(20));
    // Touch the detached data file of one NRRD (its header is unchanged).
    let f = std::fs::File::options()
        .write(true)
        .open(root.join("nrrd/pynrrd_detached.raw"))
        .unwrap();
    f.set_modified(SystemTime::now() + Duration::from_secs(5))
        .unwrap();
    drop(f);
    let o = run(&["batch", s(&root), "-o", s(&out), "-q"]);
    assert!(o.status.success(), "{}", text(&o));
    let lines = report_lines(&out.join("batch-report.jsonl"));
    let second: Vec<&Value> = lines.iter().rev().take(9).collect();
    let redone: Vec<&str> = second
        .iter()
        .filter(|l| l["status"] == "done")
        .map(|l| l["output"].as_str().unwrap())
        .collect();
    assert_eq!(redone, ["nrrd/pynrrd_detached.vbk"]);
    let after = mtimes(&out);
    for (k, m) in &first {
        if k != "nrrd/pynrrd_detached.vbk" {
            assert_eq!(after[k], *m, "{k}");
        }
    }
    // A changed option: every item again, equal to convert with that option.
    let o = run(&["batch", s(&root), "-o", s(&out), "-q", "--brick-size", "16"]);
    assert!(o.status.success(), "{}", text(&o));
    let lines = report_lines(&out.join("batch-report.jsonl"));
    let third: Vec<&Value> = lines.iter().rev().take(9).collect();
    let done: Vec<&&Value> = third.iter().filter(|l| l["status"] == "done").collect();
    assert_eq!(done.len(), 8);
    let outs = vbk_outputs(&out);
    for l in done {
        assert!(l["command"]
            .as_array()
            .unwrap()
            .iter()
            .any(|a| a == "--brick-size"));
        let theirs = convert_like(l, &t.path().join("ref.vbk"));
        assert!(outs[l["output"].as_str().unwrap()] == theirs);
    }
    // Another file at an output name: --on-exists decides (default fail, naming the file).
    let victim = out.join("mha/sitk_i16.vbk");
    std::fs::write(&victim, b"not mine").unwrap();
    let o = run(&["batch", s(&root), "-o", s(&out), "-q", "--brick-size", "16"]);
    assert_eq!(o.status.code(), Some(1));
    let last = report_lines(&out.join("batch-report.jsonl"));
    let l = last
        .iter()
        .rev()
        .find(|l| l["output"] == "mha/sitk_i16.vbk")
        .unwrap();
    assert_eq!(l["status"], "failed");
    assert!(l["error"].as_str().unwrap().contains(s(&victim)), "{l}");
    assert_eq!(std::fs::read(&victim).unwrap(), b"not mine");
    let o = run(&[
        "batch",
        s(&root),
        "-o",
        s(&out),
        "-q",
        "--brick-size",
        "16",
        "--on-exists",
        "overwrite",
        "--verify-existing",
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let o = run(&["verify", s(&victim)]);
    assert!(o.status.success());
}

#[test]
fn three_shards_equal_the_unsharded_run() {
    let t = tempfile::tempdir().unwrap();
    let root = t.path().join("tree");
    mixed_tree(&root);
    std::fs::remove_file(root.join("nrrd/broken.nrrd")).unwrap();
    noise_tree(&root.join("noise"), 4);
    let whole = t.path().join("whole");
    let o = run(&["batch", s(&root), "-o", s(&whole), "-q"]);
    assert!(o.status.success(), "{}", text(&o));
    let sharded = t.path().join("sharded");
    // Three processes at once: --shard, a Slurm array task, a Kubernetes index.
    let base = |c: &mut Command| {
        c.args(["batch", s(&root), "-o", s(&sharded), "-q", "--jobs", "1"]);
    };
    let mut a = bin();
    base(&mut a);
    a.args(["--shard", "0/3"]);
    let mut b = bin();
    base(&mut b);
    b.env("SLURM_ARRAY_TASK_ID", "11")
        .env("SLURM_ARRAY_TASK_MIN", "10")
        .env("SLURM_ARRAY_TASK_MAX", "12")
        .env("SLURM_ARRAY_TASK_COUNT", "3");
    let mut c = bin();
    base(&mut c);
    c.env("JOB_COMPLETION_INDEX", "2").args(["--shards", "3"]);
    let kids: Vec<_> = [a, b, c].iter_mut().map(|c| c.spawn().unwrap()).collect();
    for mut k in kids {
        assert!(k.wait().unwrap().success());
    }
    assert_eq!(vbk_outputs(&sharded), vbk_outputs(&whole));
    for k in 0..3 {
        assert!(sharded
            .join(format!("batch-report.{k}-of-3.jsonl"))
            .exists());
    }
    // No item twice, none missing; the merged report equals the unsharded one.
    let r = run(&["batch-report", s(&sharded), "--json"]);
    assert!(r.status.success(), "{}", text(&r));
    let m: Value = serde_json::from_slice(&r.stdout).unwrap();
    assert_eq!(m["converted_more_than_once"], serde_json::json!({}));
    let mut per_key: BTreeMap<String, usize> = BTreeMap::new();
    for k in 0..3 {
        for l in report_lines(&sharded.join(format!("batch-report.{k}-of-3.jsonl"))) {
            *per_key
                .entry(l["key"].as_str().unwrap().into())
                .or_default() += 1;
        }
    }
    assert!(per_key.values().all(|&n| n == 1), "{per_key:?}");
    let w = run(&["batch-report", s(&whole), "--json"]);
    let wm: Value = serde_json::from_slice(&w.stdout).unwrap();
    assert_eq!(m["counts"], wm["counts"]);
    let outs = |v: &Value| -> BTreeSet<(String, String)> {
        v["items"]
            .as_array()
            .unwrap()
            .iter()
            .map(|l| {
                (
                    l["key"].as_str().unwrap().to_string(),
                    l["status"].as_str().unwrap().to_string(),
                )
            })
            .collect()
    };
    assert_eq!(outs(&m), outs(&wm));
    // Shards are balanced by bytes: the four noise volumes (most of the bytes) are not all on
    // one shard.
    let shards_of_noise: BTreeSet<String> = m["items"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|l| l["key"].as_str().unwrap().starts_with("noise/"))
        .map(|l| l["shard"].as_str().unwrap().to_string())
        .collect();
    assert!(shards_of_noise.len() >= 2, "{shards_of_noise:?}");
    // Running a shard again is idempotent.
    let o = run(&["batch", s(&root), "-o", s(&sharded), "-q", "--shard", "1/3"]);
    assert!(o.status.success());
    let again = report_lines(&sharded.join("batch-report.1-of-3.jsonl"));
    let n = again.len() / 2;
    assert!(again[n..].iter().all(|l| l["status"] == "skipped-complete"));
    // A Slurm array with gaps is refused.
    let o = bin()
        .args(["batch", s(&root), "-o", s(&sharded), "-q"])
        .env("SLURM_ARRAY_TASK_ID", "101")
        .env("SLURM_ARRAY_TASK_MIN", "1")
        .env("SLURM_ARRAY_TASK_MAX", "121")
        .env("SLURM_ARRAY_TASK_COUNT", "42")
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(e.contains("contiguous") && e.contains("--shard"), "{e}");
}

fn manifest_err(t: &Path, name: &str, body: &str) -> String {
    let m = t.join(name);
    std::fs::write(&m, body).unwrap();
    let o = run(&[
        "batch",
        "--manifest",
        s(&m),
        "-o",
        s(&t.join("mout")),
        "--dry-run",
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    String::from_utf8_lossy(&o.stderr).into_owned()
}

#[test]
fn bad_manifests_exit_2_naming_the_line() {
    let t = tempfile::tempdir().unwrap();
    let d = t.path();
    copy("nrrd/pynrrd_raw_i16.nrrd", &d.join("a.nrrd"));
    std::fs::write(d.join("v.raw"), vec![0u8; 4 * 4 * 4 * 2]).unwrap();
    let e = manifest_err(d, "m1.csv", "input,codec\na.nrrd,zstd:1\n");
    assert!(
        e.contains("line 1") && e.contains("missing column `output`"),
        "{e}"
    );
    let e = manifest_err(
        d,
        "m2.jsonl",
        "{\"input\":\"a.nrrd\",\"output\":\"a\"}\n{\"input\":\"a.nrrd\",\"output\":\"b\",\"colour\":\"red\"}\n",
    );
    assert!(
        e.contains("line 2") && e.contains("unknown option `colour`"),
        "{e}"
    );
    let e = manifest_err(
        d,
        "m3.csv",
        "input,output,codec\na.nrrd,x,zstd:1\na.nrrd,y,none\na.nrrd,x.vbk,none\n",
    );
    assert!(
        e.contains("line 4") && e.contains("duplicate output") && e.contains("line 2"),
        "{e}"
    );
    let e = manifest_err(d, "m4.csv", "input,output,type\nv.raw,v,u16\n");
    assert!(e.contains("line 2") && e.contains("dims"), "{e}");
    let e = manifest_err(d, "m5.csv", "input,output\nv.raw,v\n");
    assert!(e.contains("line 2") && e.contains("dims"), "{e}");
    let e = manifest_err(d, "m6.csv", "input,output,codec\na.nrrd,a,zstd:99\n");
    assert!(e.contains("line 2") && e.contains("zstd"), "{e}");
}

#[test]
fn manifest_items_equal_convert_with_their_options() {
    let t = tempfile::tempdir().unwrap();
    let d = t.path().join("in");
    copy("nrrd/pynrrd_raw_i16.nrrd", &d.join("a.nrrd"));
    let vox: Vec<u8> = (0..20 * 18 * 7u32)
        .flat_map(|i| ((i * 37) as u16).to_le_bytes())
        .collect();
    std::fs::write(d.join("v.raw"), vox).unwrap();
    let m = d.join("work.csv");
    std::fs::write(
        &m,
        "input,output,dims,type,codec,brick_size\nv.raw,raws/v,\"20,18,7\",u16,none,16\na.nrrd,a,,,zstd:1,\n",
    )
    .unwrap();
    let out = t.path().join("out");
    let o = run(&[
        "batch",
        "--manifest",
        s(&m),
        "-o",
        s(&out),
        "-q",
        "--filter",
        "max",
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let lines = report_lines(&out.join("batch-report.jsonl"));
    assert_eq!(lines.len(), 2);
    let outs = vbk_outputs(&out);
    for l in &lines {
        assert_eq!(l["status"], "done");
        let cmd = l["command"].to_string();
        assert!(cmd.contains("\"--filter\",\"max\""), "{cmd}");
        let theirs = convert_like(l, &t.path().join("ref.vbk"));
        assert!(outs[l["output"].as_str().unwrap()] == theirs);
    }
    let raw = lines.iter().find(|l| l["output"] == "raws/v.vbk").unwrap();
    assert_eq!(raw["dims"], serde_json::json!([20, 18, 7]));
    let insp = run(&["inspect", s(&out.join("raws/v.vbk")), "--json"]);
    let v: Value = serde_json::from_slice(&insp.stdout).unwrap();
    assert_eq!(v["brick_size"], 16);
    assert_eq!(v["codec"], "none");
}

#[test]
fn colliding_names_are_refused_before_any_work() {
    let t = tempfile::tempdir().unwrap();
    let root = t.path().join("tree");
    copy("nrrd/pynrrd_raw_i16.nrrd", &root.join("x/scan.nrrd"));
    copy("metaimage/sitk_i16.mha", &root.join("x/scan.mha"));
    let out = t.path().join("out");
    let o = run(&["batch", s(&root), "-o", s(&out)]);
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(
        e.contains("scan.nrrd") && e.contains("scan.mha") && e.contains("--name"),
        "{e}"
    );
    assert!(!out.exists());
    let o = run(&[
        "batch",
        s(&root),
        "-o",
        s(&out),
        "-q",
        "--name",
        "{dir}/{name}-{format}",
    ]);
    assert!(o.status.success(), "{}", text(&o));
    assert_eq!(
        files_under(&out)
            .into_iter()
            .filter(|f| f.ends_with(".vbk"))
            .collect::<Vec<_>>(),
        ["x/scan-metaimage.vbk", "x/scan-nrrd.vbk"]
    );
}

#[test]
fn split_series_say_why_and_localizers_can_be_left_out() {
    let t = tempfile::tempdir().unwrap();
    let root = t.path().join("tree");
    let fx = Path::new(FIX).join("fixtures/dicom/series");
    for e in std::fs::read_dir(fx.join("split_uid")).unwrap() {
        let n = e.unwrap().file_name();
        copy(
            &format!("dicom/series/split_uid/{}", n.to_str().unwrap()),
            &root.join("split").join(&n),
        );
    }
    // One slice of another series: a one-slice part, which counts as a localizer.
    let one = std::fs::read_dir(fx.join("two_series/b"))
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .min()
        .unwrap();
    copy(
        &format!("dicom/series/two_series/b/{}", one.to_str().unwrap()),
        &root.join("scout").join(&one),
    );
    copy("nrrd/pynrrd_raw_i16.nrrd", &root.join("a.nrrd"));
    let out = t.path().join("out");
    let o = run(&["batch", s(&root), "-o", s(&out), "-q", "--spacing", "1,1,2"]);
    assert!(o.status.success(), "{}", text(&o));
    let lines = report_lines(&out.join("batch-report.jsonl"));
    let parts: Vec<&Value> = lines
        .iter()
        .filter(|l| {
            l["series"]
                .as_str()
                .is_some_and(|s| s.starts_with("1.2.826.0.1.3680043.8.498.1740"))
        })
        .collect();
    assert_eq!(parts.len(), 2);
    for p in &parts {
        let w = p["warnings"].to_string();
        assert!(w.contains("split series") && w.contains("of 2"), "{w}");
    }
    let second = parts
        .iter()
        .find(|p| p["series"].as_str().unwrap().ends_with("#2"))
        .unwrap();
    assert!(second["warnings"]
        .to_string()
        .contains("orientation differs"));
    let scout = lines
        .iter()
        .find(|l| l["input"].as_str().unwrap().ends_with("scout"))
        .unwrap();
    assert_eq!(scout["status"], "done");
    assert!(scout["warnings"].to_string().contains("localizer"));
    let a = lines.iter().find(|l| l["key"] == "a.nrrd").unwrap();
    assert!(
        a["warnings"].to_string().contains("spacing overridden"),
        "{a}"
    );
    assert!(a["error"].is_null());
    // --skip-localizers leaves the one-slice part out, with the reason.
    let out2 = t.path().join("out2");
    let o = run(&["batch", s(&root), "-o", s(&out2), "-q", "--skip-localizers"]);
    assert!(o.status.success(), "{}", text(&o));
    let lines = report_lines(&out2.join("batch-report.jsonl"));
    let l = lines
        .iter()
        .find(|l| l["input"].as_str().unwrap().ends_with("scout"))
        .unwrap();
    assert_eq!(l["status"], "skipped-localizer");
    assert!(l["warnings"].to_string().contains("1 slice"));
    assert_eq!(vbk_outputs(&out2).len(), 3);
}

#[test]
fn verify_existing_reconverts_an_output_with_a_bad_brick() {
    let t = tempfile::tempdir().unwrap();
    let root = t.path().join("tree");
    noise_nrrd(&root.join("n.nrrd"), 40, 7);
    let out = t.path().join("out");
    let o = run(&["batch", s(&root), "-o", s(&out), "-q", "--codec", "none"]);
    assert!(o.status.success(), "{}", text(&o));
    let vbk = out.join("n.vbk");
    let good = std::fs::read(&vbk).unwrap();
    // Flip a byte inside the first brick's payload (offset from inspect --bricks).
    let i = run(&["inspect", s(&vbk), "--json", "--bricks"]);
    let v: Value = serde_json::from_slice(&i.stdout).unwrap();
    let b = &v["levels"][0]["brick_list"][0];
    let off = b["offset"].as_u64().unwrap() as usize + 10;
    let mut bad = good.clone();
    bad[off] ^= 0xff;
    std::fs::write(&vbk, &bad).unwrap();
    // Without --verify-existing only the header/index/metadata checksums are checked.
    let o = run(&["batch", s(&root), "-o", s(&out), "-q", "--codec", "none"]);
    assert!(o.status.success());
    assert_eq!(
        report_lines(&out.join("batch-report.jsonl"))
            .last()
            .unwrap()["status"],
        "skipped-complete"
    );
    let o = run(&[
        "batch",
        s(&root),
        "-o",
        s(&out),
        "-q",
        "--codec",
        "none",
        "--verify-existing",
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let last = report_lines(&out.join("batch-report.jsonl")).pop().unwrap();
    assert_eq!(last["status"], "done");
    assert!(last["warnings"].to_string().contains("--verify-existing"));
    assert_eq!(std::fs::read(&vbk).unwrap(), good);
}

/// An attached gzip NRRD whose header claims `n`³ u16 but whose data is not a gzip stream:
/// its header opens (so discovery knows its size and starts it first, largest first), and
/// `convert` fails on the data.
fn broken_gzip_nrrd(path: &Path, n: usize) {
    let mut data = format!(
        "NRRD0004\ntype: uint16\ndimension: 3\nsizes: {n} {n} {n}\nencoding: gzip\nendian: little\n\n"
    )
    .into_bytes();
    data.extend_from_slice(b"this is not a gzip stream");
    std::fs::create_dir_all(path.parent().unwrap()).unwrap();
    std::fs::write(path, data).unwrap();
}

fn statuses(lines: &[Value]) -> BTreeMap<String, String> {
    lines
        .iter()
        .map(|l| {
            (
                l["input"].as_str().unwrap().to_string(),
                l["status"].as_str().unwrap().to_string(),
            )
        })
        .collect()
}

#[test]
fn fail_fast_stops_starting_items_after_a_failure() {
    let t = tempfile::tempdir().unwrap();
    let root = t.path().join("in");
    noise_tree(&root, 5);
    // Larger than every other item, so it starts first; its name sorts last, so it is the
    // size and not the key that puts it first.
    let broken = root.join("zz/broken.nrrd");
    broken_gzip_nrrd(&broken, 160);
    // What `convert` says about it (the report must carry the same message).
    let conv = run(&["convert", s(&broken), "-o", s(&t.path().join("alone.vbk"))]);
    assert_eq!(conv.status.code(), Some(1), "{}", text(&conv));
    let conv_err = String::from_utf8_lossy(&conv.stderr).trim().to_string();

    // --jobs 1: deterministic. The broken item runs, fails, and nothing else starts.
    let out = t.path().join("out1");
    let o = run(&[
        "batch",
        s(&root),
        "-o",
        s(&out),
        "--jobs",
        "1",
        "--fail-fast",
        "--no-fsync",
    ]);
    assert_eq!(o.status.code(), Some(1), "{}", text(&o));
    let lines = report_lines(&out.join("batch-report.jsonl"));
    assert_eq!(lines.len(), 6, "{lines:?}");
    // The first line written is the failure; every other item is `not-started`, after it.
    assert_eq!(lines[0]["input"].as_str().unwrap(), s(&broken));
    assert_eq!(lines[0]["status"], "failed");
    let err = lines[0]["error"].as_str().unwrap();
    assert!(
        conv_err.contains(err),
        "report error {err:?} is not what convert printed: {conv_err:?}"
    );
    for l in &lines[1..] {
        assert_eq!(l["status"], "not-started", "{l}");
        assert_eq!(l["output_bytes"], 0);
        assert!(
            l["warnings"][0]
                .as_str()
                .unwrap()
                .contains(&format!("after {} failed", s(&broken))),
            "{l}"
        );
    }
    assert!(vbk_outputs(&out).is_empty(), "{:?}", files_under(&out));
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(stdout.contains("not-started") && stdout.contains("5 items not started"));
    // batch-report counts them and is not OK; the plan has no missing item.
    let r = run(&["batch-report", s(&out), "--json"]);
    assert_eq!(r.status.code(), Some(1), "{}", text(&r));
    let m: Value = serde_json::from_slice(&r.stdout).unwrap();
    assert_eq!(m["counts"]["not-started"], 5, "{m}");
    assert_eq!(m["counts"]["failed"], 1, "{m}");
    assert!(m["missing"].as_array().unwrap().is_empty(), "{m}");

    // Without --fail-fast the same tree converts everything else.
    let all = t.path().join("all");
    let o = run(&[
        "batch",
        s(&root),
        "-o",
        s(&all),
        "--jobs",
        "1",
        "--no-fsync",
    ]);
    assert_eq!(o.status.code(), Some(1), "{}", text(&o));
    let st = statuses(&report_lines(&all.join("batch-report.jsonl")));
    assert_eq!(st.values().filter(|v| *v == "done").count(), 5, "{st:?}");
    assert_eq!(st[s(&broken)], "failed");

    // A rerun without --fail-fast does the not-started items; the failure stays failed.
    let o = run(&[
        "batch",
        s(&root),
        "-o",
        s(&out),
        "--jobs",
        "1",
        "--no-fsync",
    ]);
    assert_eq!(o.status.code(), Some(1), "{}", text(&o));
    let r = run(&["batch-report", s(&out), "--json"]);
    let m: Value = serde_json::from_slice(&r.stdout).unwrap();
    assert_eq!(m["counts"]["done"], 5, "{m}");
    assert_eq!(m["counts"]["failed"], 1, "{m}");
    assert!(m["counts"].get("not-started").is_none(), "{m}");

    // --jobs 2: the failure stops the queue; items already running may finish, but every
    // item is accounted for and none starts after the failure was recorded.
    let out2 = t.path().join("out2");
    let o = run(&[
        "batch",
        s(&root),
        "-o",
        s(&out2),
        "--jobs",
        "2",
        "--fail-fast",
        "--no-fsync",
    ]);
    assert_eq!(o.status.code(), Some(1), "{}", text(&o));
    let lines = report_lines(&out2.join("batch-report.jsonl"));
    assert_eq!(lines.len(), 6, "{lines:?}");
    let failed: Vec<&Value> = lines.iter().filter(|l| l["status"] == "failed").collect();
    assert_eq!(failed.len(), 1);
    let t_fail = failed[0]["finished"].as_f64().unwrap();
    let mut not_started = 0;
    for l in &lines {
        match l["status"].as_str().unwrap() {
            "failed" => {}
            "done" => {
                let start = l["finished"].as_f64().unwrap() - l["seconds"].as_f64().unwrap();
                assert!(
                    start <= t_fail + 0.05,
                    "{l} started after the failure at {t_fail}"
                );
            }
            "not-started" => not_started += 1,
            other => panic!("unexpected status {other}: {l}"),
        }
    }
    // At most one other item was in flight beside the broken one.
    assert!(not_started >= 4, "{lines:?}");
}

/// Zarr stores in a tree: a folder named `….zarr`, an OME-Zarr store in a folder of another
/// name, a sharded v3 array. Each is one item and nothing inside one is listed; each output
/// holds the voxels zarr-python wrote (the fixture's expected/NAME.raw).
#[test]
fn zarr_stores_are_one_item_each_with_the_voxels_zarr_python_wrote() {
    let t = tempfile::tempdir().unwrap();
    let codecs = Path::new(FIX).join("fixtures/zarr/codecs");
    let root = t.path().join("tree");
    let stores = [
        ("v3_sharded.zarr", "a/v3_sharded.zarr", "a/v3_sharded.vbk"),
        ("blosc_v04.ome.zarr", "b/scan", "b/scan.vbk"),
        ("v2_gzip.zarr", "v2_gzip.zarr", "v2_gzip.vbk"),
    ];
    for (name, at, _) in stores {
        common::copy_tree(&codecs.join(name), &root.join(at));
    }
    let out = t.path().join("out");
    let o = run(&["batch", s(&root), "-o", s(&out), "-q"]);
    assert!(o.status.success(), "{}", text(&o));
    let lines = report_lines(&out.join("batch-report.jsonl"));
    let got: BTreeMap<String, String> = lines
        .iter()
        .map(|l| {
            (
                l["output"].as_str().unwrap_or_default().to_string(),
                l["status"].as_str().unwrap().to_string(),
            )
        })
        .collect();
    let want: BTreeMap<String, String> = stores
        .iter()
        .map(|(_, _, o)| (o.to_string(), "done".to_string()))
        .collect();
    assert_eq!(got, want, "{lines:?}");
    for (name, at, output) in stores {
        let l = lines.iter().find(|l| l["output"] == output).unwrap();
        assert_eq!(l["input"].as_str().unwrap(), s(&root.join(at)));
        let raw = t.path().join("level0.raw");
        let e = run(&[
            "extract",
            s(&out.join(output)),
            "--level",
            "0",
            "-o",
            s(&raw),
            "--force",
        ]);
        assert!(e.status.success(), "{}", text(&e));
        let expected = std::fs::read(codecs.join("expected").join(format!("{name}.raw"))).unwrap();
        assert!(
            std::fs::read(&raw).unwrap() == expected,
            "{output}: voxels differ from {name}"
        );
    }
    // the dry run lists the same three, as zarr
    let d = run(&[
        "batch",
        s(&root),
        "-o",
        s(&t.path().join("dry")),
        "--dry-run",
        "--json",
    ]);
    assert!(d.status.success(), "{}", text(&d));
    let listed: Vec<Value> = String::from_utf8_lossy(&d.stdout)
        .lines()
        .map(|l| serde_json::from_str::<Value>(l).unwrap())
        .collect();
    assert_eq!(listed.len(), 3, "{listed:?}");
    assert!(listed.iter().all(|v| v["format"] == "zarr"), "{listed:?}");
    // ROOT itself a store: one item, its output straight in OUT_DIR
    let one = t.path().join("one");
    let o = run(&["batch", s(&root.join("v2_gzip.zarr")), "-o", s(&one), "-q"]);
    assert!(o.status.success(), "{}", text(&o));
    assert_eq!(
        files_under(&one),
        ["batch-plan.jsonl", "batch-report.jsonl", "v2_gzip.vbk"]
            .iter()
            .map(|n| n.to_string())
            .collect::<BTreeSet<_>>()
    );
}
