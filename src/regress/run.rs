//! Running a suite: inputs converted once, cases rendered in parallel (cases × threads ≤ cores),
//! each new image checked against its goldens, then `--bless` from this run's images.
use super::suite::{Case, Expect, Suite};
use super::{
    CaseResult, GoldenOutcome, GoldenResult, MatchKind, RegressError, Status, SuiteResult,
};
use crate::compare::raster::{self, Mismatch, Raster};
use crate::compare::{compare_rasters, diff, Outcome};
use crate::render::film::Film;
use crate::render::job;
use crate::render_front::input::{with_source, Prepared};
use crate::render_front::RenderRequest;
use rayon::prelude::*;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Most renders per case (`--repeat`).
pub const MAX_REPEAT: u32 = 100;
/// Most parallel cases (`--jobs`).
pub const MAX_JOBS: usize = 1024;

/// How to run a suite.
#[derive(Debug, Clone)]
pub struct RunOptions {
    /// Where the new and diff images go: `OUT/CASE/new.EXT`, `OUT/CASE/diff.png`.
    pub out_dir: PathBuf,
    /// Cases run at once (0 = as many as cores); each gets `cores / jobs` render threads.
    pub jobs: usize,
    /// Only cases whose name matches: a glob (`*`, `?`) when it has one, else a substring.
    pub filter: Option<String>,
    /// Renders per case (1..=[`MAX_REPEAT`]); any difference between them fails the case.
    pub repeat: u32,
    /// Write this run's image as the golden of each case that failed or lacks one.
    pub bless: bool,
    /// Look for goldens under a folder named by [`platform_key`] first.
    pub platform_goldens: bool,
}

impl Default for RunOptions {
    fn default() -> Self {
        RunOptions {
            out_dir: PathBuf::from("regress-out"),
            jobs: 0,
            filter: None,
            repeat: 1,
            bless: false,
            platform_goldens: false,
        }
    }
}

/// The platform key of `--platform-goldens`: `OS-ARCH-FEATURES`, e.g. `linux-x86_64-avx2` or
/// `macos-aarch64-scalar` (FEATURES: `avx2` where the renderer's 8-wide path runs, else
/// `scalar`).
pub fn platform_key() -> String {
    #[cfg(target_arch = "x86_64")]
    let simd = if std::arch::is_x86_feature_detected!("avx2") {
        "avx2"
    } else {
        "scalar"
    };
    #[cfg(not(target_arch = "x86_64"))]
    let simd = "scalar";
    format!("{}-{}-{simd}", std::env::consts::OS, std::env::consts::ARCH)
}

/// Whether `name` matches `pattern`: a glob when the pattern has `*` or `?`, else a substring.
pub fn matches_filter(pattern: &str, name: &str) -> bool {
    if !pattern.contains(['*', '?']) {
        return name.contains(pattern);
    }
    fn glob(p: &[char], s: &[char]) -> bool {
        match p.first() {
            None => s.is_empty(),
            Some('*') => (0..=s.len()).any(|i| glob(&p[1..], &s[i..])),
            Some('?') => !s.is_empty() && glob(&p[1..], &s[1..]),
            Some(c) => s.first() == Some(c) && glob(&p[1..], &s[1..]),
        }
    }
    let p: Vec<char> = pattern.chars().collect();
    let s: Vec<char> = name.chars().collect();
    glob(&p, &s)
}

/// The golden to use for `path`: `DIR/KEY/NAME` under `--platform-goldens` when that exists
/// (or when neither exists, so bless writes it there), else `path`.
fn golden_path(path: &Path, platform: Option<&str>) -> PathBuf {
    let Some(key) = platform else {
        return path.to_path_buf();
    };
    let keyed = match (path.parent(), path.file_name()) {
        (Some(d), Some(n)) => d.join(key).join(n),
        _ => return path.to_path_buf(),
    };
    if keyed.exists() || !path.exists() {
        keyed
    } else {
        path.to_path_buf()
    }
}

type InputKey = (PathBuf, String, Option<String>, Option<u64>);

fn input_key(c: &Case) -> InputKey {
    let r = &c.render;
    (
        r.input.clone(),
        format!("{:?}", r.format),
        r.series.clone(),
        r.timestep,
    )
}

