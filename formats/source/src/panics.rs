//! Third-party decoders that panic on malformed input (found by fuzzing): their calls run
//! through [`guarded`], which turns such a panic into an error naming the file.
use crate::SourceError;
use std::path::Path;

/// Runs `f`; a panic inside it becomes `SourceError::Malformed` for `path` saying
/// "`what` (the decoder gave up)". The panic message is not printed (the error says it all);
/// panics outside a guarded call are printed by the previous hook as before.
pub fn guarded<T>(
    path: &Path,
    what: &str,
    f: impl FnOnce() -> Result<T, SourceError>,
) -> Result<T, SourceError> {
    thread_local! {
        static GUARDED: std::cell::Cell<bool> = const { std::cell::Cell::new(false) };
    }
    static QUIET_HOOK: std::sync::Once = std::sync::Once::new();
    QUIET_HOOK.call_once(|| {
        let previous = std::panic::take_hook();
        std::panic::set_hook(Box::new(move |info| {
            if !GUARDED.with(|g| g.get()) {
                previous(info);
            }
        }));
    });
    let was = GUARDED.with(|g| g.replace(true));
    let r = std::panic::catch_unwind(std::panic::AssertUnwindSafe(f));
    GUARDED.with(|g| g.set(was));
    r.unwrap_or_else(|_| {
        Err(SourceError::malformed(
            path,
            format!("{what} (the decoder gave up)"),
        ))
    })
}
