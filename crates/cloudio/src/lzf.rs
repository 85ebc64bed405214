//! LZF decompression (the liblzf format that PCL uses for PCD `binary_compressed`).
//!
//! Hand-written on purpose: the only LZF crate on crates.io (`lzf` 1.0) is marked deprecated
//! by its author, and the decoder is a few lines. Every read and every back reference is
//! bounds-checked, and the output never grows past the size the PCD header announces.
use crate::error::{CloudError, Result};

/// Decompresses `input` into exactly `expected_len` bytes.
pub fn decompress(input: &[u8], expected_len: usize) -> Result<Vec<u8>> {
    let err = |offset: usize, msg: String| CloudError::Lzf { offset, msg };
    let mut out: Vec<u8> = Vec::with_capacity(expected_len);
    let mut ip = 0usize;
    while ip < input.len() {
        let ctrl_at = ip;
        let ctrl = input[ip] as usize;
        ip += 1;
        if ctrl < 32 {
            // literal run of ctrl + 1 bytes
            let len = ctrl + 1;
            let lit = input.get(ip..ip + len).ok_or_else(|| {
                err(
                    ctrl_at,
                    format!("literal run of {len} bytes passes the end of the input"),
                )
            })?;
            if out.len() + len > expected_len {
                return Err(err(
                    ctrl_at,
                    format!("output would exceed the announced {expected_len} bytes"),
                ));
            }
            out.extend_from_slice(lit);
            ip += len;
        } else {
            // back reference
            let mut len = ctrl >> 5;
            if len == 7 {
                let b = *input
                    .get(ip)
                    .ok_or_else(|| err(ctrl_at, "back reference length byte missing".into()))?;
                len += b as usize;
                ip += 1;
            }
            len += 2;
            let lo = *input
                .get(ip)
                .ok_or_else(|| err(ctrl_at, "back reference offset byte missing".into()))?;
            ip += 1;
            let distance = ((ctrl & 0x1f) << 8) + lo as usize + 1;
            if distance > out.len() {
                return Err(err(
                    ctrl_at,
                    format!(
                        "back reference {distance} bytes back, but only {} bytes decoded",
                        out.len()
                    ),
                ));
            }
            if out.len() + len > expected_len {
                return Err(err(
                    ctrl_at,
                    format!("output would exceed the announced {expected_len} bytes"),
                ));
            }
            let start = out.len() - distance;
            // byte by byte: the source may overlap the bytes being written
            for k in 0..len {
                let b = out[start + k];
                out.push(b);
            }
        }
    }
    if out.len() != expected_len {
        return Err(err(
            input.len(),
            format!(
                "decompressed to {} bytes, header announced {expected_len}",
                out.len()
            ),
        ));
    }
    Ok(out)
}

/// Compresses with literal runs only (valid LZF that every decoder accepts; used by tests to
/// build `binary_compressed` files without a peer).
#[cfg(test)]
pub fn compress_literal(input: &[u8]) -> Vec<u8> {
    let mut out = Vec::with_capacity(input.len() + input.len() / 32 + 1);
    for chunk in input.chunks(32) {
        out.push((chunk.len() - 1) as u8);
        out.extend_from_slice(chunk);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn back_reference_with_overlap() {
        // "abc" then a reference 3 back of length 7 → "abcabcabca"
        let data = [2u8, b'a', b'b', b'c', (5 << 5) as u8, 2];
        assert_eq!(decompress(&data, 10).unwrap(), b"abcabcabca");
    }

    #[test]
    fn rejects_reference_before_start() {
        let data = [0u8, b'a', (1 << 5) as u8, 5];
        assert!(matches!(
            decompress(&data, 10),
            Err(CloudError::Lzf { offset: 2, .. })
        ));
    }

    #[test]
    fn rejects_wrong_length_and_truncation() {
        let data = compress_literal(b"hello world");
        assert!(decompress(&data, 12).is_err());
        assert!(decompress(&data, 10).is_err());
        assert!(decompress(&data[..5], 11).is_err());
        assert_eq!(decompress(&data, 11).unwrap(), b"hello world");
    }

    proptest! {
        #[test]
        fn literal_round_trip(v in proptest::collection::vec(any::<u8>(), 0..300)) {
            prop_assert_eq!(decompress(&compress_literal(&v), v.len()).unwrap(), v);
        }

        #[test]
        fn garbage_never_panics(v in proptest::collection::vec(any::<u8>(), 0..200), n in 0usize..1000) {
            let _ = decompress(&v, n);
        }
    }
}
