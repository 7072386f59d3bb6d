//! The self-contained HTML page of a report.

use std::fmt::Write as _;

use serde_json::Value;

use super::store::Page;
use recede_sim::numfmt::sig;

/// Significant digits of numbers in the page.
const DIGITS: usize = 4;
/// Lists longer than this are elided in the middle.
const MAX_ITEMS: usize = 12;
/// Shown where there is no value.
const NONE: &str = "\u{2014}";

const CSS: &str = "
body { font-family: system-ui, -apple-system, 'Segoe UI', sans-serif; max-width: 1000px;
       margin: 2em auto; padding: 0 1em; color: #222; line-height: 1.45; }
h1 { font-size: 1.7em; border-bottom: 2px solid #ccc; padding-bottom: .3em; }
h2 { margin-top: 2.2em; border-bottom: 1px solid #ddd; padding-bottom: .2em; }
h2 .id { font-family: ui-monospace, monospace; color: #666; font-size: .8em; }
nav ol { columns: 2; }
table { border-collapse: collapse; margin: 1em 0; font-size: .92em; }
caption { text-align: left; font-weight: 600; padding-bottom: .3em; }
th, td { border: 1px solid #ccc; padding: .25em .6em; text-align: left; vertical-align: top; }
th { background: #f3f3f3; }
td.num { font-family: ui-monospace, monospace; }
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
fn is_complex_key(key: &str) -> bool {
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

fn cell(v: Option<&Value>, key: &str) -> String {
    v.map_or_else(
        || NONE.to_string(),
        |v| escape(&value_text(v, is_complex_key(key))),
    )
}

fn comparison(out: &mut String, page: &Page) {
    if page.values.is_empty() && page.thesis.is_empty() {
        return;
    }
    out.push_str(
        "<table class=\"cmp\"><caption>Comparison with the thesis</caption>\n\
         <thead><tr><th>quantity</th><th>recede</th><th>thesis</th></tr></thead><tbody>\n",
    );
    let thesis_only = page.thesis.keys().filter(|k| !page.values.contains_key(*k));
    for key in page.values.keys().chain(thesis_only) {
        let _ = writeln!(
            out,
            "<tr><td>{}</td><td class=\"num\">{}</td><td class=\"num\">{}</td></tr>",
            escape(key),
            cell(page.values.get(key), key),
            cell(page.thesis.get(key), key),
        );
    }
    out.push_str("</tbody></table>\n");
}

fn section(out: &mut String, page: &Page) {
    let id = escape(&page.id);
    let _ = writeln!(
        out,
        "<section id=\"{id}\">\n<h2><span class=\"id\">{id}</span> {}</h2>",
        escape(&page.title)
    );
    if !page.summary.is_empty() {
        let _ = writeln!(out, "<p>{}</p>", escape(&page.summary));
    }
    comparison(out, page);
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
        for row in &t.rows {
            out.push_str("<tr>");
            for c in row {
                let _ = write!(out, "<td>{}</td>", escape(c));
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

/// The whole page.
pub(super) fn render(pages: &[Page]) -> String {
    let mut out = String::new();
    out.push_str(
        "<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n\
         <meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">\n\
         <title>recede: reproduction report</title>\n<style>",
    );
    out.push_str(CSS);
    out.push_str("</style>\n</head>\n<body>\n<h1>recede: reproduction of Alaniz (2004)</h1>\n");
    let _ = writeln!(
        out,
        "<p>{} experiments. Each section compares our numbers with the thesis; \
         machine-readable values are in <a href=\"results.json\">results.json</a>.</p>",
        pages.len()
    );
    out.push_str("<nav><h2>Contents</h2>\n<ol>\n");
    for p in pages {
        let _ = writeln!(
            out,
            "<li><a href=\"#{id}\">{id}</a> {}</li>",
            escape(&p.title),
            id = escape(&p.id)
        );
    }
    out.push_str("</ol>\n</nav>\n");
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
            cell(Some(&poles), "closed_loop_poles"),
            "[-0.5+0.866i, -0.5-0.866i, -2]"
        );
        assert_eq!(cell(Some(&json!([1.0, 2.0])), "gain"), "[1, 2]");
        assert_eq!(cell(None, "gain"), NONE);
    }

    #[test]
    fn escapes_markup() {
        assert_eq!(escape("a<b & \"c\""), "a&lt;b &amp; &quot;c&quot;");
    }
}
