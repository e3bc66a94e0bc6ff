//! Slice order and geometry from ImagePositionPatient / ImageOrientationPatient.
use crate::file::FileHeader;
use crate::pixels;
use volbrick_source::{SourceError, IDENTITY_DIRECTION};

type V3 = [f64; 3];

fn dot(a: V3, b: V3) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}
fn cross(a: V3, b: V3) -> V3 {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}
fn norm(a: V3) -> f64 {
    dot(a, a).sqrt()
}
fn sub(a: V3, b: V3) -> V3 {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}
fn scale(a: V3, s: f64) -> V3 {
    [a[0] * s, a[1] * s, a[2] * s]
}

/// Row cosine, column cosine and slice normal (unit vectors) of an orientation.
fn axes(h: &FileHeader, o: [f64; 6]) -> Result<(V3, V3, V3), SourceError> {
    let r = [o[0], o[1], o[2]];
    let c = [o[3], o[4], o[5]];
    let (nr, nc) = (norm(r), norm(c));
    if !(0.5..=1.5).contains(&nr)
        || !(0.5..=1.5).contains(&nc)
        || (dot(r, c) / (nr * nc)).abs() > 1e-3
    {
        return Err(SourceError::field(
            &h.path,
            "ImageOrientationPatient",
            format!("{o:?}: the row and column cosines must be orthogonal unit vectors"),
        ));
    }
    let r = scale(r, 1.0 / nr);
    let c = scale(c, 1.0 / nc);
    let n = cross(r, c);
    let n = scale(n, 1.0 / norm(n));
    Ok((r, c, n))
}

/// The unit slice normal of an orientation, `None` where [`axes`] refuses it.
pub fn normal(o: [f64; 6]) -> Option<V3> {
    let r = [o[0], o[1], o[2]];
    let c = [o[3], o[4], o[5]];
    let (nr, nc) = (norm(r), norm(c));
    if !(0.5..=1.5).contains(&nr)
        || !(0.5..=1.5).contains(&nc)
        || (dot(r, c) / (nr * nc)).abs() > 1e-3
    {
        return None;
    }
    let n = cross(scale(r, 1.0 / nr), scale(c, 1.0 / nc));
    Some(scale(n, 1.0 / norm(n)))
}

/// Projection of a position on a normal (the slice order key).
pub fn along(p: V3, n: V3) -> f64 {
    dot(p, n)
}

/// Sorts the files of one group for listing: by position along the normal where every file has
/// a position and an orientation, else by path.
pub fn sort_files(files: &mut [FileHeader]) {
    let n = files[0]
        .orientation
        .and_then(|o| axes(&files[0], o).ok())
        .map(|(_, _, n)| n);
    match n {
        Some(n) if files.iter().all(|f| f.position.is_some()) => {
            files.sort_by(|a, b| {
                let da = dot(a.position.unwrap_or_default(), n);
                let db = dot(b.position.unwrap_or_default(), n);
                da.total_cmp(&db).then_with(|| a.path.cmp(&b.path))
            });
        }
        _ => files.sort_by(|a, b| a.path.cmp(&b.path)),
    }
}

/// The checked slice order and geometry of a series.
pub struct Geometry {
    /// Files in slice order, duplicates removed.
    pub files: Vec<FileHeader>,
    /// x, y, z spacing.
    pub spacing: V3,
    /// Centre of the first voxel.
    pub origin: V3,
    /// Row-major direction, columns = axes.
    pub direction: [f64; 9],
}

fn fmt3(p: V3) -> String {
    format!("({:.4}, {:.4}, {:.4})", p[0], p[1], p[2])
}

