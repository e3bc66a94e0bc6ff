//! The Markdown summary (for a CI job summary such as `$GITHUB_STEP_SUMMARY`): a totals line,
//! a table with one row per case (failures first), and the unused goldens.
use super::super::SuiteResult;

fn cell(s: &str) -> String {
    s.replace('|', "\\|").replace('\n', " ")
}

/// The Markdown document.
pub fn markdown(r: &SuiteResult) -> String {
    let failed = r.cases.iter().filter(|c| c.status.is_failure()).count();
    let mut s = format!(
        "## volbrick regress: {}\n\n{} cases: {} passed, **{failed} failed**, {} blessed, {} expected failures ({:.2} s)\n\n",
        cell(&r.name),
        r.cases.len(),
        r.count(super::super::Status::Pass),
        r.count(super::super::Status::Blessed),
        r.count(super::super::Status::ExpectedFail),
        r.seconds
    );
    s.push_str("| | case | result | details | metrics |\n|---|---|---|---|---|\n");
    for c in &r.cases {
        let mark = if c.status.is_failure() { "❌" } else { "✅" };
        let metrics: Vec<String> = super::deciding_metrics(c)
            .iter()
            .filter(|m| m.threshold.is_some())
            .map(|m| {
                let v = if m.pass == Some(false) {
                    "fail"
                } else {
                    "pass"
                };
                format!("{} {:.4e} ({v})", m.metric.name(), m.value)
            })
            .collect();
        let mut details = cell(&c.message);
        if let (Some(d), true) = (&c.diff_image, c.status.is_failure()) {
            details.push_str(&format!(" — diff `{}`", cell(&d.display().to_string())));
        }
        s.push_str(&format!(
            "| {mark} | `{}` | {} | {details} | {} |\n",
            cell(&c.name),
            c.status.name(),
            cell(&metrics.join(", "))
        ));
    }
    if !r.unused_goldens.is_empty() {
        s.push_str("\n**Unused goldens** (no case matched them this run; a stale alternate can hide a regression):\n\n");
        for (case, g) in &r.unused_goldens {
            s.push_str(&format!(
                "- `{}`: `{}`\n",
                cell(case),
                cell(&g.display().to_string())
            ));
        }
    }
    s
}