/// Runs the cases of `suite` that `opts.filter` selects.
pub fn run(suite: &Suite, opts: &RunOptions) -> Result<SuiteResult, RegressError> {
    run_with_progress(suite, opts, &|_, _, _| {})
}

/// [`run`], calling `progress(case, done, total)` as each case finishes (from worker threads).
pub fn run_with_progress(
    suite: &Suite,
    opts: &RunOptions,
    progress: &(dyn Fn(&CaseResult, usize, usize) + Sync),
) -> Result<SuiteResult, RegressError> {
    let start = Instant::now();
    if !(1..=MAX_REPEAT).contains(&opts.repeat) {
        return Err(RegressError::Usage(format!(
            "--repeat {}: expected 1 to {MAX_REPEAT}",
            opts.repeat
        )));
    }
    if opts.jobs > MAX_JOBS {
        return Err(RegressError::Usage(format!(
            "--jobs {}: expected 0 (all cores) to {MAX_JOBS}",
            opts.jobs
        )));
    }
    let cases: Vec<&Case> = suite
        .cases
        .iter()
        .filter(|c| {
            opts.filter
                .as_deref()
                .is_none_or(|p| matches_filter(p, &c.name))
        })
        .collect();
    if cases.is_empty() {
        return Err(RegressError::Usage(format!(
            "--filter `{}` matches no case of {}",
            opts.filter.as_deref().unwrap_or(""),
            suite.path.display()
        )));
    }
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    let jobs = if opts.jobs == 0 { cores } else { opts.jobs }
        .min(cases.len())
        .max(1);
    let threads = (cores / jobs).max(1);
    let platform = opts.platform_goldens.then(platform_key);
    std::fs::create_dir_all(&opts.out_dir).map_err(|e| RegressError::Io {
        path: opts.out_dir.clone(),
        msg: e.to_string(),
    })?;
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(jobs)
        .build()
        .map_err(|e| RegressError::Usage(format!("thread pool: {e}")))?;
    // each distinct input converted once (when it is not a container), shared by its cases
    let mut keys: BTreeMap<InputKey, &Case> = BTreeMap::new();
    for c in &cases {
        keys.entry(input_key(c)).or_insert(c);
    }
    let prepared: BTreeMap<InputKey, Result<Prepared, String>> = pool.install(|| {
        keys.into_par_iter()
            .map(|(k, c)| {
                let mut a = c.render.clone();
                a.quiet = true;
                (k, crate::render_front::input::prepare(&a))
            })
            .collect()
    });
    let done = std::sync::atomic::AtomicUsize::new(0);
    let total = cases.len();
    let mut results: Vec<CaseResult> = pool.install(|| {
        cases
            .par_iter()
            .map(|c| {
                let input = &prepared[&input_key(c)];
                let r = run_case(c, input, opts, threads, platform.as_deref());
                let n = done.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1;
                progress(&r, n, total);
                r
            })
            .collect()
    });
    drop(prepared);
    if opts.bless {
        for r in &mut results {
            bless(r, &suite.cases, &suite.dir);
        }
        // a case bless leaves alone (`expect = "fail"`) whose golden another case has just
        // written is checked again against it
        let written: Vec<PathBuf> = results.iter().flat_map(|r| r.blessed.clone()).collect();
        for r in &mut results {
            if r.status != Status::Missing || !r.goldens.iter().any(|g| written.contains(&g.path)) {
                continue;
            }
            if let Some(c) = cases.iter().find(|c| c.name == r.name) {
                let paths = r.goldens.iter().map(|g| g.path.clone()).collect();
                let diff = opts.out_dir.join(&c.name).join("diff.png");
                if let Err(e) = judge(c, r, paths, &diff) {
                    r.status = Status::Error;
                    r.message = e;
                }
            }
        }
    }
    results.sort_by(|a, b| a.status.cmp(&b.status).then_with(|| a.name.cmp(&b.name)));
    let mut unused = Vec::new();
    for r in &results {
        if r.status != Status::Pass {
            continue;
        }
        for g in &r.goldens {
            // a missing alternate is a warning in the case's message, not an unused golden
            if matches!(g.outcome, GoldenOutcome::Missing) {
                continue;
            }
            if r.matched.as_ref().map(|m| &m.0) != Some(&g.path) {
                unused.push((r.name.clone(), g.path.clone()));
            }
        }
    }
    Ok(SuiteResult {
        name: suite.name.clone(),
        path: suite.path.clone(),
        cases: results,
        unused_goldens: unused,
        seconds: start.elapsed().as_secs_f64(),
        jobs,
        threads_per_case: threads,
        repeat: opts.repeat,
        platform,
    })
}

