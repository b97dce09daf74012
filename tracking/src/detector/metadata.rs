//! The model metadata ultralytics writes into its ONNX exports, as Python literals: `names`
//! (`{0: 'person', 1: 'bicycle', …}`), `imgsz` (`[640, 640]`, height then width), `kpt_shape`
//! (`[17, 3]`) and `task` (`detect`, `pose`, …). A small reader for exactly these literals, so no
//! Python-literal crate is needed; anything else is refused with the text that could not be read.

/// Class names by index from a `names` literal: a dict of integer keys `0..n` to quoted strings
/// (single or double quotes, backslash escapes). Keys must be exactly `0..n` in any order.
pub fn parse_names(text: &str) -> Result<Vec<String>, String> {
    let bad = |why: &str| format!("model metadata `names` = {text:?}: {why}");
    let inner = text.trim().strip_prefix('{').and_then(|t| t.strip_suffix('}')).ok_or_else(|| bad("not a {index: 'name'} dict"))?;
    let mut chars = inner.chars().peekable();
    let mut pairs: Vec<(usize, String)> = Vec::new();
    loop {
        while chars.peek().is_some_and(|c| c.is_whitespace() || *c == ',') {
            chars.next();
        }
        if chars.peek().is_none() {
            break;
        }
        let key: String = std::iter::from_fn(|| chars.next_if(|c| c.is_ascii_digit())).collect();
        let key: usize = key.parse().map_err(|_| bad("a key is not a non-negative integer"))?;
        while chars.next_if(|c| c.is_whitespace()).is_some() {}
        if chars.next() != Some(':') {
            return Err(bad("expected ':' after a key"));
        }
        while chars.next_if(|c| c.is_whitespace()).is_some() {}
        let quote = chars.next().filter(|q| *q == '\'' || *q == '"').ok_or_else(|| bad("a name is not a quoted string"))?;
        let mut name = String::new();
        loop {
            match chars.next() {
                None => return Err(bad("unterminated string")),
                Some('\\') => name.push(chars.next().ok_or_else(|| bad("unterminated string"))?),
                Some(c) if c == quote => break,
                Some(c) => name.push(c),
            }
        }
        pairs.push((key, name));
    }
    pairs.sort_by_key(|(k, _)| *k);
    if pairs.is_empty() || pairs.iter().enumerate().any(|(i, (k, _))| i != *k) {
        return Err(bad("keys must be 0, 1, …, n−1"));
    }
    Ok(pairs.into_iter().map(|(_, n)| n).collect())
}

/// A list of non-negative integers such as `[640, 640]` or `[17, 3]`.
pub fn parse_int_list(key: &str, text: &str) -> Result<Vec<usize>, String> {
    let bad = || format!("model metadata `{key}` = {text:?}: not a list of integers");
    let inner = text.trim().strip_prefix('[').and_then(|t| t.strip_suffix(']')).ok_or_else(bad)?;
    inner.split(',').map(|v| v.trim().parse::<usize>().map_err(|_| bad())).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ultralytics_names_literal() {
        let names = parse_names("{0: 'person', 2: \"it's\", 1: 'traffic light', 3: 'a\\'b'}").unwrap();
        assert_eq!(names, ["person", "traffic light", "it's", "a'b"]);
        assert!(parse_names("{0: 'a', 2: 'b'}").unwrap_err().contains("0, 1"));
        assert!(parse_names("['a', 'b']").is_err());
        assert!(parse_names("{0: person}").is_err());
        assert!(parse_names("{}").is_err());
    }

    #[test]
    fn integer_lists() {
        assert_eq!(parse_int_list("imgsz", "[640, 480]").unwrap(), [640, 480]);
        assert!(parse_int_list("kpt_shape", "(17, 3)").is_err());
    }
}
