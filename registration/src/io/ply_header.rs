//! PLY header parsing: encoding, elements in file order, and their properties.

use std::io::Read;

use super::{Format, IoError};

/// Longest header accepted.
const MAX_HEADER: usize = 1 << 20;

/// Body encoding.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Encoding {
    Ascii,
    LittleEndian,
    BigEndian,
}

impl Encoding {
    pub(crate) fn name(self) -> &'static str {
        match self {
            Encoding::Ascii => "ascii",
            Encoding::LittleEndian => "binary_little_endian",
            Encoding::BigEndian => "binary_big_endian",
        }
    }
}

/// A PLY scalar type.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Scalar {
    I8,
    U8,
    I16,
    U16,
    I32,
    U32,
    F32,
    F64,
}

impl Scalar {
    fn parse(s: &str) -> Option<Scalar> {
        Some(match s {
            "char" | "int8" => Scalar::I8,
            "uchar" | "uint8" => Scalar::U8,
            "short" | "int16" => Scalar::I16,
            "ushort" | "uint16" => Scalar::U16,
            "int" | "int32" => Scalar::I32,
            "uint" | "uint32" => Scalar::U32,
            "float" | "float32" => Scalar::F32,
            "double" | "float64" => Scalar::F64,
            _ => return None,
        })
    }

    pub(crate) fn size(self) -> usize {
        match self {
            Scalar::I8 | Scalar::U8 => 1,
            Scalar::I16 | Scalar::U16 => 2,
            Scalar::I32 | Scalar::U32 | Scalar::F32 => 4,
            Scalar::F64 => 8,
        }
    }

    pub(crate) fn is_float(self) -> bool {
        matches!(self, Scalar::F32 | Scalar::F64)
    }

    /// Decodes one value from the first `size()` bytes of `b`.
    #[inline]
    pub(crate) fn decode(self, b: &[u8], big: bool) -> f64 {
        macro_rules! get {
            ($t:ty, $n:expr) => {{
                let mut a = [0u8; $n];
                a.copy_from_slice(&b[..$n]);
                if big { <$t>::from_be_bytes(a) } else { <$t>::from_le_bytes(a) }
            }};
        }
        match self {
            Scalar::I8 => f64::from(b[0] as i8),
            Scalar::U8 => f64::from(b[0]),
            Scalar::I16 => f64::from(get!(i16, 2)),
            Scalar::U16 => f64::from(get!(u16, 2)),
            Scalar::I32 => f64::from(get!(i32, 4)),
            Scalar::U32 => f64::from(get!(u32, 4)),
            Scalar::F32 => f64::from(get!(f32, 4)),
            Scalar::F64 => get!(f64, 8),
        }
    }
}

/// One property of an element.
#[derive(Debug, Clone)]
pub(crate) enum Property {
    Scalar { name: String, ty: Scalar },
    List { name: String, count: Scalar, item: Scalar },
}

impl Property {
    pub(crate) fn name(&self) -> &str {
        match self {
            Property::Scalar { name, .. } | Property::List { name, .. } => name,
        }
    }
}

/// One element (`vertex`, `face`, ...) with its instance count.
#[derive(Debug, Clone)]
pub(crate) struct Element {
    pub name: String,
    pub count: u64,
    pub props: Vec<Property>,
}

impl Element {
    /// Bytes per instance when no property is a list.
    pub(crate) fn fixed_stride(&self) -> Option<usize> {
        self.props
            .iter()
            .map(|p| match p {
                Property::Scalar { ty, .. } => Some(ty.size()),
                Property::List { .. } => None,
            })
            .sum()
    }
}

/// A parsed header.
#[derive(Debug, Clone)]
pub(crate) struct PlyHeader {
    pub encoding: Encoding,
    pub elements: Vec<Element>,
    /// Byte offset of the body.
    pub data_start: u64,
    /// Line number (1-based) of the first body line, for ascii error messages.
    pub first_body_line: u64,
}

fn bad(detail: impl Into<String>) -> IoError {
    IoError::corrupt(Format::Ply, detail)
}

/// Reads the header from the start of `r`.
pub(crate) fn read_header<R: Read>(r: &mut R) -> Result<PlyHeader, IoError> {
    let mut head = Vec::with_capacity(4096);
    let _ = r.take(MAX_HEADER as u64).read_to_end(&mut head)?;
    let end = find_end(&head).ok_or_else(|| {
        if head.len() >= MAX_HEADER {
            bad(format!("no end_header line in the first {MAX_HEADER} bytes"))
        } else {
            IoError::truncated(Format::Ply, "the file ends before the header's end_header line")
        }
    })?;
    let text = std::str::from_utf8(&head[..end]).map_err(|_| bad("the header is not ASCII text"))?;
    let mut encoding = None;
    let mut elements: Vec<Element> = Vec::new();
    let mut lines = 0u64;
    for (i, raw) in text.lines().enumerate() {
        lines += 1;
        let line_no = i + 1;
        let mut t = raw.split_ascii_whitespace();
        let Some(kw) = t.next() else { continue };
        match kw {
            "ply" if i == 0 => {}
            "comment" | "obj_info" | "end_header" => {}
            "format" => {
                encoding = Some(match t.next() {
                    Some("ascii") => Encoding::Ascii,
                    Some("binary_little_endian") => Encoding::LittleEndian,
                    Some("binary_big_endian") => Encoding::BigEndian,
                    other => return Err(bad(format!("header line {line_no}: unknown format {:?}", other.unwrap_or("")))),
                })
            }
            "element" => {
                let (Some(name), Some(count)) = (t.next(), t.next()) else {
                    return Err(bad(format!("header line {line_no}: `element` needs a name and a count")));
                };
                let count = count
                    .parse::<u64>()
                    .map_err(|_| bad(format!("header line {line_no}: element count {count:?} is not a whole number")))?;
                elements.push(Element { name: name.to_string(), count, props: Vec::new() });
            }
            "property" => {
                let el = elements
                    .last_mut()
                    .ok_or_else(|| bad(format!("header line {line_no}: a property before any element")))?;
                let words: Vec<&str> = t.collect();
                let prop = match words.as_slice() {
                    ["list", c, it, name] => {
                        let count = Scalar::parse(c).ok_or_else(|| bad(format!("header line {line_no}: unknown type {c:?}")))?;
                        let item = Scalar::parse(it).ok_or_else(|| bad(format!("header line {line_no}: unknown type {it:?}")))?;
                        if count.is_float() {
                            return Err(bad(format!("header line {line_no}: a list count cannot be {c}")));
                        }
                        Property::List { name: name.to_string(), count, item }
                    }
                    [ty, name] => {
                        let ty = Scalar::parse(ty).ok_or_else(|| bad(format!("header line {line_no}: unknown type {ty:?}")))?;
                        Property::Scalar { name: name.to_string(), ty }
                    }
                    _ => return Err(bad(format!("header line {line_no}: malformed property line {raw:?}"))),
                };
                el.props.push(prop);
            }
            other => return Err(bad(format!("header line {line_no}: unknown keyword {other:?}"))),
        }
    }
    let encoding = encoding.ok_or_else(|| bad("the header has no format line"))?;
    Ok(PlyHeader { encoding, elements, data_start: end as u64, first_body_line: lines + 1 })
}

/// Offset just past the `end_header` line (its `\n`).
fn find_end(head: &[u8]) -> Option<usize> {
    let mut at = 0;
    while let Some(nl) = head[at..].iter().position(|&b| b == b'\n') {
        let line = head[at..at + nl].trim_ascii();
        at += nl + 1;
        if line == b"end_header" {
            return Some(at);
        }
    }
    None
}