fn error_result(c: &Case, msg: String, seconds: f64) -> CaseResult {
    CaseResult {
        name: c.name.clone(),
        line: c.line,
        status: Status::Error,
        message: msg,
        goldens: Vec::new(),
        matched: None,
        new_image: None,
        preview_image: None,
        diff_image: None,
        new_size: None,
        blessed: Vec::new(),
        seconds,
    }
}

/// Number of pixels whose RGBA (and depth, when written) bits differ.
fn film_differences(a: &Film, b: &Film, depth: bool) -> usize {
    if (a.width, a.height) != (b.width, b.height) {
        return a.rgba.len().max(b.rgba.len());
    }
    (0..a.rgba.len())
        .filter(|&i| {
            let rgba = a.rgba[i]
                .iter()
                .zip(&b.rgba[i])
                .any(|(x, y)| x.to_bits() != y.to_bits());
            rgba || (depth && a.depth[i].to_bits() != b.depth[i].to_bits())
        })
        .count()
}

/// Whether two rasters hold the same channels and bit-identical samples.
fn same_pixels(a: &Raster, b: &Raster) -> bool {
    a.width == b.width
        && a.height == b.height
        && a.channel_names() == b.channel_names()
        && a.channels.iter().zip(&b.channels).all(|(x, y)| {
            x.data
                .iter()
                .zip(&y.data)
                .all(|(p, q)| p.to_bits() == q.to_bits())
        })
}

fn fmt_metric(m: &crate::compare::MetricResult) -> String {
    let op = if m.metric.higher_is_better() {
        "<"
    } else {
        ">"
    };
    match m.threshold {
        Some(t) => format!("{} {:.6e} {op} {:.6e}", m.metric.name(), m.value, t),
        None => format!("{} {:.6e}", m.metric.name(), m.value),
    }
}

fn mismatch_text(m: &Mismatch) -> String {
    match m {
        Mismatch::Size(g, n) => format!(
            "size mismatch: golden is {}×{}, new image is {}×{}",
            g.0, g.1, n.0, n.1
        ),
        Mismatch::Channels {
            size,
            reference,
            test,
        } => format!(
            "channel mismatch ({}×{}): golden has {}, new image has {}",
            size.0,
            size.1,
            reference.join(","),
            test.join(",")
        ),
    }
}

