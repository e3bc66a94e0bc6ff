//! The self-contained HTML report: one row per case (failures first) with golden, new and diff
//! thumbnails inline as `data:` PNGs, the metrics with pass/fail, and each golden's outcome. No
//! external resource: it opens offline, from a CI artifact or an e-mail attachment.
use super::super::{CaseResult, GoldenOutcome, MatchKind, SuiteResult};
use base64::Engine;
use std::path::Path;

/// Longest side of a thumbnail; larger images are sampled down to it.
pub const THUMB_MAX: usize = 256;

fn esc(s: &str) -> String {
    let mut o = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '&' => o.push_str("&amp;"),
            '<' => o.push_str("&lt;"),
            '>' => o.push_str("&gt;"),
            '"' => o.push_str("&quot;"),
            '\'' => o.push_str("&#39;"),
            _ => o.push(c),
        }
    }
    o
}

fn img(path: Option<&Path>, label: &str) -> String {
    match path.and_then(|p| super::thumbnail(p, THUMB_MAX).map(|b| (p, b))) {
        Some((p, bytes)) => format!(
            "<figure><img alt=\"{label}: {}\" title=\"{}\" src=\"data:image/png;base64,{}\"><figcaption>{label}</figcaption></figure>",
            esc(&p.display().to_string()),
            esc(&p.display().to_string()),
            base64::engine::general_purpose::STANDARD.encode(bytes)
        ),
        None => format!("<figure class=\"none\"><div>—</div><figcaption>{label}</figcaption></figure>"),
    }
}

fn outcome_text(o: &GoldenOutcome) -> String {
    match o {
        GoldenOutcome::Missing => "missing".into(),
        GoldenOutcome::Matched(k, _) => format!("matched ({})", k.name()),
        GoldenOutcome::Failed(_) => "did not match".into(),
        GoldenOutcome::Mismatch(m) => m.to_string(),
        GoldenOutcome::Error(e) => format!("error: {e}"),
        GoldenOutcome::NotChecked => "not checked (another golden matched byte for byte)".into(),
    }
}

fn row(c: &CaseResult) -> String {
    let cls = if c.status.is_failure() {
        "fail"
    } else {
        "pass"
    };
    let golden = c.matched.as_ref().map(|m| m.0.as_path()).or_else(|| {
        c.goldens
            .iter()
            .find(|g| !matches!(g.outcome, GoldenOutcome::Missing))
            .map(|g| g.path.as_path())
    });
    let mut metrics = String::new();
    for m in super::deciding_metrics(c) {
        let verdict = match m.pass {
            Some(true) => "<td class=\"pass\">pass</td>",
            Some(false) => "<td class=\"fail\">FAIL</td>",
            None => "<td></td>",
        };
        let thr = m
            .threshold
            .map(|t| {
                let op = if m.metric.higher_is_better() {
                    "≥"
                } else {
                    "≤"
                };
                format!("{op} {t:.4e}")
            })
            .unwrap_or_default();
        metrics.push_str(&format!(
            "<tr><td>{}</td><td>{:.6e}</td><td>{}</td>{verdict}</tr>",
            m.metric.name(),
            m.value,
            esc(&thr)
        ));
    }
    let metrics = if metrics.is_empty() {
        String::new()
    } else {
        format!("<table class=\"metrics\"><tr><th>metric</th><th>value</th><th>threshold</th><th></th></tr>{metrics}</table>")
    };
    let mut goldens = String::new();
    for g in &c.goldens {
        goldens.push_str(&format!(
            "<li><code>{}</code>: {}</li>",
            esc(&g.path.display().to_string()),
            esc(&outcome_text(&g.outcome))
        ));
    }
    for b in &c.blessed {
        goldens.push_str(&format!(
            "<li>blessed: wrote <code>{}</code></li>",
            esc(&b.display().to_string())
        ));
    }
    // an exact or pixel-identical match shows the picture once (half the page for a green run)
    let identical = matches!(
        c.matched,
        Some((_, MatchKind::Exact)) | Some((_, MatchKind::Pixels))
    );
    let thumbs = if identical {
        format!(
            "{}<figure class=\"none\"><div>identical</div><figcaption>diff</figcaption></figure>",
            img(c.new_image.as_deref(), "golden = new")
        )
    } else {
        format!(
            "{}{}{}",
            img(golden, "golden"),
            img(c.new_image.as_deref(), "new"),
            img(c.diff_image.as_deref(), "diff")
        )
    };
    let size = c
        .new_size
        .map(|(w, h)| format!(" · {w}×{h}"))
        .unwrap_or_default();
    format!(
        "<tr class=\"{cls}\" data-status=\"{cls}\"><td><span class=\"badge {cls}\">{}</span><div class=\"name\">{}</div><div class=\"small\">line {} · {:.2} s{size}</div></td><td class=\"thumbs\">{}</td><td><p>{}</p>{metrics}<ul>{goldens}</ul></td></tr>\n",
        esc(c.status.name()),
        esc(&c.name),
        c.line,
        c.seconds,
        thumbs,
        esc(&c.message)
    )
}

