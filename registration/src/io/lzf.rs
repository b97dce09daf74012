//! LZF decompression (the liblzf format PCL uses for `binary_compressed` PCD), bounds-checked.
//!
//! The stream is a sequence of runs. A control byte `c < 32` is followed by `c + 1` literal bytes.
//! Otherwise it is a back-reference: length `(c >> 5) + 2` (when `c >> 5 == 7`, one more byte is
//! added to the length), distance `((c & 31) << 8) + next byte + 1` back into the output.

/// Decompresses `input`, which must produce exactly `expected` bytes. Errors describe the first
/// inconsistency; nothing is ever written past `expected` bytes.
pub(crate) fn decompress(input: &[u8], expected: usize) -> Result<Vec<u8>, String> {
    let mut out = Vec::with_capacity(expected);
    let mut ip = 0;
    while ip < input.len() {
        let ctrl = usize::from(input[ip]);
        ip += 1;
        if ctrl < 32 {
            let len = ctrl + 1;
            let lit = input.get(ip..ip + len).ok_or("a literal run reaches past the end of the compressed data")?;
            if out.len() + len > expected {
                return Err(format!("the data decompresses to more than the {expected} bytes declared"));
            }
            out.extend_from_slice(lit);
            ip += len;
        } else {
            let mut len = ctrl >> 5;
            if len == 7 {
                len += usize::from(*input.get(ip).ok_or("a back-reference is cut off")?);
                ip += 1;
            }
            len += 2;
            let low = usize::from(*input.get(ip).ok_or("a back-reference is cut off")?);
            ip += 1;
            let dist = ((ctrl & 0x1f) << 8) + low + 1;
            if dist > out.len() {
                return Err(format!("a back-reference points {dist} bytes back, before the start of the data"));
            }
            if out.len() + len > expected {
                return Err(format!("the data decompresses to more than the {expected} bytes declared"));
            }
            let start = out.len() - dist;
            for k in 0..len {
                let b = out[start + k];
                out.push(b);
            }
        }
    }
    if out.len() != expected {
        return Err(format!("the data decompresses to {} bytes, the header declares {expected}", out.len()));
    }
    Ok(out)
}

/// A compressor for tests: emits literal runs and simple back-references found by a tiny hash, so
/// the decoder's both paths are exercised. Not optimal, only valid.
#[cfg(test)]
pub(crate) fn compress(data: &[u8]) -> Vec<u8> {
    let mut out = Vec::new();
    let mut lit: Vec<u8> = Vec::new();
    let flush = |lit: &mut Vec<u8>, out: &mut Vec<u8>| {
        for c in lit.chunks(32) {
            out.push((c.len() - 1) as u8);
            out.extend_from_slice(c);
        }
        lit.clear();
    };
    let mut i = 0;
    while i < data.len() {
        // look for a match within the last 8191 bytes, length ≥ 3
        let mut best = (0usize, 0usize);
        let lo = i.saturating_sub(8191);
        for s in (lo..i).rev().take(64) {
            let mut l = 0;
            while i + l < data.len() && l < 264 && data[s + l] == data[i + l] {
                l += 1;
            }
            if l > best.1 {
                best = (i - s, l);
            }
        }
        if best.1 >= 3 {
            flush(&mut lit, &mut out);
            let (dist, len) = (best.0 - 1, best.1 - 2);
            if len < 7 {
                out.push(((len << 5) | (dist >> 8)) as u8);
            } else {
                out.push(((7 << 5) | (dist >> 8)) as u8);
                out.push((len - 7) as u8);
            }
            out.push((dist & 0xff) as u8);
            i += best.1;
        } else {
            lit.push(data[i]);
            i += 1;
        }
    }
    flush(&mut lit, &mut out);
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trips_and_rejects_bad_streams() {
        let data: Vec<u8> = (0..5000u32).map(|i| ((i * 7) % 13) as u8).chain(b"abcabcabcabcabcabc".iter().copied()).collect();
        let c = compress(&data);
        assert!(c.len() < data.len());
        assert_eq!(decompress(&c, data.len()).unwrap(), data);
        // a literal of 3 bytes then a back-reference of length 4 at distance 3: "abcabca"
        assert_eq!(decompress(&[2, b'a', b'b', b'c', (2 << 5), 2], 7).unwrap(), b"abcabca");
        assert!(decompress(&[2, b'a', b'b', b'c', (2 << 5), 9], 7).is_err()); // too far back
        assert!(decompress(&c, data.len() - 1).is_err()); // more than declared
        assert!(decompress(&c[..c.len() - 1], data.len()).is_err()); // cut short
    }
}
