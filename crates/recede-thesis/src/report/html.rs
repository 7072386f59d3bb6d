//! The self-contained HTML page of a report.

use std::fmt::Write as _;

use serde_json::Value;

use super::store::Page;
use super::value_table::{columnar, columns_table, value_html};
use super::{Tolerance, Verdict, VerdictKind};
use recede_sim::numfmt::sig;

/// Significant digits of numbers in the page.
const DIGITS: usize = 4;
/// Lists longer than this are elided in the middle.
const MAX_ITEMS: usize = 12;
/// Shown where there is no value.
const NONE: &str = "\u{2014}";

const CSS: &str = "
body { font-family: system-ui, -apple-system, 'Segoe UI', sans-serif; max-width: 1100px;
       margin: 2em auto; padding: 0 1em; color: #222; line-height: 1.45; }
h1 { font-size: 1.7em; border-bottom: 2px solid #ccc; padding-bottom: .3em; }
h2 { margin-top: 2.2em; border-bottom: 1px solid #ddd; padding-bottom: .2em; }
h2 .id { font-family: ui-monospace, monospace; color: #666; font-size: .8em; }
h2 a.top { float: right; font-size: .6em; font-weight: normal; color: #06c; text-decoration: none; }
ol.toc { columns: 26em 2; column-gap: 2em; list-style: none; padding: 0; margin: 0; }
ol.toc li { display: flex; gap: .5em; align-items: baseline; min-width: 0; break-inside: avoid;
            margin-bottom: .25em; }
ol.toc .n { color: #888; min-width: 1.8em; text-align: right; flex: none; }
ol.toc a { font-family: ui-monospace, monospace; flex: none; }
ol.toc .t { color: #444; overflow-wrap: anywhere; }
table { border-collapse: collapse; margin: 1em 0; font-size: .92em; }
section > table { display: block; max-width: 100%; overflow-x: auto; }
caption { text-align: left; font-weight: 600; padding-bottom: .3em; width: max-content; max-width: 60em; }
th, td { border: 1px solid #ccc; padding: .25em .6em; text-align: left; vertical-align: top; }
th { background: #f3f3f3; }
td.num { font-family: ui-monospace, monospace; }
table.val td.num { white-space: nowrap; }
table.val { margin: 0; font-size: 1em; }
table.val th { font-weight: normal; color: #555; font-family: system-ui, sans-serif; font-size: .85em; }
table.val th, table.val td { padding: .1em .45em; }
td.reason { color: #555; font-size: .9em; max-width: 26em; }
.v { display: inline-block; padding: .05em .5em; border-radius: .8em; font-size: .9em;
     white-space: nowrap; border: 1px solid; }
.v.reproduced { background: #d4edda; color: #155724; border-color: #a3d3ae; }
.v.differs { background: #f8d7da; color: #721c24; border-color: #e6a4ab; }
.v.not_reproducible { background: #fff3cd; color: #6b5000; border-color: #e8d08a; }
.v.beyond_thesis { background: #d9e8f6; color: #0c3c60; border-color: #a9c8e6; }
.v.none { background: #eee; color: #555; border-color: #ccc; }
.dist { color: #555; font-size: .85em; white-space: nowrap; }
.counts .v { font-size: 1em; margin-right: .5em; }
.thesis-says { border-left: 3px solid #bbb; padding-left: .8em; color: #444; }
figure { margin: 1.5em 0; }
figure img { max-width: 100%; height: auto; border: 1px solid #eee; }
figcaption { color: #555; font-size: .9em; }
.notes li { margin: .3em 0; }
";

/// Escapes text for HTML content and attribute values.
pub(super) fn escape(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    for c in text.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&#39;"),
            c => out.push(c),
        }
    }
    out
}

/// Whether the values under `key` are complex numbers (`[re, im]` pairs).
pub(super) fn is_complex_key(key: &str) -> bool {
    let k = key.to_ascii_lowercase();
    ["pole", "eig", "zeros", "complex"]
        .iter()
        .any(|w| k.contains(w))
}

fn complex_pair(v: &Value) -> Option<(f64, f64)> {
    match v.as_array()?.as_slice() {
        [re, im] => Some((re.as_f64()?, im.as_f64()?)),
        _ => None,
    }
}

/// `a+bi`, `a-bi`, or `a` when the imaginary part is zero.
fn complex_text(re: f64, im: f64) -> String {
    if im == 0.0 {
        sig(re, DIGITS)
    } else if im < 0.0 {
        format!("{}-{}i", sig(re, DIGITS), sig(-im, DIGITS))
    } else {
        format!("{}+{}i", sig(re, DIGITS), sig(im, DIGITS))
    }
}

/// A compact, plain-text rendering of a JSON value (not yet escaped).
pub(super) fn value_text(v: &Value, complex: bool) -> String {
    match v {
        Value::Null => "n/a".into(),
        Value::Bool(b) => b.to_string(),
        Value::Number(n) => match (n.as_i64(), n.as_u64(), n.as_f64()) {
            (Some(i), _, _) => i.to_string(),
            (_, Some(u), _) => u.to_string(),
            (_, _, Some(f)) => sig(f, DIGITS),
            _ => n.to_string(),
        },
        Value::String(s) => s.clone(),
        Value::Array(items) => {
            if complex {
                if let Some((re, im)) = complex_pair(v) {
                    return complex_text(re, im);
                }
            }
            let text = |x: &Value| value_text(x, complex);
            if items.len() > MAX_ITEMS {
                let head: Vec<String> = items[..MAX_ITEMS - 2].iter().map(text).collect();
                let tail: Vec<String> = items[items.len() - 2..].iter().map(text).collect();
                format!(
                    "[{}, \u{2026}, {}] ({} items)",
                    head.join(", "),
                    tail.join(", "),
                    items.len()
                )
            } else {
                let all: Vec<String> = items.iter().map(text).collect();
                format!("[{}]", all.join(", "))
            }
        }
        Value::Object(m) => {
            let all: Vec<String> = m
                .iter()
                .map(|(k, x)| format!("{k}: {}", value_text(x, complex || is_complex_key(k))))
                .collect();
            format!("{{{}}}", all.join(", "))
        }
    }
}

/// The verdict badge, with the measured distance beside it.
fn badge(v: &Verdict) -> String {
    let k = v.verdict;
    let dist = distance_text(v);
    if dist.is_empty() {
        format!("<span class=\"v {}\">{}</span>", k.key(), k.text())
    } else {
        format!(
            "<span class=\"v {}\">{}</span> <span class=\"dist\">{}</span>",
            k.key(),
            k.text(),
            escape(&dist)
        )
    }
}

/// The measured distance in the tolerance's terms, e.g. `by 0.0145`,
/// `6.6 %`, `1 of 2 steps`; empty when nothing was measured.
pub(super) fn distance_text(v: &Verdict) -> String {
    let Some(d) = v.distance else {
        return String::new();
    };
    match v.tolerance {
        Tolerance::Absolute { .. } | Tolerance::NotComparable => {
            format!("|\u{394}| = {}", sig(d, 3))
        }
        Tolerance::Relative { .. } => format!("|\u{394}| = {} %", sig(100.0 * d, 3)),
        Tolerance::Trend => {
            let steps = count_values(&v.ours).saturating_sub(1);
            format!("{} of {steps} steps disagree", d as usize)
        }
        Tolerance::Beyond => String::new(),
    }
}

/// The number of scalar entries of a value (a list's length, or 1).
fn count_values(v: &Value) -> usize {
    match v {
        Value::Array(a) => a.len(),
        _ => 1,
    }
}

/// Whether a verdict's value is a list to be shown element by element.
fn is_list(v: &Value, complex: bool) -> bool {
    matches!(v, Value::Array(a) if !(complex && a.len() == 2 && a.iter().all(Value::is_number)))
}

/// The two sides of a verdict: one cell each for scalars, or one cell
/// spanning both with a table of thesis and recede under the element labels.
fn sides(out: &mut String, key: &str, v: &Verdict) {
    let complex = is_complex_key(key);
    let list = is_list(&v.ours, complex);
    if !list {
        let thesis = if v.thesis.is_null() {
            NONE.to_string()
        } else {
            value_html(&v.thesis, complex)
        };
        let _ = write!(
            out,
            "<td class=\"num\">{thesis}</td><td class=\"num\">{}</td>",
            value_html(&v.ours, complex)
        );
        return;
    }
    let ours: &[Value] = v.ours.as_array().map_or(&[], Vec::as_slice);
    let n = ours.len();
    let labels: Vec<String> = if v.labels.len() == n {
        v.labels.clone()
    } else {
        (0..n).map(|i| i.to_string()).collect()
    };
    out.push_str("<td colspan=\"2\"><table class=\"val\"><tbody><tr><th></th>");
    for l in &labels {
        let _ = write!(out, "<th>{}</th>", escape(l));
    }
    out.push_str("</tr><tr><th>thesis</th>");
    match &v.thesis {
        Value::Array(t) if t.len() == n => {
            for x in t {
                let _ = write!(out, "<td class=\"num\">{}</td>", value_html(x, complex));
            }
        }
        Value::Null => {
            let _ = write!(out, "<td colspan=\"{n}\">{NONE}</td>");
        }
        other => {
            let _ = write!(
                out,
                "<td colspan=\"{n}\">{}</td>",
                escape(&value_text(other, complex))
            );
        }
    }
    out.push_str("</tr><tr><th>recede</th>");
    for x in ours {
        let _ = write!(out, "<td class=\"num\">{}</td>", value_html(x, complex));
    }
    out.push_str("</tr></tbody></table></td>");
}

fn verdict_table(out: &mut String, page: &Page) {
    if page.verdicts.is_empty() {
        out.push_str(
            "<p><span class=\"v none\">no verdict</span> This experiment declares no comparison.</p>\n",
        );
        return;
    }
    out.push_str(
        "<table class=\"verdicts\"><caption>Verdicts</caption>\n<thead><tr><th>quantity</th>\
         <th>thesis</th><th>recede</th><th>tolerance</th><th>verdict</th><th>reason</th></tr></thead><tbody>\n",
    );
    for (key, v) in &page.verdicts {
        let _ = write!(out, "<tr><td>{}</td>", escape(key));
        sides(out, key, v);
        let _ = writeln!(
            out,
            "<td>{}</td><td>{}</td><td class=\"reason\">{}</td></tr>",
            escape(&v.tolerance.text()),
            badge(v),
            escape(&v.reason)
        );
    }
    out.push_str("</tbody></table>\n");
}

/// Our values, key by key, as tables of numbers; lists of one length (at
/// least two of them) side by side in one table, a column per key.
fn values_table(out: &mut String, page: &Page) {
    key_value_table(out, "Values (as in results.json)", &page.values);
}

/// A map of values as a table (see [`values_table`]).
fn key_value_table(out: &mut String, caption: &str, values: &serde_json::Map<String, Value>) {
    if values.is_empty() {
        return;
    }
    let complex = |k: &str| is_complex_key(k);
    let list_len = |k: &str, v: &Value| columnar(std::iter::once(v), complex(k));
    let mut lengths: Vec<usize> = Vec::new();
    for (k, v) in values {
        if let Some(n) = list_len(k, v) {
            let same = values
                .iter()
                .filter(|(k2, v2)| list_len(k2, v2) == Some(n))
                .count();
            if same >= 2 && !lengths.contains(&n) {
                lengths.push(n);
            }
        }
    }
    let _ = writeln!(
        out,
        "<table class=\"values\"><caption>{}</caption>\n<tbody>",
        escape(caption)
    );
    for n in &lengths {
        let cols: Vec<(&str, &Value)> = values
            .iter()
            .filter(|(k, v)| list_len(k, v) == Some(*n))
            .map(|(k, v)| (k.as_str(), v))
            .collect();
        let mut cell = String::new();
        columns_table(&mut cell, &cols, false);
        let _ = writeln!(
            out,
            "<tr><th>lists of {n}</th><td class=\"num\">{cell}</td></tr>"
        );
    }
    for (k, v) in values {
        if list_len(k, v).is_some_and(|n| lengths.contains(&n)) {
            continue;
        }
        let _ = writeln!(
            out,
            "<tr><th><code>{}</code></th><td class=\"num\">{}</td></tr>",
            escape(k),
            value_html(v, complex(k))
        );
    }
    out.push_str("</tbody></table>\n");
}

/// The thesis's statements (text under a thesis key), and thesis numbers
/// that no verdict compares.
fn thesis_extra(out: &mut String, page: &Page) {
    let compared = |v: &Value| page.verdicts.iter().any(|(_, d)| d.thesis == *v);
    let mut loose = Vec::new();
    for (k, v) in &page.thesis {
        match v {
            Value::String(text) => {
                let _ = writeln!(
                    out,
                    "<p class=\"thesis-says\"><b>The thesis:</b> {}</p>",
                    escape(text)
                );
            }
            v if !compared(v) => loose.push((k, v)),
            _ => {}
        }
    }
    let loose: serde_json::Map<String, Value> = loose
        .into_iter()
        .map(|(k, v)| (k.clone(), v.clone()))
        .collect();
    key_value_table(out, "Thesis values without a verdict", &loose);
}

fn section(out: &mut String, page: &Page) {
    let id = escape(&page.id);
    let _ = writeln!(
        out,
        "<section id=\"{id}\">\n<h2><span class=\"id\">{id}</span> {} \
         <a class=\"top\" href=\"#top\">\u{2191} top</a></h2>",
        escape(&page.title)
    );
    verdict_table(out, page);
    if !page.summary.is_empty() {
        let _ = writeln!(out, "<p>{}</p>", escape(&page.summary));
    }
    thesis_extra(out, page);
    values_table(out, page);
    for t in &page.tables {
        out.push_str("<table>");
        if !t.caption.is_empty() {
            let _ = write!(out, "<caption>{}</caption>", escape(&t.caption));
        }
        out.push_str("\n<thead><tr>");
        for h in &t.header {
            let _ = write!(out, "<th>{}</th>", escape(h));
        }
        out.push_str("</tr></thead><tbody>\n");
        let width = t.header.len();
        for row in &t.rows {
            out.push_str("<tr>");
            for c in row {
                let _ = write!(out, "<td>{}</td>", escape(c));
            }
            // Short rows are padded so that their cells stay under their headings.
            for _ in row.len()..width {
                let _ = write!(out, "<td>{NONE}</td>");
            }
            out.push_str("</tr>\n");
        }
        out.push_str("</tbody></table>\n");
    }
    for f in &page.figures {
        let _ = writeln!(
            out,
            "<figure><img src=\"{name}.svg\" alt=\"{title}\"><figcaption>{title}</figcaption></figure>",
            name = escape(&f.name),
            title = escape(&f.title)
        );
    }
    if !page.notes.is_empty() {
        out.push_str("<h3>Notes</h3>\n<ul class=\"notes\">\n");
        for n in &page.notes {
            let _ = writeln!(out, "<li>{}</li>", escape(n));
        }
        out.push_str("</ul>\n");
    }
    out.push_str("</section>\n");
}

/// Counts of each verdict over all pages, and the number of pages without
/// any verdict.
pub(super) fn counts(pages: &[Page]) -> ([usize; 4], usize) {
    let mut c = [0usize; 4];
    for p in pages {
        for (_, v) in &p.verdicts {
            if let Some(i) = VerdictKind::ALL.iter().position(|k| *k == v.verdict) {
                c[i] += 1;
            }
        }
    }
    (c, pages.iter().filter(|p| p.verdicts.is_empty()).count())
}

fn summary(out: &mut String, pages: &[Page]) {
    let (c, without) = counts(pages);
    let total: usize = c.iter().sum();
    out.push_str("<section id=\"summary\">\n<h2>Summary</h2>\n<p class=\"counts\">");
    for (k, n) in VerdictKind::ALL.iter().zip(c) {
        let _ = write!(
            out,
            "<span class=\"v {}\" data-verdict=\"{}\">{}: <b>{n}</b></span>",
            k.key(),
            k.key(),
            k.text()
        );
    }
    if without > 0 {
        let _ = write!(
            out,
            "<span class=\"v none\" data-verdict=\"none\">experiments without a verdict: <b>{without}</b></span>"
        );
    }
    let _ = writeln!(
        out,
        "</p>\n<p>{total} compared values in {} experiments. A verdict is computed from our value, the \
         thesis value and the tolerance declared with its reason: <em>reproduced</em> within the \
         tolerance, <em>differs</em> beyond it (by the distance shown), <em>not reproducible</em> \
         where the thesis value is not comparable (the reason says why), <em>beyond the thesis</em> \
         where the thesis has nothing to compare.</p>",
        pages.len()
    );
    out.push_str(
        "<table class=\"summary\"><thead><tr><th>experiment</th><th>quantity</th><th>verdict</th>\
         <th>tolerance</th></tr></thead><tbody>\n",
    );
    for p in pages {
        let id = escape(&p.id);
        if p.verdicts.is_empty() {
            let _ = writeln!(
                out,
                "<tr><td><a href=\"#{id}\">{id}</a></td><td>{NONE}</td>\
                 <td><span class=\"v none\">no verdict</span></td><td></td></tr>"
            );
        }
        for (key, v) in &p.verdicts {
            let _ = writeln!(
                out,
                "<tr><td><a href=\"#{id}\">{id}</a></td><td>{}</td><td title=\"{}\">{}</td><td>{}</td></tr>",
                escape(key),
                escape(&v.reason),
                badge(v),
                escape(&v.tolerance.text())
            );
        }
    }
    out.push_str("</tbody></table>\n</section>\n");
}

/// The whole page.
pub(super) fn render(pages: &[Page]) -> String {
    let mut out = String::new();
    out.push_str(
        "<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n\
         <meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">\n\
         <title>recede: reproduction report</title>\n<style>",
    );
    out.push_str(CSS);
    out.push_str(
        "</style>\n</head>\n<body>\n<h1 id=\"top\">recede: reproduction of Alaniz (2004)</h1>\n",
    );
    let _ = writeln!(
        out,
        "<p>{} experiments. Each section starts with its verdicts against the thesis; \
         machine-readable values and verdicts are in <a href=\"results.json\">results.json</a>.</p>",
        pages.len()
    );
    out.push_str("<nav id=\"contents\"><h2>Contents</h2>\n<ol class=\"toc\">\n");
    let _ = writeln!(
        out,
        "<li><span class=\"n\"></span><a href=\"#summary\">summary</a> <span class=\"t\">verdicts of every experiment</span></li>"
    );
    for (i, p) in pages.iter().enumerate() {
        let _ = writeln!(
            out,
            "<li><span class=\"n\">{}.</span><a href=\"#{id}\">{id}</a> <span class=\"t\">{}</span></li>",
            i + 1,
            escape(&p.title),
            id = escape(&p.id)
        );
    }
    out.push_str("</ol>\n</nav>\n");
    summary(&mut out, pages);
    for p in pages {
        section(&mut out, p);
    }
    out.push_str("</body>\n</html>\n");
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    #[test]
    fn values_are_compact() {
        assert_eq!(value_text(&json!(3), false), "3");
        assert_eq!(value_text(&json!(0.123456), false), "0.1235");
        assert_eq!(value_text(&json!(null), false), "n/a");
        assert_eq!(
            value_text(&json!([[1.0, 2.5], [3.0, 4.0]]), false),
            "[[1, 2.5], [3, 4]]"
        );
        let long: Vec<f64> = (0..20).map(f64::from).collect();
        let text = value_text(&json!(long), false);
        assert!(
            text.starts_with("[0, 1,") && text.ends_with("18, 19] (20 items)"),
            "{text}"
        );
    }

    #[test]
    fn complex_pairs_under_complex_keys() {
        let poles = json!([[-0.5, 0.866], [-0.5, -0.866], [-2.0, 0.0]]);
        assert_eq!(
            value_text(&poles, is_complex_key("closed_loop_poles")),
            "[-0.5+0.866i, -0.5-0.866i, -2]"
        );
        assert_eq!(
            value_text(&json!([1.0, 2.0]), is_complex_key("gain")),
            "[1, 2]"
        );
    }

    #[test]
    fn escapes_markup() {
        assert_eq!(escape("a<b & \"c\""), "a&lt;b &amp; &quot;c&quot;");
    }
}
