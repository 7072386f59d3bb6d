//! JSON values as HTML tables of numbers, never as `{key: [...]}` dumps.
//!
//! A number is a cell; a list of numbers is a row of cells under their
//! indices (wrapped every [`ROW`] entries); a list of lists is a matrix; an
//! object is a two-column table of its keys and values (recursively).
//! Complex pairs `[re, im]` under complex keys are written `a+bi`.

use std::fmt::Write as _;

use serde_json::Value;

use super::html::{escape, is_complex_key, value_text};

/// Entries per row of a long list.
const ROW: usize = 10;

/// Whether `v` is a scalar (or a complex pair, when `complex`).
fn is_scalar(v: &Value, complex: bool) -> bool {
    match v {
        Value::Array(a) => complex && a.len() == 2 && a.iter().all(Value::is_number),
        Value::Object(_) => false,
        _ => true,
    }
}

/// One value as HTML: text for a scalar, a nested table otherwise.
pub(super) fn value_html(v: &Value, complex: bool) -> String {
    if is_scalar(v, complex) {
        return escape(&value_text(v, complex));
    }
    let mut out = String::new();
    match v {
        Value::Array(items) if items.iter().all(|x| is_scalar(x, complex)) => {
            list_table(&mut out, items, complex, &[]);
        }
        Value::Array(items) => {
            out.push_str("<table class=\"val\"><tbody>");
            for (i, x) in items.iter().enumerate() {
                let _ = write!(
                    out,
                    "<tr><th>{i}</th><td class=\"num\">{}</td></tr>",
                    value_html(x, complex)
                );
            }
            out.push_str("</tbody></table>");
        }
        Value::Object(m) if columnar(m.values(), complex).is_some() => {
            let cols: Vec<(&str, &Value)> = m.iter().map(|(k, v)| (k.as_str(), v)).collect();
            columns_table(&mut out, &cols, complex);
        }
        Value::Object(m) => {
            out.push_str("<table class=\"val\"><tbody>");
            for (k, x) in m {
                let _ = write!(
                    out,
                    "<tr><th>{}</th><td class=\"num\">{}</td></tr>",
                    escape(k),
                    value_html(x, complex || is_complex_key(k))
                );
            }
            out.push_str("</tbody></table>");
        }
        _ => out.push_str(&escape(&value_text(v, complex))),
    }
    out
}

/// The common length (at least 2) of values that are all lists of scalars,
/// or `None`.
pub(super) fn columnar<'a>(
    values: impl Iterator<Item = &'a Value>,
    complex: bool,
) -> Option<usize> {
    let mut n = None;
    for v in values {
        let a = v.as_array()?;
        if !a.iter().all(|x| is_scalar(x, complex))
            || a.len() < 2
            || n.is_some_and(|n| n != a.len())
        {
            return None;
        }
        n = Some(a.len());
    }
    n
}

/// Lists of one length side by side: a column per key, a row per index.
pub(super) fn columns_table(out: &mut String, cols: &[(&str, &Value)], complex: bool) {
    out.push_str("<table class=\"val\"><thead><tr><th></th>");
    for (k, _) in cols {
        let _ = write!(out, "<th><code>{}</code></th>", escape(k));
    }
    out.push_str("</tr></thead><tbody>");
    let n = cols
        .first()
        .and_then(|(_, v)| v.as_array())
        .map_or(0, Vec::len);
    for i in 0..n {
        let _ = write!(out, "<tr><th>{i}</th>");
        for (k, v) in cols {
            let x = v.get(i).unwrap_or(&Value::Null);
            let _ = write!(
                out,
                "<td class=\"num\">{}</td>",
                escape(&value_text(x, complex || is_complex_key(k)))
            );
        }
        out.push_str("</tr>");
    }
    out.push_str("</tbody></table>");
}

/// A list of scalars as rows of at most [`ROW`] cells under their labels
/// (the indices when `labels` is empty).
pub(super) fn list_table(out: &mut String, items: &[Value], complex: bool, labels: &[String]) {
    out.push_str("<table class=\"val\"><tbody>");
    for (c, chunk) in items.chunks(ROW).enumerate() {
        out.push_str("<tr>");
        for i in 0..chunk.len() {
            let k = c * ROW + i;
            let label = labels.get(k).cloned().unwrap_or_else(|| k.to_string());
            let _ = write!(out, "<th>{}</th>", escape(&label));
        }
        out.push_str("</tr><tr>");
        for x in chunk {
            let _ = write!(
                out,
                "<td class=\"num\">{}</td>",
                escape(&value_text(x, complex))
            );
        }
        out.push_str("</tr>");
    }
    out.push_str("</tbody></table>");
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    #[test]
    fn objects_and_lists_become_tables() {
        let v = json!({"failures": [0, 1], "max_s": [0.5, null]});
        let html = value_html(&v, false);
        assert!(!html.contains('{') && !html.contains('['), "{html}");
        assert!(
            html.contains("<th><code>failures</code></th>")
                && html.contains("<td class=\"num\">n/a</td>")
        );
        let long: Vec<f64> = (0..25).map(f64::from).collect();
        let html = value_html(&json!(long), false);
        assert_eq!(
            html.matches("<tr>").count(),
            6,
            "25 entries in 3 rows of labels + values"
        );
        assert_eq!(value_html(&json!(2.5), false), "2.5");
        assert_eq!(value_html(&json!([-0.5, 0.25]), true), "-0.5+0.25i");
    }
}
