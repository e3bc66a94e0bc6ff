//! DICOM archives through the real binary (fixtures/dicom/dcm_qa_ct, cut down from dcm_qa_ct):
//! `extract -o X.nii.gz` of a converted series against dcm2niix's NIfTI of the same files; the
//! dose screens as `skipped-not-volume` in `batch` (success) and `convert` (exit 1); `--keep-2d`;
//! `--resample-spacing` in `batch` with its warning and provenance.
use crate::common;
use common::*;
use std::path::{Path, PathBuf};
use volbrick_source::{Header, VolumeSource};

fn qa() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/dicom/dcm_qa_ct")
}

fn read(path: &Path) -> (Header, Vec<f64>) {
    let mut r = volbrick_nifti::open(path, &Default::default()).unwrap();
    let h = r.header().clone();
    let mut b = vec![0u8; h.total_bytes() as usize];
    r.read_slab(0..h.dims[2], &mut b).unwrap();
    let vs = h.voxel_type.size();
    let v = b
        .chunks_exact(vs)
        .map(|c| h.voxel_type.read_f64_le(c))
        .collect();
    (h, v)
}

/// LPS position of voxel `i` of `h`.
fn world(h: &Header, i: [f64; 3]) -> [f64; 3] {
    std::array::from_fn(|r| {
        h.origin[r]
            + (0..3)
                .map(|j| h.direction[r * 3 + j] * h.spacing[j] * i[j])
                .sum::<f64>()
    })
}

/// The (fractional) voxel of `h` at LPS position `p` (the direction is orthonormal).
fn index(h: &Header, p: [f64; 3]) -> [f64; 3] {
    std::array::from_fn(|j| {
        (0..3)
            .map(|r| h.direction[r * 3 + j] * (p[r] - h.origin[r]))
            .sum::<f64>()
            / h.spacing[j]
    })
}

