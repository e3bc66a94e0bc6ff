//! `render --progressive DIR`: subframes from coarse to final, each the same bytes for 1 and 2
//! threads and across runs, the last one the plain render's bytes, the error of each logged;
//! a non-empty folder is refused without --force.
use crate::common;
use common::{ok, s, sphere, volbrick};

#[test]
fn progressive_subframes_are_deterministic_and_end_on_the_plain_render() {
    let dir = tempfile::tempdir().unwrap();
    let vbk = sphere(dir.path(), 16);
    let plain = dir.path().join("plain.png");
    let base = [
        "--size",
        "96x80",
        "--azimuth",
        "30",
        "--elevation",
        "20",
        "--sampling-rate",
        "2",
    ];
    let mut a = vec!["render", s(&vbk), "-o", s(&plain)];
    a.extend_from_slice(&base);
    ok(&a);
    let run = |name: &str, threads: &str| {
        let out = dir.path().join(format!("{name}.png"));
        let seq = dir.path().join(name);
        let mut a = vec![
            "render",
            s(&vbk),
            "-o",
            s(&out),
            "--progressive",
            s(&seq),
            "--json",
            "--threads",
            threads,
        ];
        a.extend_from_slice(&base);
        let j: serde_json::Value = serde_json::from_str(&ok(&a)).unwrap();
        (out, seq, j["subframes"].as_array().unwrap().clone())
    };
    let (out1, seq1, log1) = run("one", "1");
    let (out2, seq2, log2) = run("two", "2");
    let (_, seq3, _) = run("again", "2");
    assert_eq!(log1.len(), 4);
    let read = |p: std::path::PathBuf| std::fs::read(p).unwrap();
    for i in 0..4 {
        let f = format!("subframe_{i}.png");
        let b1 = read(seq1.join(&f));
        assert_eq!(b1, read(seq2.join(&f)), "{f}: 1 and 2 threads");
        assert_eq!(b1, read(seq3.join(&f)), "{f}: across runs");
        assert_eq!(log1[i]["rmse_vs_final"], log2[i]["rmse_vs_final"]);
    }
    // the final subframe and -o are the plain render, to the byte
    assert_eq!(read(seq1.join("subframe_3.png")), read(plain.clone()));
    assert_eq!(read(out1), read(plain.clone()));
    assert_eq!(read(out2), read(plain));
    // coarse to fine: sizes 12x10, 24x20, 48x40, 96x80; rates 0.25 … 2; errors fall to 0
    let sizes: Vec<_> = log1.iter().map(|r| r["size"].clone()).collect();
    assert_eq!(
        sizes,
        vec![[12, 10], [24, 20], [48, 40], [96, 80]]
            .into_iter()
            .map(|s| serde_json::json!(s))
            .collect::<Vec<_>>()
    );
    let rates: Vec<f64> = log1
        .iter()
        .map(|r| r["sampling_rate"].as_f64().unwrap())
        .collect();
    assert_eq!(rates, vec![0.25, 0.5, 1.0, 2.0]);
    let e: Vec<f64> = log1
        .iter()
        .map(|r| r["rmse_vs_final"].as_f64().unwrap())
        .collect();
    assert_eq!(e[3], 0.0);
    assert!(e[0] > e[2] && e[2] > 0.0, "errors {e:?}");
    // levels get coarser (auto LoD: the smaller image's footprint)
    let lv: Vec<u64> = log1.iter().map(|r| r["level"].as_u64().unwrap()).collect();
    assert!(
        lv[0] >= lv[3] && lv.windows(2).all(|w| w[0] >= w[1]),
        "levels {lv:?}"
    );
}

#[test]
fn progressive_refuses_a_non_empty_folder_without_force() {
    let dir = tempfile::tempdir().unwrap();
    let vbk = sphere(dir.path(), 16);
    let seq = dir.path().join("seq");
    std::fs::create_dir(&seq).unwrap();
    std::fs::write(seq.join("other.txt"), b"x").unwrap();
    let out = dir.path().join("f.png");
    let args = |force: bool| {
        let mut a = vec![
            "render".to_string(),
            s(&vbk).to_string(),
            "-o".into(),
            s(&out).to_string(),
            "--progressive".into(),
            s(&seq).to_string(),
            "--size".into(),
            "32x32".into(),
            "--subframes".into(),
            "2".into(),
        ];
        if force {
            a.push("--force".into());
        }
        a
    };
    let a: Vec<String> = args(false);
    let o = volbrick(&a.iter().map(String::as_str).collect::<Vec<_>>());
    assert_eq!(o.status.code(), Some(1));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("not empty") && err.contains("--force"),
        "{err}"
    );
    assert!(!out.exists() && !seq.join("subframe_0.png").exists());
    // --force replaces a progressive folder as a whole, so it refuses one that holds other
    // files (they would be lost) and changes nothing
    let a: Vec<String> = args(true);
    let o = volbrick(&a.iter().map(String::as_str).collect::<Vec<_>>());
    assert_eq!(o.status.code(), Some(1));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("holds other.txt"), "{err}");
    assert_eq!(std::fs::read(seq.join("other.txt")).unwrap(), b"x");
    assert!(!out.exists());
    // over a previous progressive folder it replaces every subframe
    std::fs::remove_file(seq.join("other.txt")).unwrap();
    std::fs::write(seq.join("subframe_7.png"), b"stale").unwrap();
    let text = ok(&a.iter().map(String::as_str).collect::<Vec<_>>());
    assert!(!seq.join("subframe_7.png").exists());
    assert_eq!(
        text.lines().filter(|l| l.starts_with("subframe ")).count(),
        2,
        "{text}"
    );
    assert!(seq.join("subframe_0.png").exists() && seq.join("subframe_1.png").exists());
    // a subframe count outside 1..=8 is a usage error
    let o = volbrick(&[
        "render",
        s(&vbk),
        "-o",
        s(&out),
        "--progressive",
        s(&seq),
        "--subframes",
        "9",
    ]);
    assert_eq!(o.status.code(), Some(2));
}
