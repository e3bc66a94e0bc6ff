//! `volbrick regress`: a regression-render suite runner. A suite file ([`suite`]) lists cases;
//! each is rendered through the library ([`crate::render::job`]), its new image checked against
//! its accepted goldens (exact bytes, then identical pixels, then the `compare` checks), and the
//! results reported as text, JUnit XML, Markdown and a self-contained HTML page ([`report`]).
//! See docs/regress.md.
pub mod report;
pub mod run;
pub mod suite;

use crate::compare::raster::Mismatch;
use crate::compare::MetricResult;
use std::path::PathBuf;

/// Errors that stop a suite from running (exit code 2).
#[derive(Debug, thiserror::Error)]
pub enum RegressError {
    /// The suite file is malformed or names something invalid.
    #[error("{}:{line}:{column}: {msg}", path.display())]
    Suite {
        /// The suite file.
        path: PathBuf,
        /// 1-based line.
        line: usize,
        /// 1-based column.
        column: usize,
        /// What is wrong, naming the key.
        msg: String,
    },
    /// A file could not be read or written.
    #[error("{}: {msg}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The OS error or reason.
        msg: String,
    },
    /// A bad option.
    #[error("{0}")]
    Usage(String),
}

/// How a new image matched a golden.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MatchKind {
    /// Byte-identical files.
    Exact,
    /// Different bytes, identical decoded samples (another encoder, same pixels).
    Pixels,
    /// Within the case's checks.
    Metrics,
}

impl MatchKind {
    /// Name in reports.
    pub fn name(self) -> &'static str {
        match self {
            MatchKind::Exact => "exact bytes",
            MatchKind::Pixels => "identical pixels",
            MatchKind::Metrics => "within checks",
        }
    }
}

/// What checking the new image against one golden gave.
#[derive(Debug, Clone)]
pub enum GoldenOutcome {
    /// The golden file does not exist.
    Missing,
    /// It matched.
    Matched(MatchKind, Vec<MetricResult>),
    /// The checks failed; the metrics say which.
    Failed(Vec<MetricResult>),
    /// Size or channel mismatch (its message gives both).
    Mismatch(Mismatch),
    /// It could not be read or compared.
    Error(String),
    /// Not compared: another golden matched byte for byte.
    NotChecked,
}

/// One golden and its outcome.
#[derive(Debug, Clone)]
pub struct GoldenResult {
    /// The golden's path (platform-keyed where `--platform-goldens` found one).
    pub path: PathBuf,
    /// The outcome.
    pub outcome: GoldenOutcome,
}

/// A case's verdict.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum Status {
    /// The render failed (the message holds its error).
    Error,
    /// `--repeat` found two renders that differ.
    Nondeterministic,
    /// No golden matched.
    Fail,
    /// A case marked `expect = "fail"` passed.
    UnexpectedPass,
    /// None of the case's goldens exists (exit 2 without `--bless`).
    Missing,
    /// Failed or without golden, and `--bless` wrote this run's image as its first golden.
    Blessed,
    /// A case marked `expect = "fail"` failed, as it should.
    ExpectedFail,
    /// A golden matched (listed alternates that do not exist are a warning in the message).
    Pass,
}

impl Status {
    /// Name in reports.
    pub fn name(self) -> &'static str {
        match self {
            Status::Error => "error",
            Status::Nondeterministic => "nondeterministic",
            Status::Fail => "fail",
            Status::UnexpectedPass => "unexpected pass",
            Status::Missing => "missing golden",
            Status::Blessed => "blessed",
            Status::ExpectedFail => "expected fail",
            Status::Pass => "pass",
        }
    }

    /// Whether the case counts as a failure in the exit code and the reports.
    pub fn is_failure(self) -> bool {
        self <= Status::Missing
    }
}

/// The result of one case.
#[derive(Debug, Clone)]
pub struct CaseResult {
    /// Case name.
    pub name: String,
    /// Line of its `[[case]]` in the suite file.
    pub line: usize,
    /// Verdict.
    pub status: Status,
    /// One line saying why (the failing metric and value, the error, the matched golden).
    pub message: String,
    /// Each accepted golden and what it gave, in suite order.
    pub goldens: Vec<GoldenResult>,
    /// The golden that matched, and how.
    pub matched: Option<(PathBuf, MatchKind)>,
    /// The new image this run rendered.
    pub new_image: Option<PathBuf>,
    /// A PNG of the new image when that is an EXR (`OUT/CASE/new-preview.png`), for CI pages
    /// that show only PNGs.
    pub preview_image: Option<PathBuf>,
    /// The diff image written (against the first golden present).
    pub diff_image: Option<PathBuf>,
    /// Size (w, h) of the new image.
    pub new_size: Option<(u32, u32)>,
    /// Files `--bless` wrote for this case.
    pub blessed: Vec<PathBuf>,
    /// Render + check time in seconds.
    pub seconds: f64,
}

/// The result of a suite run.
#[derive(Debug, Clone)]
pub struct SuiteResult {
    /// Suite name.
    pub name: String,
    /// The suite file.
    pub path: PathBuf,
    /// Cases run, failures first (then by name).
    pub cases: Vec<CaseResult>,
    /// Goldens of passing cases that did not match this run (a stale alternate can hide a
    /// regression).
    pub unused_goldens: Vec<(String, PathBuf)>,
    /// Wall time in seconds.
    pub seconds: f64,
    /// Parallel cases and threads per case used.
    pub jobs: usize,
    /// Threads per case.
    pub threads_per_case: usize,
    /// `--repeat`.
    pub repeat: u32,
    /// The platform key, when `--platform-goldens` was on.
    pub platform: Option<String>,
}

impl SuiteResult {
    /// Exit code: 2 when a case has none of its goldens (without `--bless`), 1 when any case
    /// failed, 0 otherwise.
    pub fn exit_code(&self) -> i32 {
        if self.cases.iter().any(|c| c.status == Status::Missing) {
            2
        } else if self.cases.iter().any(|c| c.status.is_failure()) {
            1
        } else {
            0
        }
    }

    /// Count of cases with `status`.
    pub fn count(&self, status: Status) -> usize {
        self.cases.iter().filter(|c| c.status == status).count()
    }
}

pub use run::{platform_key, run, run_with_progress, RunOptions};
pub use suite::{Case, Expect, Suite};