fn run_case(
    c: &Case,
    input: &Result<Prepared, String>,
    opts: &RunOptions,
    threads: usize,
    platform: Option<&str>,
) -> CaseResult {
    let t0 = Instant::now();
    let dir = opts.out_dir.join(&c.name);
    let new_path = dir.join(format!("new.{}", c.ext));
    let diff_path = dir.join("diff.png");
    let preview_path = dir.join("new-preview.png");
    for stale in [&new_path, &diff_path, &preview_path] {
        let _ = std::fs::remove_file(stale);
    }
    if let Err(e) = std::fs::create_dir_all(&dir) {
        return error_result(c, format!("{}: {e}", dir.display()), 0.0);
    }
    let mut args = c.render.clone();
    args.output = new_path.clone();
    args.threads = threads;
    let req = match RenderRequest::new(&args) {
        Ok(r) => r,
        Err(e) => return error_result(c, e.to_string(), t0.elapsed().as_secs_f64()),
    };
    if req.frame_paths.len() > 1 {
        return error_result(
            c,
            "scene: frames > 1: a case renders one image".into(),
            t0.elapsed().as_secs_f64(),
        );
    }
    let prepared = match input {
        Ok(p) => p,
        Err(msg) => return error_result(c, msg.clone(), t0.elapsed().as_secs_f64()),
    };
    // a target is resolved once; each repeat renders the settings it chose
    let options = with_source(prepared, &args.input, args.skip_corrupt, |src| {
        let r = job::resolve(src, &req.options)?;
        Ok(crate::render::RenderOptions::new(r.scene, threads)?)
    });
    let options = match options {
        Ok((o, _)) => o,
        Err(e) => return error_result(c, format!("render: {e}"), t0.elapsed().as_secs_f64()),
    };
    let mut films: Vec<Film> = Vec::new();
    for _ in 0..opts.repeat {
        let r = with_source(prepared, &args.input, args.skip_corrupt, |src| {
            job::render(
                src,
                &options,
                |_| {},
                |_, f, _| {
                    films.push(f);
                    Ok(())
                },
            )
        });
        if let Err(e) = r {
            return error_result(c, format!("render: {e}"), t0.elapsed().as_secs_f64());
        }
    }
    let Some(film) = films.first() else {
        return error_result(c, "render: no frame".into(), t0.elapsed().as_secs_f64());
    };
    if let Err(e) = film.write(&new_path, args.depth, true) {
        return error_result(c, e.to_string(), t0.elapsed().as_secs_f64());
    }
    let mut res = CaseResult {
        name: c.name.clone(),
        line: c.line,
        status: Status::Fail,
        message: String::new(),
        goldens: Vec::new(),
        matched: None,
        new_image: Some(new_path.clone()),
        preview_image: None,
        diff_image: None,
        new_size: Some((film.width, film.height)),
        blessed: Vec::new(),
        seconds: 0.0,
    };
    if c.ext == "exr" {
        if let Some(png) = super::report::thumbnail(&new_path, usize::MAX) {
            if super::report::write_atomic(&preview_path, &png).is_ok() {
                res.preview_image = Some(preview_path.clone());
            }
        }
    }
    let differing: Vec<(usize, usize)> = films
        .iter()
        .enumerate()
        .skip(1)
        .map(|(i, f)| (i, film_differences(film, f, args.depth)))
        .filter(|&(_, n)| n > 0)
        .collect();
    if let Some(&(i, n)) = differing.first() {
        res.status = Status::Nondeterministic;
        res.message = format!(
            "--repeat {}: render {} differs from the first in {n} pixels",
            opts.repeat,
            i + 1
        );
        res.seconds = t0.elapsed().as_secs_f64();
        return res;
    }
    let paths: Vec<PathBuf> = c.goldens.iter().map(|g| golden_path(g, platform)).collect();
    if let Err(e) = judge(c, &mut res, paths, &diff_path) {
        return error_result(c, e, 0.0);
    }
    res.seconds = t0.elapsed().as_secs_f64();
    res
}

