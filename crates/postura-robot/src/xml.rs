//! A flat, non-recursive XML tag scanner: start, end and empty-element tags with their
//! attributes, skipping comments, processing instructions, DOCTYPE and CDATA.
//!
//! It serves the SRDF reader and the checks that run before the URDF is handed to the
//! recursive parser: the nesting depth (a deeply nested document would overflow the
//! stack of a recursive parser) and the elements that the URDF specification requires.
//! Each tag carries the line it starts on, so messages can point into the file.

/// Deepest element nesting accepted in a URDF or SRDF. Real files nest about six levels
/// (`robot/link/collision/geometry/mesh`, Gazebo plugins a few more).
pub const MAX_DEPTH: usize = 200;

/// One tag of the document.
#[derive(Debug)]
pub(crate) struct Tag<'a> {
    /// Element name.
    pub name: &'a str,
    /// `</name>`.
    pub closing: bool,
    /// `<name ... />`.
    pub self_closing: bool,
    /// Attributes in document order, values unescaped.
    pub attrs: Vec<(&'a str, String)>,
    /// 1-based line of the `<`.
    pub line: usize,
}

impl Tag<'_> {
    /// The value of attribute `k`, if present.
    pub fn attr(&self, k: &str) -> Option<&str> {
        self.attrs
            .iter()
            .find(|(a, _)| *a == k)
            .map(|(_, v)| v.as_str())
    }
}

fn unescape(s: &str) -> String {
    s.replace("&lt;", "<")
        .replace("&gt;", ">")
        .replace("&quot;", "\"")
        .replace("&apos;", "'")
        .replace("&amp;", "&")
}

fn parse_tag(body: &str, line: usize) -> Result<Tag<'_>, String> {
    let (closing, body) = match body.strip_prefix('/') {
        Some(b) => (true, b),
        None => (false, body),
    };
    let (self_closing, body) = match body.strip_suffix('/') {
        Some(b) => (true, b),
        None => (false, body),
    };
    let body = body.trim();
    let name_end = body.find(|c: char| c.is_whitespace()).unwrap_or(body.len());
    let name = &body[..name_end];
    if name.is_empty() {
        return Err(format!("line {line}: tag without a name"));
    }
    let mut rest = body[name_end..].trim_start();
    let mut attrs = Vec::new();
    while !rest.is_empty() {
        let eq = rest
            .find('=')
            .ok_or_else(|| format!("line {line}: attribute without value in <{name} ...>"))?;
        let key = rest[..eq].trim();
        let after = rest[eq + 1..].trim_start();
        let quote = after
            .chars()
            .next()
            .filter(|c| *c == '"' || *c == '\'')
            .ok_or_else(|| format!("line {line}: unquoted attribute `{key}` in <{name}>"))?;
        let close = after[1..]
            .find(quote)
            .ok_or_else(|| format!("line {line}: unterminated attribute `{key}` in <{name}>"))?;
        attrs.push((key, unescape(&after[1..1 + close])));
        rest = after[close + 2..].trim_start();
    }
    Ok(Tag {
        name,
        closing,
        self_closing,
        attrs,
        line,
    })
}

/// Finds the `>` that ends a tag starting at `s[0] == '<'`, skipping quoted values.
fn tag_end(s: &str) -> Option<usize> {
    let mut quote = None;
    for (i, c) in s.char_indices() {
        match (quote, c) {
            (None, '"' | '\'') => quote = Some(c),
            (Some(q), c) if c == q => quote = None,
            (None, '>') => return Some(i),
            _ => {}
        }
    }
    None
}

/// Every tag of `text` in document order. Errors (unterminated constructs, malformed
/// attributes) carry the line number.
pub(crate) fn tags(text: &str) -> Result<Vec<Tag<'_>>, String> {
    let mut out = Vec::new();
    let mut pos = 0;
    let mut line = 1;
    let skip = |rest: &str, open: &str, close: &str, what: &str, line: usize| {
        rest[open.len()..]
            .find(close)
            .map(|e| open.len() + e + close.len())
            .ok_or_else(|| format!("line {line}: unterminated {what}"))
    };
    while let Some(lt) = text[pos..].find('<') {
        line += text[pos..pos + lt].matches('\n').count();
        pos += lt;
        let rest = &text[pos..];
        let len = if rest.starts_with("<!--") {
            skip(rest, "<!--", "-->", "comment", line)?
        } else if rest.starts_with("<![CDATA[") {
            skip(rest, "<![CDATA[", "]]>", "CDATA section", line)?
        } else if rest.starts_with("<?") {
            skip(rest, "<?", "?>", "processing instruction", line)?
        } else if rest.starts_with("<!") {
            tag_end(rest).ok_or_else(|| format!("line {line}: unterminated declaration"))? + 1
        } else {
            let gt = tag_end(rest).ok_or_else(|| format!("line {line}: unterminated tag"))?;
            out.push(parse_tag(&rest[1..gt], line)?);
            gt + 1
        };
        line += rest[..len].matches('\n').count();
        pos += len;
    }
    Ok(out)
}

