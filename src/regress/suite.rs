//! The suite file (TOML): parsed and validated once, with every error naming the file, line and
//! column. A case's `args` go through `render`'s own parser ([`RenderArgs::parse_args`]).
use super::RegressError;
use crate::compare::{Check, Options};
use crate::render_front::RenderArgs;
use serde::Deserialize;
use std::collections::BTreeMap;
use std::ops::Range;
use std::path::{Path, PathBuf};
use toml::Spanned;

/// Largest suite file read.
pub const MAX_SUITE_BYTES: u64 = 16 << 20;
/// Most cases in one suite.
pub const MAX_CASES: usize = 10_000;
/// Most accepted goldens of one case.
pub const MAX_GOLDENS: usize = 16;

/// What a case expects of itself.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Expect {
    /// The new image must match a golden (the default).
    Pass,
    /// The case must fail (a check meant to catch a change); it fails when it passes.
    Fail,
}

/// One validated case.
#[derive(Debug, Clone)]
pub struct Case {
    /// Unique name (letters, digits, `.`, `_`, `-`): the JUnit testcase name and the folder of
    /// its new and diff images.
    pub name: String,
    /// Line of its `[[case]]` header in the suite file.
    pub line: usize,
    /// The render flags, parsed and checked by `render`'s parser; `output` and `threads` are
    /// set by the runner.
    pub render: RenderArgs,
    /// Accepted goldens, resolved against the suite folder, in the order given.
    pub goldens: Vec<PathBuf>,
    /// Extension of the goldens and the new image: `png` or `exr`.
    pub ext: String,
    /// The compare checks and options.
    pub compare: Options,
    /// Whether the case must pass or fail.
    pub expect: Expect,
}

/// A validated suite.
#[derive(Debug, Clone)]
pub struct Suite {
    /// The suite file.
    pub path: PathBuf,
    /// Its folder (relative paths in it are taken from here).
    pub dir: PathBuf,
    /// Suite name (`name` key, or the file stem).
    pub name: String,
    /// The cases, in file order.
    pub cases: Vec<Case>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawSuite {
    name: Option<Spanned<String>>,
    defaults: Option<RawDefaults>,
    #[serde(default)]
    case: Vec<Spanned<RawCase>>,
}

#[derive(Deserialize, Default)]
#[serde(deny_unknown_fields)]
struct RawDefaults {
    checks: Option<Spanned<BTreeMap<String, Spanned<toml::Value>>>>,
    args: Option<Spanned<Vec<String>>>,
}

#[derive(Deserialize)]
#[serde(untagged)]
enum OneOrMany {
    One(String),
    Many(Vec<String>),
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawCase {
    name: Spanned<String>,
    input: Spanned<String>,
    scene: Option<Spanned<String>>,
    args: Option<Spanned<Vec<String>>>,
    golden: Spanned<OneOrMany>,
    checks: Option<Spanned<BTreeMap<String, Spanned<toml::Value>>>>,
    expect: Option<Spanned<String>>,
}

/// Line and column (1-based) of byte `offset` in `text`.
pub fn line_col(text: &str, offset: usize) -> (usize, usize) {
    let upto = &text[..offset.min(text.len())];
    let line = upto.matches('\n').count() + 1;
    let col = upto.rfind('\n').map_or(upto.len(), |i| upto.len() - i - 1) + 1;
    (line, col)
}

struct Ctx<'a> {
    path: &'a Path,
    text: &'a str,
}

impl Ctx<'_> {
    fn err(&self, span: Range<usize>, msg: impl Into<String>) -> RegressError {
        let (line, column) = line_col(self.text, span.start);
        RegressError::Suite {
            path: self.path.to_path_buf(),
            line,
            column,
            msg: msg.into(),
        }
    }
}

