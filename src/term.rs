//! Terminal output that never panics (a closed pipe drops the text) and bounded `--threads`.
//!
//! Shared by the CLI (its `outln!` / `errln!` macros) and the library modules that print
//! (render, convert progress), so both use one definition.

/// Writes a line to stdout; a write error (a closed pipe) is ignored. Commands that write files
/// run with SIGPIPE ignored (see `main`), so a reader that went away never kills them between
/// the temporary file and its rename: they finish, publish their output, and drop the text.
pub fn say(args: std::fmt::Arguments) {
    use std::io::Write;
    let _ = writeln!(std::io::stdout(), "{}", printable(&args.to_string()));
}

/// Writes a line to stderr; a write error (a closed pipe) is ignored.
pub fn say_err(args: std::fmt::Arguments) {
    use std::io::Write;
    let _ = writeln!(std::io::stderr(), "{}", printable(&args.to_string()));
}

/// `s` with control characters (other than newline and tab) and U+FFFD (what a lossy decode of
/// binary bytes leaves) written as `\u{..}` escapes: messages that quote a damaged file never
/// put raw bytes on a terminal.
pub fn printable(s: &str) -> std::borrow::Cow<'_, str> {
    let bad = |c: char| (c.is_control() && c != '\n' && c != '\t') || c == '\u{fffd}';
    if !s.chars().any(bad) {
        return s.into();
    }
    s.chars()
        .map(|c| {
            if bad(c) {
                c.escape_unicode().to_string()
            } else {
                c.to_string()
            }
        })
        .collect::<String>()
        .into()
}

/// `--threads` may ask for at most this many threads per core …
pub const THREADS_PER_CORE: usize = 8;
/// … and never fewer than this many are refused, so scripts move between machines.
pub const THREADS_FLOOR: usize = 64;

/// The most `--threads` accepts here: `max(64, 8 × cores)`.
pub fn max_threads() -> usize {
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    (THREADS_PER_CORE * cores).max(THREADS_FLOOR)
}

/// `--threads N`: 0 (all cores) up to [`max_threads`]; more is a usage error (exit 2) instead of
/// minutes spent starting threads.
pub fn parse_threads(s: &str) -> Result<usize, String> {
    let n: usize = s
        .trim()
        .parse()
        .map_err(|_| format!("`{s}` is not a whole number"))?;
    let max = max_threads();
    if n > max {
        return Err(format!(
            "{n} threads is more than the limit of {max} ({THREADS_PER_CORE} per core, at least \
             {THREADS_FLOOR})"
        ));
    }
    Ok(n)
}
