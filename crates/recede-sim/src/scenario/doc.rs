//! A TOML document with the position of every key, from toml's span API
//! ([`toml::de::DeTable`], [`toml::de::Error::span`]): the one place where
//! scenario and study files are parsed, and where every error gets its
//! `file:line: key` position (inline tables, dotted keys and arrays of tables
//! included).

use crate::error::{Result, SimError};
use serde::de::DeserializeOwned;
use std::ops::Range;
use std::path::{Path, PathBuf};
use toml::de::{DeTable, DeValue};
use toml::Spanned;

/// A parsed document: the text, its file name and the spanned table.
pub struct Doc<'a> {
    path: PathBuf,
    src: &'a str,
    root: Spanned<DeTable<'a>>,
}

/// One step of a key path: a table key or an array index.
#[derive(Debug, Clone, PartialEq)]
enum Step<'k> {
    Key(&'k str),
    Index(usize),
}

/// Splits `controller.constraints.u_max` or `plant.rhs[1]` into steps.
fn steps(key: &str) -> Vec<Step<'_>> {
    let mut out = Vec::new();
    for part in key.split('.').filter(|p| !p.is_empty()) {
        let (name, mut rest) = match part.find('[') {
            Some(i) => (&part[..i], &part[i..]),
            None => (part, ""),
        };
        if !name.is_empty() {
            out.push(Step::Key(name));
        }
        while let Some(r) = rest.strip_prefix('[') {
            let end = r.find(']').unwrap_or(r.len());
            if let Ok(i) = r[..end].parse() {
                out.push(Step::Index(i));
            }
            rest = r.get(end + 1..).unwrap_or("");
        }
    }
    out
}

impl<'a> Doc<'a> {
    /// Parses `src` (the text of `path`).
    ///
    /// # Errors
    /// [`SimError::Scenario`] for a TOML syntax error, at its line.
    pub fn parse(src: &'a str, path: &Path) -> Result<Self> {
        match DeTable::parse(src) {
            Ok(root) => Ok(Doc {
                path: path.to_path_buf(),
                src,
                root,
            }),
            Err(e) => {
                let line = e.span().map_or(1, |s| line_at(src, s.start));
                Err(SimError::Scenario {
                    path: path.to_path_buf(),
                    line,
                    key: String::new(),
                    reason: e.message().trim().to_string(),
                })
            }
        }
    }

