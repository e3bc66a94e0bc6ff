//! The suite's reports: a text summary (stdout), JUnit XML, Markdown and a self-contained HTML
//! page. All list failures first (the order of [`SuiteResult::cases`]).
pub mod html;
pub mod junit;
pub mod markdown;

use super::{CaseResult, GoldenOutcome, SuiteResult};
use std::io::Write;
use std::path::Path;

/// An image file (PNG or EXR) as a PNG thumbnail: RGB (or grey) as displayed — PNG code values
/// as stored, EXR linear values clamped and sRGB-encoded — alpha dropped, at most
/// `max_side` pixels on its long side. `None` when it cannot be read.
pub fn thumbnail(path: &Path, max_side: usize) -> Option<Vec<u8>> {
    use image::ImageEncoder;
    let r = crate::compare::raster::load(path).ok()?;
    let planes: [&[f32]; 3] = match (r.channel("R"), r.channel("G"), r.channel("B")) {
        (Some(a), Some(b), Some(c)) => [&a.data, &b.data, &c.data],
        _ => {
            let y = &r.channel("Y")?.data;
            [y, y, y]
        }
    };
    let exr = r.kind == crate::compare::raster::FileKind::Exr;
    let long = r.width.max(r.height);
    let (tw, th) = if long > max_side {
        (
            (r.width * max_side / long).max(1),
            (r.height * max_side / long).max(1),
        )
    } else {
        (r.width, r.height)
    };
    let mut rgb = Vec::with_capacity(tw * th * 3);
    for y in 0..th {
        let sy = y * r.height / th;
        for x in 0..tw {
            let sx = x * r.width / tw;
            for p in planes {
                let v = p[sy * r.width + sx];
                let v = if v.is_nan() { 0.0 } else { v.clamp(0.0, 1.0) };
                let v = if exr {
                    crate::render::srgb::encode(v)
                } else {
                    v
                };
                rgb.push((v * 255.0).round() as u8);
            }
        }
    }
    let mut out = Vec::new();
    image::codecs::png::PngEncoder::new(&mut out)
        .write_image(&rgb, tw as u32, th as u32, image::ExtendedColorType::Rgb8)
        .ok()?;
    Some(out)
}

/// Writes `bytes` to `path` through a temporary file beside it and a rename.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), super::RegressError> {
    let err = |e: std::io::Error| super::RegressError::Io {
        path: path.to_path_buf(),
        msg: e.to_string(),
    };
    if let Some(d) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(d).map_err(err)?;
    }
    let tmp = crate::tempfiles::beside(path, "tmp");
    let r = (|| {
        let mut f = std::fs::File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
        std::fs::rename(&tmp, path)
    })();
    if r.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    r.map_err(err)
}

/// The metrics of the golden that decided the case (the matched one, else the first compared).
pub fn deciding_metrics(c: &CaseResult) -> &[crate::compare::MetricResult] {
    let matched = c.matched.as_ref().map(|m| &m.0);
    let pick = c
        .goldens
        .iter()
        .find(|g| Some(&g.path) == matched)
        .or_else(|| {
            c.goldens
                .iter()
                .find(|g| matches!(g.outcome, GoldenOutcome::Failed(_)))
        });
    match pick.map(|g| &g.outcome) {
        Some(GoldenOutcome::Matched(_, m)) | Some(GoldenOutcome::Failed(m)) => m,
        _ => &[],
    }
}

/// One line per case (failures first), then the unused goldens and the totals.
pub fn text(r: &SuiteResult) -> String {
    let mut s = String::new();
    for c in &r.cases {
        let tag = if c.status.is_failure() {
            c.status.name().to_uppercase()
        } else {
            c.status.name().to_string()
        };
        s.push_str(&format!("{tag:<16} {:<24} {}", c.name, c.message));
        if let Some(d) = &c.diff_image {
            if c.status.is_failure() {
                s.push_str(&format!(" [diff {}]", d.display()));
            }
        }
        s.push('\n');
    }
    for (case, g) in &r.unused_goldens {
        s.push_str(&format!(
            "unused golden     {case:<24} {} (no match this run)\n",
            g.display()
        ));
    }
    let failed = r.cases.iter().filter(|c| c.status.is_failure()).count();
    s.push_str(&format!(
        "{}: {} cases, {} passed, {failed} failed, {} blessed, {} expected failures in {:.2} s ({} jobs × {} threads)\n",
        r.name,
        r.cases.len(),
        r.count(super::Status::Pass),
        r.count(super::Status::Blessed),
        r.count(super::Status::ExpectedFail),
        r.seconds,
        r.jobs,
        r.threads_per_case
    ));
    s
}