/// Sorts, drops exact duplicates, and checks positions (uniform step, no gaps, no tilt).
pub fn layout(mut files: Vec<FileHeader>) -> Result<Geometry, SourceError> {
    let first = files[0].clone();
    let ps = first.pixel_spacing.unwrap_or([1.0, 1.0]);
    // In-plane spacing: PixelSpacing is (row spacing, column spacing) = (y, x).
    let (sx, sy) = (ps[1], ps[0]);
    if files.len() == 1 {
        let (origin, direction) = match first.orientation {
            Some(o) => {
                let (r, c, n) = axes(&first, o)?;
                (first.position.unwrap_or([0.0; 3]), direction(r, c, n))
            }
            None => (first.position.unwrap_or([0.0; 3]), IDENTITY_DIRECTION),
        };
        let sz = first.spacing_between_slices.unwrap_or(1.0);
        return Ok(Geometry {
            files,
            spacing: [sx, sy, sz],
            origin,
            direction,
        });
    }
    if files.iter().all(|f| f.position.is_none()) && files.iter().all(|f| f.path == first.path) {
        // Frames of one multi-frame file without positions: file order, nominal spacing.
        let direction = match first.orientation {
            Some(o) => {
                let (r, c, n) = axes(&first, o)?;
                direction(r, c, n)
            }
            None => IDENTITY_DIRECTION,
        };
        return Ok(Geometry {
            spacing: [sx, sy, first.spacing_between_slices.unwrap_or(1.0)],
            origin: [0.0; 3],
            direction,
            files,
        });
    }
    let o = first.orientation.ok_or_else(|| {
        SourceError::field(
            &first.path,
            "ImageOrientationPatient",
            "missing; a series of several slices needs it to order them",
        )
    })?;
    let (r, c, n) = axes(&first, o)?;
    for f in &files {
        if f.position.is_none() {
            return Err(SourceError::field(
                &f.path,
                "ImagePositionPatient",
                "missing; slices are ordered by their positions",
            ));
        }
        if f.pixel_spacing != first.pixel_spacing {
            return Err(SourceError::field(
                &f.path,
                "PixelSpacing",
                format!(
                    "{:?} differs from {:?} in {}",
                    f.pixel_spacing,
                    first.pixel_spacing,
                    first.path.display()
                ),
            ));
        }
    }
    let pos = |f: &FileHeader| f.position.unwrap_or_default();
    files.sort_by(|a, b| {
        dot(pos(a), n)
            .total_cmp(&dot(pos(b), n))
            .then_with(|| a.path.cmp(&b.path))
    });
    // Exact duplicates: same position and (same SOPInstanceUID or identical pixels).
    let mut kept: Vec<FileHeader> = Vec::with_capacity(files.len());
    for f in files {
        if let Some(last) = kept.last() {
            let gap = dot(sub(pos(&f), pos(last)), n).abs();
            if gap < 1e-4 && norm(sub(pos(&f), pos(last))) < 1e-4 {
                let same_uid = !f.sop_instance_uid.is_empty()
                    && f.sop_instance_uid == last.sop_instance_uid
                    && f.frame == last.frame;
                if same_uid || pixels::same_pixels(&f, last)? {
                    continue;
                }
                return Err(SourceError::malformed(
                    &f.path,
                    format!(
                        "two different slices at the same position {}: this file and {} (several echoes, phases or acquisitions in one series?)",
                        fmt3(pos(&f)),
                        last.path.display()
                    ),
                ));
            }
        }
        kept.push(f);
    }
    let files = kept;
    if files.len() == 1 {
        return Ok(Geometry {
            spacing: [sx, sy, first.spacing_between_slices.unwrap_or(1.0)],
            origin: pos(&files[0]),
            direction: direction(r, c, n),
            files,
        });
    }
    let p0 = pos(&files[0]);
    let d: Vec<f64> = files.iter().map(|f| dot(sub(pos(f), p0), n)).collect();
    // Gantry tilt / shear: every position must lie on the normal through the first.
    for (f, &di) in files.iter().zip(&d) {
        let off = sub(sub(pos(f), p0), scale(n, di));
        let tol = 1e-3 + 1e-4 * di.abs();
        if norm(off) > tol {
            return Err(SourceError::malformed(
                &f.path,
                format!(
                    "gantry tilt or sheared stack: position {} is {:.4} mm off the slice normal {} through the first slice's position {} ({}); such series cannot be stored on a grid without resampling",
                    fmt3(pos(f)),
                    norm(off),
                    fmt3(n),
                    fmt3(p0),
                    files[0].path.display()
                ),
            ));
        }
    }
    let steps: Vec<f64> = d.windows(2).map(|w| w[1] - w[0]).collect();
    let mut sorted = steps.clone();
    sorted.sort_by(f64::total_cmp);
    let median = sorted[sorted.len() / 2];
    let tol = |m: f64| (1e-3 * m).max(1e-4);
    for (k, &s) in steps.iter().enumerate() {
        if (s - median).abs() <= tol(median) {
            continue;
        }
        let (a, b) = (&files[k], &files[k + 1]);
        let ratio = s / median;
        let missing = ratio.round();
        if missing >= 2.0 && (s - missing * median).abs() <= tol(median) * missing {
            return Err(SourceError::malformed(
                &b.path,
                format!(
                    "missing slice: {} slice(s) missing between position {} ({}) and position {} ({}): the step there is {:.4} mm, elsewhere {:.4} mm",
                    missing as u64 - 1,
                    fmt3(pos(a)),
                    a.path.display(),
                    fmt3(pos(b)),
                    b.path.display(),
                    s,
                    median
                ),
            ));
        }
        return Err(SourceError::malformed(
            &b.path,
            format!(
                "non-uniform slice spacing: the step from position {} ({}) to position {} ({}) is {:.4} mm, elsewhere {:.4} mm",
                fmt3(pos(a)),
                a.path.display(),
                fmt3(pos(b)),
                b.path.display(),
                s,
                median
            ),
        ));
    }
    let sz = d[d.len() - 1] / (d.len() - 1) as f64;
    Ok(Geometry {
        spacing: [sx, sy, sz],
        origin: p0,
        direction: direction(r, c, n),
        files,
    })
}

fn direction(r: V3, c: V3, n: V3) -> [f64; 9] {
    [r[0], c[0], n[0], r[1], c[1], n[1], r[2], c[2], n[2]]
}