/// Checks the new image of `res` against the goldens `paths` and sets the case's goldens,
/// match, diff image, status and message. A case passes when a golden matched, even when
/// other listed goldens do not exist (a warning in its message); it is `Missing` only when
/// none of its goldens exists. Errors reading the new image are returned.
fn judge(
    c: &Case,
    res: &mut CaseResult,
    paths: Vec<PathBuf>,
    diff_path: &Path,
) -> Result<(), String> {
    let Some(new_path) = res.new_image.clone() else {
        return Err("no new image".into());
    };
    let new_bytes = volbrick_opener::read(&new_path, volbrick_opener::Kind::Image)
        .map_err(|e| e.to_string())?;
    let new_raster = raster::load(&new_path).map_err(|e| e.to_string())?;
    // exact bytes first, over every golden
    let mut outcomes: Vec<Option<GoldenOutcome>> = paths
        .iter()
        .map(
            |p| match volbrick_opener::read(p, volbrick_opener::Kind::Golden) {
                Err(e) if e.is_not_found() => Some(GoldenOutcome::Missing),
                Err(e) => Some(GoldenOutcome::Error(e.to_string())),
                Ok(b) if b == new_bytes => {
                    Some(GoldenOutcome::Matched(MatchKind::Exact, Vec::new()))
                }
                Ok(_) => None,
            },
        )
        .collect();
    let exact = outcomes
        .iter()
        .any(|o| matches!(o, Some(GoldenOutcome::Matched(..))));
    let mut diff_written = false;
    for (p, o) in paths.iter().zip(outcomes.iter_mut()) {
        if o.is_some() {
            continue;
        }
        if exact {
            *o = Some(GoldenOutcome::NotChecked);
            continue;
        }
        let g = match raster::load(p) {
            Ok(g) => g,
            Err(e) => {
                *o = Some(GoldenOutcome::Error(e.to_string()));
                continue;
            }
        };
        if same_pixels(&g, &new_raster) {
            *o = Some(GoldenOutcome::Matched(MatchKind::Pixels, Vec::new()));
            continue;
        }
        *o = Some(match compare_rasters(g, new_raster.clone(), &c.compare) {
            Err(e) => GoldenOutcome::Error(e.to_string()),
            Ok(Outcome::Mismatch(m)) => GoldenOutcome::Mismatch(m),
            Ok(Outcome::Compared(cmp)) => {
                if !diff_written {
                    let rgb = diff::image(&cmp, None);
                    if diff::write_png_atomic(diff_path, &rgb, cmp.width, cmp.height, true).is_ok()
                    {
                        diff_written = true;
                    }
                }
                if cmp.pass {
                    GoldenOutcome::Matched(MatchKind::Metrics, cmp.metrics)
                } else {
                    GoldenOutcome::Failed(cmp.metrics)
                }
            }
        });
    }
    res.diff_image = diff_written.then(|| diff_path.to_path_buf());
    res.goldens = paths
        .into_iter()
        .zip(outcomes)
        .map(|(path, o)| GoldenResult {
            path,
            outcome: o.unwrap_or(GoldenOutcome::Missing),
        })
        .collect();
    // the best match: exact bytes, then identical pixels, then within checks
    res.matched = [MatchKind::Exact, MatchKind::Pixels, MatchKind::Metrics]
        .into_iter()
        .find_map(|k| {
            res.goldens.iter().find_map(|g| match &g.outcome {
                GoldenOutcome::Matched(m, _) if *m == k => Some((g.path.clone(), k)),
                _ => None,
            })
        });
    let missing: Vec<String> = res
        .goldens
        .iter()
        .filter(|g| matches!(g.outcome, GoldenOutcome::Missing))
        .map(|g| g.path.display().to_string())
        .collect();
    if let Some((p, k)) = &res.matched {
        res.status = Status::Pass;
        res.message = format!("matched {} ({})", p.display(), k.name());
        if !missing.is_empty() {
            res.message.push_str(&format!(
                "; warning: alternate golden {} does not exist",
                missing.join(", ")
            ));
        }
    } else if missing.len() == res.goldens.len() {
        res.status = Status::Missing;
        res.message = match missing.as_slice() {
            [one] => format!(
                "golden {one} does not exist (run with --bless to write it from this run's image)"
            ),
            _ => format!(
                "none of the goldens {} exists (--bless writes the first from this run's image)",
                missing.join(", ")
            ),
        };
    } else {
        res.status = Status::Fail;
        res.message = fail_message(&res.goldens);
    }
    if c.expect == Expect::Fail {
        match res.status {
            Status::Fail => {
                res.status = Status::ExpectedFail;
                res.message = format!("failed as expected: {}", res.message);
            }
            Status::Pass => {
                res.status = Status::UnexpectedPass;
                res.message = format!("expected to fail, but {} (expect = \"fail\")", res.message);
            }
            _ => {}
        }
    }
    Ok(())
}

/// Why no golden matched: per golden, the failing checks (metric, value, threshold), the
/// size/channel mismatch, or the error.
fn fail_message(goldens: &[GoldenResult]) -> String {
    let parts: Vec<String> = goldens
        .iter()
        .map(|g| {
            let why = match &g.outcome {
                GoldenOutcome::Failed(ms) => ms
                    .iter()
                    .filter(|m| m.pass == Some(false))
                    .map(fmt_metric)
                    .collect::<Vec<_>>()
                    .join(", "),
                GoldenOutcome::Mismatch(m) => mismatch_text(m),
                GoldenOutcome::Error(e) => e.clone(),
                GoldenOutcome::Missing => "missing".into(),
                GoldenOutcome::Matched(..) => "matched".into(),
                GoldenOutcome::NotChecked => "not checked".into(),
            };
            format!("{}: {why}", g.path.display())
        })
        .collect();
    parts.join("; ")
}