    /// The file name used in errors.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The text.
    pub fn src(&self) -> &'a str {
        self.src
    }

    /// Deserialises the whole document into `T`.
    ///
    /// # Errors
    /// [`SimError::Scenario`] at the line and key toml reports (refined by
    /// [`Doc::error_from`]).
    pub fn deserialize<T: DeserializeOwned>(&self) -> Result<T> {
        toml::from_str(self.src).map_err(|e| self.error_from(&e, ""))
    }

    /// Deserialises the whole document without the top-level keys `without`.
    ///
    /// # Errors
    /// The toml error (positions in the whole text).
    pub fn deserialize_root<T: DeserializeOwned>(
        &self,
        without: &[&str],
    ) -> std::result::Result<T, toml::de::Error> {
        let mut t = self.root.get_ref().clone();
        for k in without {
            t.remove(*k);
        }
        T::deserialize(toml::de::Deserializer::from(Spanned::new(
            self.root.span(),
            t,
        )))
    }

    /// Deserialises the table (or value) at `key` into `T`, with the
    /// positions of the whole document. `None` if there is no such key.
    pub fn deserialize_at<T: DeserializeOwned>(
        &self,
        key: &str,
        without: &[&str],
    ) -> Option<std::result::Result<T, toml::de::Error>> {
        let v = self.value(key)?;
        let span = v.span();
        match v.get_ref() {
            DeValue::Table(t) => {
                let mut t = t.clone();
                for k in without {
                    t.remove(*k);
                }
                let de = toml::de::Deserializer::from(Spanned::new(span, t));
                Some(T::deserialize(de))
            }
            _ => None,
        }
    }

    /// A toml error as a scenario error; the key is the deepest key whose
    /// entry contains the error's position (`prefix` is prepended when the
    /// error came from a sub-table deserialisation).
    pub fn error_from(&self, e: &toml::de::Error, _prefix: &str) -> SimError {
        let msg = e.message().trim().to_string();
        let Some(span) = e.span() else {
            return self.error_line(0, String::new(), msg);
        };
        let mut key = self.key_at(span.start);
        // serde names the field in "unknown field `x`" / "missing field `x`"
        // but toml points at the table that holds it: point at the field.
        for pat in ["unknown field `", "missing field `", "duplicate field `"] {
            if let Some(rest) = msg.strip_prefix(pat) {
                if let Some(field) = rest.split('`').next() {
                    let child = if key.is_empty() {
                        field.to_string()
                    } else {
                        format!("{key}.{field}")
                    };
                    if self.value(&child).is_some() || pat.starts_with("missing") {
                        key = child;
                    }
                }
            }
        }
        let line = match self.key_span(&key) {
            Some(s) => line_at(self.src, s.start),
            None => line_at(self.src, span.start),
        };
        self.error_line(line, key, msg)
    }

    /// An error at `key` (its line, or that of the nearest enclosing table
    /// that exists; 0 if none does).
    pub fn error(&self, key: &str, reason: impl Into<String>) -> SimError {
        self.error_line(self.line_of(key), key.to_string(), reason.into())
    }

    fn error_line(&self, line: usize, key: String, reason: String) -> SimError {
        SimError::Scenario {
            path: self.path.clone(),
            line,
            key,
            reason,
        }
    }

    /// Whether `key` is set.
    pub fn has(&self, key: &str) -> bool {
        self.value(key).is_some()
    }

    /// The string at `key`, if it is one.
    pub fn str_at(&self, key: &str) -> Option<&str> {
        self.value(key)?.get_ref().as_str()
    }

    /// The top-level keys.
    pub fn top_keys(&self) -> Vec<String> {
        self.root
            .get_ref()
            .iter()
            .map(|(k, _)| k.get_ref().to_string())
            .collect()
    }

    /// The 1-based line of `key` (of the key itself, `name = ...` or the
    /// `[table]` header), or of the nearest enclosing key; 0 if none exists.
    pub fn line_of(&self, key: &str) -> usize {
        let mut k = key.to_string();
        loop {
            if let Some(s) = self.key_span(&k) {
                return line_at(self.src, s.start);
            }
            match k.rfind(['.', '[']) {
                Some(i) => k.truncate(i),
                None => return 0,
            }
        }
    }

    fn value(&self, key: &str) -> Option<&Spanned<DeValue<'a>>> {
        self.walk(key).map(|(_, v)| v)
    }

    /// The span of the key (or, for an array element, of the element).
    fn key_span(&self, key: &str) -> Option<Range<usize>> {
        self.walk(key).map(|(k, _)| k)
    }

    fn walk(&self, key: &str) -> Option<(Range<usize>, &Spanned<DeValue<'a>>)> {
        let mut table: Option<&DeTable<'a>> = Some(self.root.get_ref());
        let mut array: Option<&[Spanned<DeValue<'a>>]> = None;
        let mut found: Option<(Range<usize>, &Spanned<DeValue<'a>>)> = None;
        for step in steps(key) {
            let (kspan, v) = match step {
                Step::Key(name) => {
                    let (k, v) = table?.get_key_value(name)?;
                    (k.span(), v)
                }
                Step::Index(i) => {
                    let el = array?.get(i)?;
                    (el.span(), el)
                }
            };
            table = None;
            array = None;
            match v.get_ref() {
                DeValue::Table(t) => table = Some(t),
                DeValue::Array(a) => array = Some(a),
                _ => {}
            }
            found = Some((kspan, v));
        }
        found
    }

    /// The dotted key (`controller.constraints.u_max`, `plant.rhs[1]`) of the
    /// deepest entry whose key or value contains byte `offset`.
    pub fn key_at(&self, offset: usize) -> String {
        let mut path = String::new();
        descend_table(self.root.get_ref(), offset, &mut path);
        path
    }
}

fn contains(s: &Range<usize>, offset: usize) -> bool {
    s.start <= offset && offset < s.end.max(s.start + 1)
}

/// The entry of `t` that holds `offset`: the last one (by key position)
/// starting at or before it, if it is a table (a `[table]` body has no end
/// in the spans) or if its value reaches `offset`.
fn descend_table(t: &DeTable<'_>, offset: usize, path: &mut String) {
    let best = t
        .iter()
        .filter(|(k, _)| k.span().start <= offset)
        .max_by_key(|(k, _)| k.span().start);
    let Some((k, v)) = best else {
        return;
    };
    let inside = matches!(v.get_ref(), DeValue::Table(_))
        || contains(&k.span(), offset)
        || contains(&v.span(), offset)
        || (offset >= k.span().start && offset < v.span().end);
    if !inside {
        return;
    }
    if !path.is_empty() {
        path.push('.');
    }
    path.push_str(k.get_ref());
    descend_value(v.get_ref(), offset, path);
}

fn descend_value(v: &DeValue<'_>, offset: usize, path: &mut String) {
    match v {
        DeValue::Table(t) => descend_table(t, offset, path),
        DeValue::Array(a) => {
            for (i, el) in a.iter().enumerate() {
                let inside = contains(&el.span(), offset)
                    || (matches!(el.get_ref(), DeValue::Table(_))
                        && el.span().start <= offset
                        && a.get(i + 1).map_or(true, |n| n.span().start > offset));
                if inside {
                    path.push_str(&format!("[{i}]"));
                    descend_value(el.get_ref(), offset, path);
                    return;
                }
            }
        }
        _ => {}
    }
}

/// The 1-based line holding byte `offset` of `src`.
pub fn line_at(src: &str, offset: usize) -> usize {
    let end = offset.min(src.len());
    // `get` returns None for an offset inside a multi-byte character: count
    // the newlines of the bytes then (a newline is never inside a character).
    src.as_bytes()[..end]
        .iter()
        .filter(|&&b| b == b'\n')
        .count()
        + 1
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn positions_of_plain_dotted_inline_and_array_keys() {
        let src = "name = \"x\"\n[plant]\nkind = \"ode\"\nrhs = [\n  \"a\",\n  \"b\",\n]\n\
                   params = { k = 1.0, m = 2.0 }\nsub.deep = 3\n[[runs]]\nt = 1\n[[runs]]\nt = 2\n";
        let doc = Doc::parse(src, Path::new("f.toml")).unwrap();
        assert_eq!(doc.line_of("name"), 1);
        assert_eq!(doc.line_of("plant"), 2);
        assert_eq!(doc.line_of("plant.kind"), 3);
        assert_eq!(doc.line_of("plant.rhs"), 4);
        assert_eq!(doc.line_of("plant.rhs[1]"), 6);
        assert_eq!(doc.line_of("plant.params.m"), 8);
        assert_eq!(doc.line_of("plant.sub.deep"), 9);
        assert_eq!(doc.line_of("runs[1].t"), 13);
        assert_eq!(doc.line_of("plant.missing"), 2);
        assert_eq!(doc.line_of("nothing.at.all"), 0);
        let off = src.find("m = 2.0").unwrap() + 4;
        assert_eq!(doc.key_at(off), "plant.params.m");
        let off = src.find("\"b\"").unwrap();
        assert_eq!(doc.key_at(off), "plant.rhs[1]");
    }
}
