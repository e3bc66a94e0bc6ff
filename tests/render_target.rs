//! `render --max-error E` and `--budget N` on several scenes: the measured RMSE against the
//! converged image (level 0, 16 samples per voxel, compared by `volbrick compare`) is at most E
//! in most cases and never above 2E; a larger budget never predicts more error.
use crate::common;
use common::{ok, s, volbrick};
use std::path::{Path, PathBuf};

fn raw_volume(dir: &Path, name: &str, n: usize, f: impl Fn(f64, f64, f64) -> f64) -> PathBuf {
    let c = (n as f64 - 1.0) / 2.0;
    let mut v = Vec::with_capacity(n * n * n);
    for z in 0..n {
        for y in 0..n {
            for x in 0..n {
                let p = |i: usize| (i as f64 - c) / n as f64;
                v.push(f(p(x), p(y), p(z)).clamp(0.0, 255.0).round() as u8);
            }
        }
    }
    let raw = dir.join(format!("{name}.raw"));
    std::fs::write(&raw, &v).unwrap();
    let out = dir.join(format!("{name}.vbk"));
    let d = format!("{n},{n},{n}");
    ok(&[
        "convert",
        s(&raw),
        "-o",
        s(&out),
        "--dims",
        &d,
        "--type",
        "u8",
        "--brick-size",
        "16",
        "--quiet",
        "--no-fsync",
    ]);
    out
}

fn rmse(reference: &Path, test: &Path) -> f64 {
    let o = volbrick(&[
        "compare",
        s(reference),
        s(test),
        "--json",
        "--threshold",
        "1",
    ]);
    let j: serde_json::Value = serde_json::from_slice(&o.stdout)
        .unwrap_or_else(|_| panic!("compare: {}", String::from_utf8_lossy(&o.stderr)));
    j["metrics"]["rmse"]["value"].as_f64().unwrap()
}

/// Renders with `extra` and returns (image, the `target` stats line).
fn render(vbk: &Path, out: &Path, args: &[&str]) -> String {
    let mut a = vec!["render", s(vbk), "-o", s(out), "--force", "--stats"];
    a.extend_from_slice(args);
    let o = volbrick(&a);
    let err = String::from_utf8_lossy(&o.stderr).into_owned();
    assert!(o.status.success(), "{args:?}: {err}");
    err.lines()
        .find(|l| l.starts_with("target "))
        .unwrap_or("")
        .to_string()
}

fn field(line: &str, key: &str) -> f64 {
    line.split_whitespace()
        .find_map(|w| w.strip_prefix(&format!("{key}=")))
        .unwrap_or_else(|| panic!("{key} in {line}"))
        .parse()
        .unwrap()
}

#[test]
fn max_error_is_met_in_most_cases_and_never_doubled() {
    let d = tempfile::tempdir().unwrap();
    let sample = d.path().join("sample.vbk");
    let scan = Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/sample/ct_phantom.nrrd");
    ok(&[
        "convert",
        s(&scan),
        "-o",
        s(&sample),
        "--quiet",
        "--no-fsync",
    ]);
    let scenes: Vec<(&str, PathBuf, Vec<&str>)> = vec![
        ("ct-dvr", sample.clone(), vec!["--mode", "dvr"]),
        ("ct-mip", sample, vec!["--mode", "mip"]),
        (
            "sphere-dvr",
            raw_volume(d.path(), "sphere", 40, |x, y, z| {
                let r = (x * x + y * y + z * z).sqrt();
                20.0 + 180.0 * ((0.35 - r) * 20.0 + 0.5).clamp(0.0, 1.0)
            }),
            vec!["--mode", "dvr", "--shading", "on"],
        ),
        (
            "waves-dvr",
            raw_volume(d.path(), "waves", 48, |x, y, z| {
                128.0 + 120.0 * (x * 19.0).sin() * (y * 13.0).cos() * (z * 7.0).sin()
            }),
            vec!["--mode", "dvr"],
        ),
    ];
    let (mut hits, mut total) = (0, 0);
    let mut report = Vec::new();
    for (name, vbk, mode) in &scenes {
        let mut base = mode.clone();
        base.extend(["--size", "64x64"]);
        let reference = d.path().join(format!("{name}-ref.exr"));
        let mut a = base.clone();
        a.extend(["--lod", "0", "--sampling-rate", "16"]);
        render(vbk, &reference, &a);
        let default = d.path().join(format!("{name}-default.exr"));
        render(vbk, &default, &base);
        let e_default = rmse(&reference, &default);
        for factor in [1.0, 0.5, 0.25] {
            let e = e_default * factor;
            let out = d.path().join(format!("{name}-{factor}.exr"));
            let es = format!("{e}");
            let mut a = base.clone();
            a.extend(["--max-error", &es]);
            let line = render(vbk, &out, &a);
            if field(&line, "met") == 0.0 {
                continue; // stated on stderr; not a prediction to check
            }
            let measured = rmse(&reference, &out);
            total += 1;
            if measured <= e {
                hits += 1;
            }
            report.push(format!(
                "{name} E={e:.3e}: measured {measured:.3e} ({line})"
            ));
            assert!(
                measured <= 2.0 * e,
                "{name}: E {e}, measured {measured} > 2E\n{line}"
            );
        }
    }
    eprintln!("max-error hit rate: {hits}/{total}\n{}", report.join("\n"));
    assert!(total >= 8, "only {total} reachable targets");
    assert!(
        hits * 10 >= total * 7,
        "hit rate {hits}/{total} below 70 %:\n{}",
        report.join("\n")
    );
}

#[test]
fn budget_picks_less_error_for_more_work_and_refuses_too_little() {
    let d = tempfile::tempdir().unwrap();
    let vbk = raw_volume(d.path(), "waves", 32, |x, y, z| {
        128.0 + 120.0 * (x * 19.0).sin() * (y * 13.0).cos() * (z * 7.0).sin()
    });
    let mut last = f64::INFINITY;
    for budget in ["1e6", "4e6", "1.6e7", "6.4e7"] {
        let out = d.path().join(format!("b{budget}.exr"));
        let line = render(&vbk, &out, &["--size", "48x48", "--budget", budget]);
        let (work, predicted) = (field(&line, "work"), field(&line, "predicted_rmse"));
        assert!(work <= budget.parse::<f64>().unwrap(), "{line}");
        assert!(
            predicted <= last,
            "budget {budget}: predicted {predicted} > {last}"
        );
        last = predicted;
    }
    // below the cheapest setting: refused, naming the budget
    let o = volbrick(&[
        "render",
        s(&vbk),
        "-o",
        s(&d.path().join("x.png")),
        "--budget",
        "10",
        "--size",
        "48x48",
    ]);
    assert_eq!(o.status.code(), Some(1));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("budget"), "{err}");
    // a target and a fixed rate contradict each other
    let o = volbrick(&[
        "render",
        s(&vbk),
        "-o",
        s(&d.path().join("y.png")),
        "--max-error",
        "0.01",
        "--sampling-rate",
        "2",
    ]);
    // two flags that contradict each other: a usage error naming the flag
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("--max-error") && err.contains("sampling_rate"),
        "{err}"
    );
}
