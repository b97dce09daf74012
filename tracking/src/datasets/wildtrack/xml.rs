//! The few OpenCV `FileStorage` XML files WILDTRACK ships (`<rvec>`, `<tvec>`, `<camera_matrix>`
//! with `<data>`): not general XML, only "find this element, read the numbers inside it". Every
//! failure names the file and the element.

use crate::error::{Result, TrackingError};

/// The text between `<tag …>` and `</tag>`, searched from `from`; `None` when absent.
fn element<'a>(text: &'a str, tag: &str) -> Option<(usize, &'a str)> {
    let open = format!("<{tag}");
    let mut at = 0;
    while let Some(i) = text[at..].find(&open) {
        let start = at + i;
        let after = &text[start + open.len()..];
        // `<tag>` or `<tag attr…>`, not `<tagger>`.
        if after.starts_with('>') || after.starts_with(char::is_whitespace) {
            let body = start + open.len() + after.find('>')? + 1;
            let end = text[body..].find(&format!("</{tag}>"))?;
            return Some((body, &text[body..body + end]));
        }
        at = start + open.len();
    }
    None
}

fn line_of(text: &str, offset: usize) -> usize {
    text[..offset].matches('\n').count() + 1
}

/// The numbers inside the element at `path` (nested tags, outermost first), exactly `count` of them.
pub(crate) fn numbers(text: &str, path: &[&str], count: usize, name: &str) -> Result<Vec<f64>> {
    let mut base = 0;
    let mut body = text;
    for tag in path {
        let (off, inner) = element(body, tag).ok_or_else(|| TrackingError::Input(format!("{name}: no <{tag}> element")))?;
        base += off;
        body = inner;
    }
    let tag = path.last().copied().unwrap_or("");
    let mut out = Vec::with_capacity(count);
    for tok in body.split_whitespace() {
        let v: f64 = tok
            .parse()
            .map_err(|_| TrackingError::parse(name, line_of(text, base), format!("<{tag}>: {tok:?} is not a number")))?;
        if !v.is_finite() {
            return Err(TrackingError::parse(name, line_of(text, base), format!("<{tag}>: {tok} is not finite")));
        }
        out.push(v);
    }
    if out.len() != count {
        return Err(TrackingError::parse(name, line_of(text, base), format!("<{tag}> holds {} numbers, expected {count}", out.len())));
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reads_nested_numbers_and_names_what_is_wrong() {
        let x = "<a>\n<camera_matrix type_id=\"m\"><rows>3</rows><data>1 2\n 3</data></camera_matrix>\n<rvec> 1e-3 -2 </rvec></a>";
        assert_eq!(numbers(x, &["camera_matrix", "data"], 3, "f").unwrap(), vec![1.0, 2.0, 3.0]);
        assert_eq!(numbers(x, &["rvec"], 2, "f").unwrap(), vec![1e-3, -2.0]);
        assert!(numbers(x, &["rvec"], 3, "f").unwrap_err().to_string().contains("expected 3"));
        assert!(numbers(x, &["tvec"], 3, "f").unwrap_err().to_string().contains("no <tvec>"));
        let bad = "<tvec>\n 1 x 3</tvec>";
        assert!(numbers(bad, &["tvec"], 3, "f").unwrap_err().to_string().starts_with("f:1:"));
        assert!(numbers("<rvec>1 2 3", &["rvec"], 3, "f").is_err());
        assert!(numbers("<rvec>nan 2 3</rvec>", &["rvec"], 3, "f").is_err());
    }
}