/// `--bless`: a case that matched none of its goldens (it failed, or none of them exists) and
/// is not expected to fail gets this run's image, byte for byte, as its first listed golden.
/// The other listed goldens are alternates someone accepted: they are never written.
fn bless(r: &mut CaseResult, cases: &[Case], suite_dir: &Path) {
    if !matches!(r.status, Status::Fail | Status::Missing) {
        return;
    }
    if cases
        .iter()
        .any(|c| c.name == r.name && c.expect == Expect::Fail)
    {
        return;
    }
    let Some(new) = &r.new_image else { return };
    let Some(target) = r.goldens.first().map(|g| g.path.clone()) else {
        return;
    };
    match copy_atomic(new, &target, suite_dir) {
        Ok(()) => {
            r.blessed.push(target.clone());
            r.status = Status::Blessed;
            r.message = format!("blessed: wrote {} from this run's image", target.display());
        }
        Err(e) => r.message = format!("{}; bless failed: {e}", r.message),
    }
}

/// Copies `from` to `to` through the publisher (replacing `to`), only when `to` lies inside
/// `suite_dir`: a golden named `../x.png` or `/abs/x.png` is never written by `--bless`.
fn copy_atomic(from: &Path, to: &Path, suite_dir: &Path) -> Result<(), String> {
    let inside = |p: &Path| {
        let root = std::fs::canonicalize(suite_dir).ok()?;
        // the nearest existing ancestor, canonical, with the rest of the path appended
        let mut existing = p;
        let mut rest = Vec::new();
        while std::fs::symlink_metadata(existing).is_err() {
            rest.push(existing.file_name()?);
            existing = existing.parent()?;
            if existing.as_os_str().is_empty() {
                existing = Path::new(".");
            }
        }
        let mut c = std::fs::canonicalize(existing).ok()?;
        for r in rest.iter().rev() {
            if *r == ".." {
                return Some(false);
            }
            c.push(r);
        }
        Some(c.starts_with(&root) && c != root)
    };
    if inside(to) != Some(true) {
        return Err(format!(
            "{}: outside the suite folder {}; --bless writes goldens only inside it",
            to.display(),
            suite_dir.display()
        ));
    }
    if let Some(d) = to.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(d).map_err(|e| format!("{}: {e}", d.display()))?;
    }
    crate::tempfiles::copy_new(from, volbrick_opener::Kind::Image, to, true)
        .map_err(|e| e.to_string())
}

#[cfg(test)]
mod tests {
    use super::{film_differences, matches_filter};
    use crate::render::film::Film;

    #[test]
    fn repeat_sees_a_one_bit_difference_in_colour_or_depth() {
        let a = Film::empty(4, 3);
        let mut b = a.clone();
        assert_eq!(film_differences(&a, &b, true), 0);
        b.rgba[5][2] = f32::from_bits(b.rgba[5][2].to_bits() + 1);
        assert_eq!(film_differences(&a, &b, false), 1);
        let mut c = a.clone();
        c.depth[7] = 1.0;
        assert_eq!(film_differences(&a, &c, false), 0);
        assert_eq!(film_differences(&a, &c, true), 1);
        assert_eq!(film_differences(&a, &Film::empty(3, 4), false), 12);
    }

    #[test]
    fn filter_is_a_glob_or_a_substring() {
        assert!(matches_filter("dvr", "ct-dvr-front"));
        assert!(!matches_filter("mip", "ct-dvr"));
        assert!(matches_filter("ct-*", "ct-dvr"));
        assert!(!matches_filter("ct-*", "mr-ct-dvr"));
        assert!(matches_filter("*-dvr", "ct-dvr"));
        assert!(matches_filter("c?-d*", "ct-dvr"));
        assert!(!matches_filter("c?-d", "ct-dvr"));
    }
}