/// Philips series 201 (28 untilted slices): our NIfTI against dcm2niix v1.0.20220720's. Every
/// voxel of ours lies on a voxel of dcm2niix's (its rows are flipped: nibabel reports the y axis
/// reversed) within 1e-3 mm, and has its value.
#[test]
fn extract_nifti_matches_dcm2niix() {
    let dir = tempfile::tempdir().unwrap();
    let vbk = dir.path().join("p.vbk");
    ok(&["convert", s(&qa().join("philips_201")), "-o", s(&vbk), "-q"]);
    for name in ["p.nii.gz", "p.nii"] {
        let nii = dir.path().join(name);
        let o = volbrick(&["extract", s(&vbk), "-o", s(&nii)]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let (ours, v) = read(&nii);
        let (theirs, t) = read(&qa().join("ref/philips_201.nii.gz"));
        assert_eq!(ours.dims, theirs.dims);
        let [nx, ny, _] = theirs.dims.map(|d| d as usize);
        let mut worst: f64 = 0.0;
        let mut flipped_y = true;
        for z in 0..ours.dims[2] as usize {
            for y in 0..ny {
                for x in 0..nx {
                    let p = world(&ours, [x as f64, y as f64, z as f64]);
                    let i = index(&theirs, p);
                    let k = i.map(|c| c.round());
                    let q = world(&theirs, k);
                    let d = (0..3).map(|a| (p[a] - q[a]).powi(2)).sum::<f64>().sqrt();
                    worst = worst.max(d);
                    let [a, b, c] = k.map(|c| c as usize);
                    flipped_y &= b == ny - 1 - y;
                    assert_eq!(
                        v[(z * ny + y) * nx + x],
                        t[(c * ny + b) * nx + a],
                        "voxel ({x},{y},{z}) of {name}"
                    );
                }
            }
        }
        assert!(
            worst <= 1e-3,
            "{name}: world positions differ by {worst} mm"
        );
        assert!(flipped_y, "dcm2niix stores the rows flipped");
    }
}

/// The summary has a line of its own for `status` with `n` items.
fn count_line(summary: &str, status: &str, n: &str) -> bool {
    summary.lines().any(|l| {
        let t: Vec<&str> = l.split_whitespace().collect();
        t.len() >= 2 && t[0] == status && t[1] == n
    })
}

#[test]
fn batch_reports_dose_screens_as_not_volume_and_succeeds() {
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path().join("in");
    std::fs::create_dir_all(&root).unwrap();
    for sub in ["dose_screens", "objects", "ge_tilt_eq"] {
        let to = root.join(sub);
        std::fs::create_dir_all(&to).unwrap();
        for f in std::fs::read_dir(qa().join(sub)).unwrap() {
            let f = f.unwrap().path();
            std::fs::copy(&f, to.join(f.file_name().unwrap())).unwrap();
        }
    }
    let out = dir.path().join("out");
    let o = volbrick(&[
        "batch",
        s(&root),
        "-o",
        s(&out),
        "--resample-tilt",
        "--resample-spacing",
        "--codec",
        "none",
    ]);
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(count_line(&stdout, "skipped-not-volume", "3"), "{stdout}");
    let report = std::fs::read_to_string(out.join("batch-report.jsonl")).unwrap();
    let lines: Vec<serde_json::Value> = report
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    let nv: Vec<&serde_json::Value> = lines
        .iter()
        .filter(|l| l["status"] == "skipped-not-volume")
        .collect();
    assert_eq!(nv.len(), 3);
    for l in &nv {
        let w = l["warnings"][0].as_str().unwrap();
        assert!(w.contains("not a volume:"), "{w}");
        assert!(l["key"].as_str().unwrap().starts_with("dicom:"));
    }
    let ge: Vec<&serde_json::Value> = lines.iter().filter(|l| l["status"] == "done").collect();
    assert_eq!(ge.len(), 1);
    let w = ge[0]["warnings"].to_string();
    assert!(w.contains("largest gap bridged is 6.99"), "{w}");
    let ins = ok(&[
        "inspect",
        "--json",
        s(&out.join(ge[0]["output"].as_str().unwrap())),
    ]);
    assert!(ins.contains("uneven slice steps"), "provenance");
    // batch-report counts them as success
    let o = volbrick(&["batch-report", s(&out)]);
    assert!(o.status.success());
    // convert of the dose screen series: the same reason, exit 1
    let o = volbrick(&[
        "convert",
        s(&root.join("dose_screens")),
        "-o",
        s(&dir.path().join("d.vbk")),
    ]);
    assert_eq!(o.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&o.stderr)
        .contains("not a volume: 2 images without ImageOrientationPatient"));
    // --keep-2d in batch: one item per image, converted with a warning
    let out2 = dir.path().join("out2");
    let o = volbrick(&[
        "batch",
        s(&root.join("dose_screens")),
        "-o",
        s(&out2),
        "--keep-2d",
    ]);
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{stdout}");
    assert!(count_line(&stdout, "done", "2"), "{stdout}");
    let report = std::fs::read_to_string(out2.join("batch-report.jsonl")).unwrap();
    assert_eq!(report.matches("--keep-2d: ").count(), 2, "{report}");
}

/// A manifest item that is no volume is `skipped-not-volume` (success), not `failed`.
#[test]
fn manifest_item_that_is_no_volume_is_skipped() {
    let dir = tempfile::tempdir().unwrap();
    let m = dir.path().join("work.csv");
    std::fs::write(
        &m,
        format!(
            "input,output\n{},d.vbk\n",
            qa().join("dose_screens").display()
        ),
    )
    .unwrap();
    let out = dir.path().join("out");
    let o = volbrick(&["batch", "--manifest", s(&m), "-o", s(&out)]);
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{stdout}");
    assert!(count_line(&stdout, "skipped-not-volume", "1"), "{stdout}");
    assert!(!out.join("d.vbk").exists());
}