fn compare_options(
    ctx: &Ctx,
    table: &Spanned<BTreeMap<String, Spanned<toml::Value>>>,
) -> Result<Options, RegressError> {
    let mut o = Options::default();
    for (key, v) in table.get_ref() {
        let span = v.span();
        let num = |v: &toml::Value| match v {
            toml::Value::Float(f) => Some(*f),
            toml::Value::Integer(i) => Some(*i as f64),
            _ => None,
        };
        match key.as_str() {
            "linear" => match v.get_ref() {
                toml::Value::Boolean(b) => o.linear = *b,
                _ => return Err(ctx.err(span, "checks.linear: expected true or false")),
            },
            "pixel-tolerance" => match num(v.get_ref()) {
                Some(t) if t >= 0.0 => o.pixel_tolerance = t,
                _ => {
                    return Err(ctx.err(span, "checks.pixel-tolerance: expected a number ≥ 0"));
                }
            },
            _ => {
                let t = num(v.get_ref()).ok_or_else(|| {
                    ctx.err(span.clone(), format!("checks.{key}: expected a number"))
                })?;
                let c = Check::from_key(key, t)
                    .map_err(|e| ctx.err(span.clone(), format!("checks: {e}")))?;
                o.checks.push(c);
            }
        }
    }
    Ok(o)
}

fn resolve(dir: &Path, p: &str) -> PathBuf {
    let p = Path::new(p);
    // an `s3://` URL (a case input in object storage) is never relative to the suite
    if p.is_absolute() || matches!(crate::opener::backend::s3_url(p), Ok(Some(_))) {
        p.to_path_buf()
    } else {
        dir.join(p)
    }
}

fn valid_name(n: &str) -> bool {
    !n.is_empty()
        && n.len() <= 128
        && n != "."
        && n != ".."
        && n.chars()
            .all(|c| c.is_ascii_alphanumeric() || matches!(c, '.' | '_' | '-'))
}

impl Suite {
    /// Reads and validates a suite file.
    pub fn load(path: &Path) -> Result<Suite, RegressError> {
        debug_assert_eq!(MAX_SUITE_BYTES, volbrick_opener::Kind::Suite.cap());
        let text =
            volbrick_opener::read_string(path, volbrick_opener::Kind::Suite).map_err(|e| {
                RegressError::Io {
                    path: path.to_path_buf(),
                    msg: e.into_io().to_string(),
                }
            })?;
        Suite::parse(path, &text)
    }

