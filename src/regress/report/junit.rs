//! JUnit XML (the Jenkins / GitLab / GitHub reporters' format; valid against the widely used
//! junit-10.xsd): one `testsuite`, one `testcase` per case named after it, a `failure` element
//! when it fails, and `[[ATTACHMENT|path]]` lines in `system-out` for the new and diff images.
use super::super::{CaseResult, Status, SuiteResult};
use quick_xml::events::{BytesDecl, BytesEnd, BytesStart, BytesText, Event};
use quick_xml::Writer;

/// XML 1.0 forbids most control characters even escaped; they are dropped.
fn clean(s: &str) -> String {
    s.chars()
        .filter(|&c| {
            matches!(c, '\t' | '\n' | '\r') || (c >= ' ' && c != '\u{FFFE}' && c != '\u{FFFF}')
        })
        .collect()
}

fn system_out(c: &CaseResult) -> String {
    let mut s = format!("{}\n", clean(&c.message));
    for g in &c.goldens {
        s.push_str(&format!(
            "golden: {}\n",
            clean(&g.path.display().to_string())
        ));
    }
    if let (Some(n), Some(_)) = (&c.new_image, &c.preview_image) {
        s.push_str(&format!("new image: {}\n", clean(&n.display().to_string())));
    }
    // the images a CI page can show: the new image (its PNG preview for an EXR) and the diff
    let shown = c.preview_image.as_ref().or(c.new_image.as_ref());
    for p in shown.into_iter().chain(c.diff_image.iter()) {
        s.push_str(&format!(
            "[[ATTACHMENT|{}]]\n",
            clean(&p.display().to_string())
        ));
    }
    for p in &c.blessed {
        s.push_str(&format!("blessed: {}\n", clean(&p.display().to_string())));
    }
    s
}

/// The JUnit XML document.
pub fn xml(r: &SuiteResult) -> String {
    let failures = r
        .cases
        .iter()
        .filter(|c| c.status.is_failure() && c.status != Status::Error)
        .count();
    let errors = r.cases.iter().filter(|c| c.status == Status::Error).count();
    let (tests, failures, errors) = (
        r.cases.len().to_string(),
        failures.to_string(),
        errors.to_string(),
    );
    let time = format!("{:.3}", r.seconds);
    let name = clean(&r.name);
    let mut w = Writer::new_with_indent(Vec::new(), b' ', 2);
    let mut ev = |e: Event| {
        w.write_event(e).expect("writing XML to memory cannot fail");
    };
    ev(Event::Decl(BytesDecl::new("1.0", Some("UTF-8"), None)));
    let mut root = BytesStart::new("testsuites");
    root.extend_attributes([
        ("name", name.as_str()),
        ("tests", tests.as_str()),
        ("failures", failures.as_str()),
        ("errors", errors.as_str()),
        ("time", time.as_str()),
    ]);
    ev(Event::Start(root));
    let mut suite = BytesStart::new("testsuite");
    suite.extend_attributes([
        ("name", name.as_str()),
        ("tests", tests.as_str()),
        ("failures", failures.as_str()),
        ("errors", errors.as_str()),
        ("skipped", "0"),
        ("time", time.as_str()),
    ]);
    let file = clean(&r.path.display().to_string());
    suite.push_attribute(("file", file.as_str()));
    ev(Event::Start(suite));
    for c in &r.cases {
        let mut tc = BytesStart::new("testcase");
        let cname = clean(&c.name);
        let ctime = format!("{:.3}", c.seconds);
        tc.extend_attributes([
            ("name", cname.as_str()),
            ("classname", name.as_str()),
            ("time", ctime.as_str()),
        ]);
        ev(Event::Start(tc));
        if c.status.is_failure() {
            let tag = if c.status == Status::Error {
                "error"
            } else {
                "failure"
            };
            let mut f = BytesStart::new(tag);
            let msg = clean(&c.message);
            f.extend_attributes([("message", msg.as_str()), ("type", c.status.name())]);
            ev(Event::Start(f));
            ev(Event::Text(BytesText::new(&msg)));
            ev(Event::End(BytesEnd::new(tag)));
        }
        ev(Event::Start(BytesStart::new("system-out")));
        ev(Event::Text(BytesText::new(&system_out(c))));
        ev(Event::End(BytesEnd::new("system-out")));
        ev(Event::End(BytesEnd::new("testcase")));
    }
    if !r.unused_goldens.is_empty() {
        let mut s = String::new();
        for (case, g) in &r.unused_goldens {
            s.push_str(&format!(
                "unused golden ({}): {}\n",
                clean(case),
                clean(&g.display().to_string())
            ));
        }
        ev(Event::Start(BytesStart::new("system-out")));
        ev(Event::Text(BytesText::new(&s)));
        ev(Event::End(BytesEnd::new("system-out")));
    }
    ev(Event::End(BytesEnd::new("testsuite")));
    ev(Event::End(BytesEnd::new("testsuites")));
    let mut out = String::from_utf8(w.into_inner()).expect("XML written from str is UTF-8");
    out.push('\n');
    out
}