const STYLE: &str = "body{font:14px/1.4 system-ui,sans-serif;margin:1.5em;color:#222}\
h1{font-size:1.4em}table.cases{border-collapse:collapse;width:100%}\
table.cases>tbody>tr>td{border-top:1px solid #ccc;padding:.5em;vertical-align:top}\
tr.fail>td:first-child{border-left:4px solid #c62828}tr.pass>td:first-child{border-left:4px solid #2e7d32}\
.badge{display:inline-block;padding:0 .5em;border-radius:3px;color:#fff;font-weight:600}\
.badge.fail{background:#c62828}.badge.pass{background:#2e7d32}.name{font-weight:600;margin-top:.3em}\
.small{color:#666;font-size:12px}figure{display:inline-block;margin:0 .5em 0 0;text-align:center}\
figure img{width:128px;height:auto;image-rendering:pixelated;border:1px solid #999;background:#888}\
figure.none div{width:128px;height:128px;line-height:128px;border:1px dashed #aaa;color:#aaa}\
figcaption{font-size:12px;color:#555}table.metrics{border-collapse:collapse;font-size:13px}\
table.metrics td,table.metrics th{padding:0 .6em;text-align:left}td.fail{color:#c62828;font-weight:600}\
td.pass{color:#2e7d32}.thumbs{white-space:nowrap}code{font-size:12px}";

const SCRIPT: &str = "document.getElementById('only-failures').addEventListener('change',function(e){\
var rows=document.querySelectorAll('tr[data-status]');\
for(var i=0;i<rows.length;i++){rows[i].style.display=(e.target.checked&&rows[i].dataset.status==='pass')?'none':'';}});";

/// The HTML document.
pub fn html(r: &SuiteResult) -> String {
    let failed = r.cases.iter().filter(|c| c.status.is_failure()).count();
    let mut s = String::new();
    s.push_str("<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">");
    s.push_str("<meta http-equiv=\"Content-Security-Policy\" content=\"default-src 'none'; img-src data:; style-src 'unsafe-inline'; script-src 'unsafe-inline'\">");
    s.push_str(&format!(
        "<title>volbrick regress: {}</title><style>{STYLE}</style></head><body>\n",
        esc(&r.name)
    ));
    s.push_str(&format!(
        "<h1>volbrick regress: {}</h1><p id=\"summary\">{} cases: {} passed, <b>{failed} failed</b>, {} blessed, {} expected failures · {:.2} s · {} jobs × {} threads{}{} · <code>{}</code> · volbrick {}</p>\n",
        esc(&r.name),
        r.cases.len(),
        r.count(super::super::Status::Pass),
        r.count(super::super::Status::Blessed),
        r.count(super::super::Status::ExpectedFail),
        r.seconds,
        r.jobs,
        r.threads_per_case,
        if r.repeat > 1 { format!(" · repeat {}", r.repeat) } else { String::new() },
        r.platform.as_ref().map(|p| format!(" · goldens for {}", esc(p))).unwrap_or_default(),
        esc(&r.path.display().to_string()),
        env!("CARGO_PKG_VERSION")
    ));
    s.push_str(
        "<p><label><input type=\"checkbox\" id=\"only-failures\"> show failures only</label></p>\n",
    );
    s.push_str("<table class=\"cases\"><tbody>\n");
    for c in &r.cases {
        s.push_str(&row(c));
    }
    s.push_str("</tbody></table>\n");
    if !r.unused_goldens.is_empty() {
        s.push_str("<h2>Unused goldens</h2><p>No case matched these this run; a stale alternate can hide a regression.</p><ul>");
        for (case, g) in &r.unused_goldens {
            s.push_str(&format!(
                "<li>{}: <code>{}</code></li>",
                esc(case),
                esc(&g.display().to_string())
            ));
        }
        s.push_str("</ul>\n");
    }
    s.push_str(&format!("<script>{SCRIPT}</script>\n</body></html>\n"));
    s
}