/// Checks that elements nest at most [`MAX_DEPTH`] deep and that end tags match their
/// start tags.
pub(crate) fn check_nesting(tags: &[Tag<'_>]) -> Result<(), String> {
    let mut open: Vec<&str> = Vec::new();
    for t in tags {
        if t.closing {
            match open.pop() {
                Some(n) if n == t.name => {}
                Some(n) => return Err(format!("line {}: </{}> closes <{n}>", t.line, t.name)),
                None => {
                    return Err(format!(
                        "line {}: </{}> without a start tag",
                        t.line, t.name
                    ))
                }
            }
        } else if !t.self_closing {
            open.push(t.name);
            if open.len() > MAX_DEPTH {
                return Err(format!(
                    "line {}: elements nested deeper than {MAX_DEPTH} levels",
                    t.line
                ));
            }
        }
    }
    match open.last() {
        Some(n) => Err(format!("<{n}> is never closed")),
        None => Ok(()),
    }
}

/// An element of a document tree built from the tags (attributes and children; text
/// content is not kept: MJCF carries everything in attributes).
#[derive(Debug, Clone)]
pub(crate) struct Element {
    /// Element name.
    pub name: String,
    /// Attributes in document order, values unescaped.
    pub attrs: Vec<(String, String)>,
    /// Child elements in document order.
    pub children: Vec<Element>,
    /// 1-based line of the start tag.
    pub line: usize,
}

impl Element {
    /// The value of attribute `k`, if present.
    pub fn attr(&self, k: &str) -> Option<&str> {
        self.attrs
            .iter()
            .find(|(a, _)| a == k)
            .map(|(_, v)| v.as_str())
    }
}

/// The root element of `text` (nesting checked as by [`check_nesting`]).
pub(crate) fn tree(text: &str) -> Result<Element, String> {
    let tags = tags(text)?;
    check_nesting(&tags)?;
    let mut stack: Vec<Element> = Vec::new();
    let mut root: Option<Element> = None;
    let mut place = |e: Element, stack: &mut Vec<Element>| -> Result<(), String> {
        match stack.last_mut() {
            Some(p) => p.children.push(e),
            None if root.is_some() => return Err("several root elements".into()),
            None => root = Some(e),
        }
        Ok(())
    };
    for t in tags {
        if t.closing {
            let done = stack.pop().ok_or("unbalanced end tag")?;
            place(done, &mut stack)?;
            continue;
        }
        let e = Element {
            name: t.name.to_string(),
            attrs: t
                .attrs
                .into_iter()
                .map(|(k, v)| (k.to_string(), v))
                .collect(),
            children: Vec::new(),
            line: t.line,
        };
        if t.self_closing {
            place(e, &mut stack)?;
        } else {
            stack.push(e);
        }
    }
    root.ok_or_else(|| "no element".to_string())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scans_tags_lines_and_skips_comments() {
        let t = tags("<?xml v?>\n<a x=\"1>2\">\n<!-- <b> -->\n<c/></a>").unwrap();
        let names: Vec<_> = t.iter().map(|t| (t.name, t.closing, t.line)).collect();
        assert_eq!(names, [("a", false, 2), ("c", false, 4), ("a", true, 4)]);
        assert_eq!(t[0].attr("x"), Some("1>2"));
        check_nesting(&t).unwrap();
    }

    #[test]
    fn deep_nesting_is_refused_with_its_line() {
        let n = MAX_DEPTH + 1;
        let text = format!("{}{}", "<a>\n".repeat(n), "</a>".repeat(n));
        let err = check_nesting(&tags(&text).unwrap()).unwrap_err();
        assert!(err.contains(&format!("line {n}")), "{err}");
        assert!(err.contains("nested deeper"), "{err}");
    }

    #[test]
    fn tree_nests_children_in_order() {
        let r = tree("<a k='1'><b/><c><d/></c></a>").unwrap();
        assert_eq!(r.attr("k"), Some("1"));
        let names: Vec<_> = r.children.iter().map(|c| c.name.as_str()).collect();
        assert_eq!(names, ["b", "c"]);
        assert_eq!(r.children[1].children[0].name, "d");
        assert!(tree("<a/><b/>").is_err());
    }

    #[test]
    fn mismatched_and_unclosed_tags_are_errors() {
        assert!(check_nesting(&tags("<a><b></a>").unwrap()).is_err());
        assert!(check_nesting(&tags("<a>").unwrap()).is_err());
        assert!(tags("<a x=1>").is_err());
        assert!(tags("<!-- x").is_err());
    }
}