    /// Validates suite `text` as if read from `path`.
    pub fn parse(path: &Path, text: &str) -> Result<Suite, RegressError> {
        let ctx = Ctx { path, text };
        let raw: RawSuite = toml::from_str(text).map_err(|e| {
            let span = e.span().unwrap_or(0..0);
            ctx.err(span, e.message().trim().to_string())
        })?;
        let dir = path
            .parent()
            .filter(|p| !p.as_os_str().is_empty())
            .unwrap_or(Path::new(""))
            .to_path_buf();
        if raw.case.is_empty() {
            return Err(ctx.err(0..0, "no [[case]] in the suite"));
        }
        if raw.case.len() > MAX_CASES {
            let span = raw.case[MAX_CASES].span();
            return Err(ctx.err(span, format!("more than {MAX_CASES} cases")));
        }
        let defaults = raw.defaults.unwrap_or_default();
        let default_opts = match &defaults.checks {
            Some(t) => compare_options(&ctx, t)?,
            None => Options::default(),
        };
        let default_args: Vec<String> = defaults
            .args
            .as_ref()
            .map(|a| a.get_ref().clone())
            .unwrap_or_default();
        let mut seen = BTreeMap::new();
        let mut cases = Vec::with_capacity(raw.case.len());
        for sc in &raw.case {
            let line = line_col(text, sc.span().start).0;
            let c = sc.get_ref();
            let name = c.name.get_ref().clone();
            if !valid_name(&name) {
                return Err(ctx.err(
                    c.name.span(),
                    format!(
                        "case name `{name}`: use 1-128 letters, digits, `.`, `_` or `-` \
                         (it names the case's output folder)"
                    ),
                ));
            }
            if let Some(first) = seen.insert(name.clone(), line) {
                return Err(ctx.err(
                    c.name.span(),
                    format!("case name `{name}` is also used by the case at line {first}"),
                ));
            }
            let goldens: Vec<String> = match c.golden.get_ref() {
                OneOrMany::One(s) => vec![s.clone()],
                OneOrMany::Many(v) => v.clone(),
            };
            let gspan = c.golden.span();
            if goldens.is_empty() || goldens.len() > MAX_GOLDENS {
                return Err(ctx.err(gspan, format!("golden: give 1 to {MAX_GOLDENS} images")));
            }
            let ext_of = |g: &str| {
                Path::new(g)
                    .extension()
                    .and_then(|e| e.to_str())
                    .map(|e| e.to_ascii_lowercase())
            };
            let ext = match ext_of(&goldens[0]).as_deref() {
                Some(e @ ("png" | "exr")) => e.to_string(),
                _ => {
                    return Err(ctx.err(
                        gspan,
                        format!("golden `{}` must end in .png or .exr", goldens[0]),
                    ))
                }
            };
            if let Some(g) = goldens.iter().find(|g| ext_of(g).as_deref() != Some(&ext)) {
                return Err(ctx.err(
                    gspan,
                    format!(
                        "golden `{g}`: all goldens of a case are the same format (.{ext}), \
                         the one the case renders"
                    ),
                ));
            }
            let input = resolve(&dir, c.input.get_ref());
            let mut argv: Vec<std::ffi::OsString> = vec![
                input.into_os_string(),
                "--output".into(),
                format!("new.{ext}").into(),
            ];
            if let Some(s) = &c.scene {
                argv.push("--scene".into());
                argv.push(resolve(&dir, s.get_ref()).into_os_string());
            }
            argv.extend(default_args.iter().map(Into::into));
            let case_args: Vec<String> = c
                .args
                .as_ref()
                .map(|a| a.get_ref().clone())
                .unwrap_or_default();
            argv.extend(case_args.iter().map(Into::into));
            let args_span = c
                .args
                .as_ref()
                .map(|a| a.span())
                .or(defaults.args.as_ref().map(|a| a.span()))
                .unwrap_or(sc.span());
            let render = RenderArgs::parse_args(argv).map_err(|e| {
                let msg = e.to_string();
                let first = msg
                    .lines()
                    .find(|l| !l.trim().is_empty())
                    .unwrap_or("")
                    .trim_start_matches("error: ")
                    .to_string();
                ctx.err(args_span.clone(), format!("args: {first}"))
            })?;
            if render.threads != 0 {
                return Err(ctx.err(
                    args_span,
                    "args: --threads is set by the runner (see --jobs)",
                ));
            }
            if render.frames.is_some_and(|f| f > 1) {
                return Err(ctx.err(args_span, "args: --frames: a case renders one image"));
            }
            let compare = match &c.checks {
                Some(t) => compare_options(&ctx, t)?,
                None => default_opts.clone(),
            };
            let expect = match c.expect.as_ref().map(|e| e.get_ref().as_str()) {
                None | Some("pass") => Expect::Pass,
                Some("fail") => Expect::Fail,
                Some(other) => {
                    return Err(ctx.err(
                        c.expect.as_ref().map_or(0..0, |e| e.span()),
                        format!("expect = `{other}`: expected \"pass\" or \"fail\""),
                    ))
                }
            };
            cases.push(Case {
                name,
                line,
                render,
                goldens: goldens.iter().map(|g| resolve(&dir, g)).collect(),
                ext,
                compare,
                expect,
            });
        }
        let name = raw.name.map(|n| n.into_inner()).unwrap_or_else(|| {
            path.file_stem()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_else(|| "suite".into())
        });
        Ok(Suite {
            path: path.to_path_buf(),
            dir,
            name,
            cases,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::line_col;

    #[test]
    fn line_and_column_of_an_offset() {
        let t = "a = 1\nbb = 2\n";
        assert_eq!(line_col(t, 0), (1, 1));
        assert_eq!(line_col(t, 4), (1, 5));
        assert_eq!(line_col(t, 6), (2, 1));
        assert_eq!(line_col(t, 9), (2, 4));
        assert_eq!(line_col(t, 100), (3, 1));
    }
}
