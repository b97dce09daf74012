//! Which format a file is in, decided from its first bytes only (never the file name: uploads
//! arrive with arbitrary names).
//!
//! Binary formats have magic numbers (`LASF`, `ply`, `ASTM-E57`). PCD is recognised by its header
//! keywords. XYZ text has no magic: a head is XYZ when it is printable text whose first data line
//! holds at least three numbers (see [`super::xyz`] for the full rule).

/// A point-cloud file format we read.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Format {
    /// ASPRS LAS 1.0–1.4, uncompressed.
    Las,
    /// LASzip-compressed LAS.
    Laz,
    /// Stanford PLY (ascii or binary).
    Ply,
    /// Point Cloud Library PCD (ascii, binary, binary_compressed).
    Pcd,
    /// ASTM E57.
    E57,
    /// Plain XYZ text (x y z [extra columns]).
    Xyz,
}

impl Format {
    /// Lower-case short name (`"las"`, `"laz"`, ...), also the usual file extension.
    pub fn as_str(&self) -> &'static str {
        match self {
            Format::Las => "las",
            Format::Laz => "laz",
            Format::Ply => "ply",
            Format::Pcd => "pcd",
            Format::E57 => "e57",
            Format::Xyz => "xyz",
        }
    }
}

impl std::fmt::Display for Format {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Format::Las => "LAS",
            Format::Laz => "LAZ",
            Format::Ply => "PLY",
            Format::Pcd => "PCD",
            Format::E57 => "E57",
            Format::Xyz => "XYZ",
        })
    }
}

/// Recognises the format from `head`, the first ≤ 64 KiB of a file. `None` when it matches none.
///
/// LAS vs LAZ: the LAS point-format byte (offset 104) has bit 7 or 6 set for compressed data, as
/// LASzip writes it.
pub fn sniff(head: &[u8]) -> Option<Format> {
    if head.starts_with(b"LASF") {
        let compressed = head.get(104).is_some_and(|b| b & 0xC0 != 0);
        return Some(if compressed { Format::Laz } else { Format::Las });
    }
    if head.starts_with(b"ply\n") || head.starts_with(b"ply\r\n") {
        return Some(Format::Ply);
    }
    if head.starts_with(b"ASTM-E57") {
        return Some(Format::E57);
    }
    if looks_like_pcd(head) {
        return Some(Format::Pcd);
    }
    if super::xyz::looks_like_xyz(head) {
        return Some(Format::Xyz);
    }
    None
}

/// PCD: optional `#` comment lines, then a line starting with one of PCD's header keywords.
fn looks_like_pcd(head: &[u8]) -> bool {
    const KEYS: [&[u8]; 5] = [b"VERSION", b"FIELDS", b"SIZE", b"TYPE", b"WIDTH"];
    for line in head.split(|&b| b == b'\n').take(32) {
        let line = line.trim_ascii();
        if line.is_empty() || line.starts_with(b"#") {
            continue;
        }
        return KEYS.iter().any(|k| line.starts_with(k) && line.get(k.len()).is_none_or(|c| c.is_ascii_whitespace()));
    }
    false
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn magic_numbers() {
        assert_eq!(sniff(b"ply\nformat ascii 1.0\n"), Some(Format::Ply));
        assert_eq!(sniff(b"ASTM-E57\0\0"), Some(Format::E57));
        assert_eq!(sniff(b"# .PCD v0.7\nVERSION 0.7\nFIELDS x y z\n"), Some(Format::Pcd));
        assert_eq!(sniff(b"1.0 2.0 3.0\n4 5 6\n"), Some(Format::Xyz));
        assert_eq!(sniff(b"\x89PNG\r\n\x1a\n"), None);
        assert_eq!(sniff(b""), None);
        let mut las = vec![0u8; 227];
        las[..4].copy_from_slice(b"LASF");
        assert_eq!(sniff(&las), Some(Format::Las));
        las[104] = 0x83;
        assert_eq!(sniff(&las), Some(Format::Laz));
    }
}
