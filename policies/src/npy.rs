//! numpy's `.npy` files of float32, the form reference cases come in from PyTorch:
//! `np.save(path, array.astype(np.float32))`. Only what such a file is: little-endian
//! `<f4`, C order, format version 1, 2 or 3. Anything else is an error that says what
//! the file holds and what was expected (a float64 array, the commonest slip, included).
//! Hand-written because the format is one header line; the crates that read it bring
//! ndarray or a Python-literal parser.

use std::path::Path;

use crate::error::{FileError, NpyError};

/// An array read from or written to `.npy`.
#[derive(Debug, Clone, PartialEq)]
pub struct Array {
    /// Dims, outermost first.
    pub shape: Vec<usize>,
    /// Values in C order.
    pub data: Vec<f32>,
}

const MAGIC: &[u8] = b"\x93NUMPY";

/// Read `path`.
pub fn read(path: &Path) -> Result<Array, FileError> {
    let bytes = bench_core::fsutil::read(path).map_err(|source| FileError::Read {
        path: path.to_path_buf(),
        source,
    })?;
    parse(&bytes).map_err(|e| FileError::Format {
        path: path.to_path_buf(),
        message: e.0,
    })
}

/// Parse the bytes of a `.npy` file.
pub fn parse(bytes: &[u8]) -> Result<Array, NpyError> {
    parse_bytes(bytes).map_err(NpyError)
}

fn parse_bytes(bytes: &[u8]) -> Result<Array, String> {
    if bytes.len() < 10 || &bytes[..6] != MAGIC {
        return Err("not a .npy file (no \\x93NUMPY magic); save it with numpy.save".into());
    }
    let (len, start) = match bytes[6] {
        1 => (u16::from_le_bytes([bytes[8], bytes[9]]) as usize, 10),
        2 | 3 if bytes.len() >= 12 => (
            u32::from_le_bytes([bytes[8], bytes[9], bytes[10], bytes[11]]) as usize,
            12,
        ),
        v => {
            return Err(format!(
                ".npy format version {v} is not supported (1, 2 or 3)"
            ));
        }
    };
    let header = bytes
        .get(start..start + len)
        .ok_or("the .npy header is cut short")?;
    let header = std::str::from_utf8(header).map_err(|_| "the .npy header is not text")?;
    let descr = field(header, "descr").ok_or("the .npy header has no 'descr'")?;
    let descr = quoted(descr).ok_or("the .npy header's 'descr' is not a string")?;
    if descr != "<f4" {
        return Err(format!(
            "dtype {descr:?}; expected float32 ('<f4'): save with array.astype(numpy.float32)"
        ));
    }
    if field(header, "fortran_order").is_some_and(|v| v.starts_with("True")) {
        return Err("Fortran order; expected C order (numpy.ascontiguousarray)".into());
    }
    let shape = field(header, "shape").ok_or("the .npy header has no 'shape'")?;
    let shape = parse_shape(shape)?;
    let body = &bytes[start + len..];
    // Checked: a header's sizes come from the file and may overflow.
    let needed = shape
        .iter()
        .try_fold(4usize, |bytes, &d| bytes.checked_mul(d));
    if needed != Some(body.len()) {
        let needed = needed.map_or_else(|| "more than 2^64".to_string(), |n| n.to_string());
        return Err(format!(
            "shape {shape:?} needs {needed} bytes of data, the file has {}",
            body.len()
        ));
    }
    let data = body
        .chunks_exact(4)
        .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
        .collect();
    Ok(Array { shape, data })
}

/// The text after `'key':` in the header dict, up to the end of the header.
fn field<'a>(header: &'a str, key: &str) -> Option<&'a str> {
    let at = header
        .find(&format!("'{key}'"))
        .or_else(|| header.find(&format!("\"{key}\"")))?;
    let rest = &header[at + key.len() + 2..];
    Some(rest.trim_start().strip_prefix(':')?.trim_start())
}

/// `'<f4', ...` -> `<f4`.
fn quoted(text: &str) -> Option<&str> {
    let quote = text.chars().next().filter(|c| *c == '\'' || *c == '"')?;
    text[1..].split(quote).next()
}

/// `(2, 5, 3), ...` -> [2, 5, 3]; `()` is a scalar.
fn parse_shape(text: &str) -> Result<Vec<usize>, String> {
    let inner = text
        .strip_prefix('(')
        .and_then(|t| t.split_once(')'))
        .map(|(inner, _)| inner)
        .ok_or("the .npy shape is not a tuple")?;
    inner
        .split(',')
        .map(str::trim)
        .filter(|s| !s.is_empty())
        .map(|s| {
            s.trim_end_matches('L')
                .parse()
                .map_err(|_| format!("the .npy shape has {s:?}, not a size"))
        })
        .collect()
}

/// The bytes of `array` as a version 1 `.npy` file.
pub fn to_bytes(array: &Array) -> Vec<u8> {
    let dims: Vec<String> = array.shape.iter().map(|d| d.to_string()).collect();
    let shape = match dims.len() {
        1 => format!("({},)", dims[0]),
        _ => format!("({})", dims.join(", ")),
    };
    let mut header = format!("{{'descr': '<f4', 'fortran_order': False, 'shape': {shape}, }}");
    // numpy pads the header with spaces so the data starts at a multiple of 64 bytes.
    let unpadded = MAGIC.len() + 4 + header.len() + 1;
    header.push_str(&" ".repeat((64 - unpadded % 64) % 64));
    header.push('\n');
    let mut out = Vec::with_capacity(10 + header.len() + 4 * array.data.len());
    out.extend_from_slice(MAGIC);
    out.extend_from_slice(&[1, 0]);
    out.extend_from_slice(&(header.len() as u16).to_le_bytes());
    out.extend_from_slice(header.as_bytes());
    for v in &array.data {
        out.extend_from_slice(&v.to_le_bytes());
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `np.save(f, np.arange(6, dtype=np.float32).reshape(2, 3))`, byte for byte.
    fn numpy_file() -> Vec<u8> {
        let mut b = Vec::new();
        b.extend_from_slice(b"\x93NUMPY\x01\x00\x76\x00");
        let mut h = "{'descr': '<f4', 'fortran_order': False, 'shape': (2, 3), }".to_string();
        h.push_str(&" ".repeat(118 - 1 - h.len()));
        h.push('\n');
        b.extend_from_slice(h.as_bytes());
        for v in 0..6 {
            b.extend_from_slice(&(v as f32).to_le_bytes());
        }
        b
    }

    #[test]
    fn reads_what_numpy_writes() {
        let a = parse(&numpy_file()).unwrap();
        assert_eq!(a.shape, vec![2, 3]);
        assert_eq!(a.data, vec![0.0, 1.0, 2.0, 3.0, 4.0, 5.0]);
    }

    #[test]
    fn writes_what_numpy_writes_and_reads_it_back() {
        let a = Array {
            shape: vec![2, 3],
            data: (0..6).map(|v| v as f32).collect(),
        };
        assert_eq!(to_bytes(&a), numpy_file());
        let one = Array {
            shape: vec![4],
            data: vec![1.5; 4],
        };
        assert_eq!(parse(&to_bytes(&one)).unwrap(), one);
    }

    #[test]
    fn float64_fortran_order_and_short_files_are_named() {
        let edit = |from: &[u8], to: &[u8]| {
            let mut b = numpy_file();
            let at = b.windows(from.len()).position(|w| w == from).unwrap();
            b[at..at + from.len()].copy_from_slice(to);
            b
        };
        let e = parse(&edit(b"<f4", b"<f8")).unwrap_err().0;
        assert!(e.contains("\"<f8\"") && e.contains("float32"), "{e}");
        let fortran = edit(b"False", b"True ");
        assert!(parse(&fortran).unwrap_err().0.contains("Fortran"));
        let mut short = numpy_file();
        short.truncate(short.len() - 4);
        let e = parse(&short).unwrap_err().0;
        assert!(e.contains("needs 24 bytes") && e.contains("has 20"), "{e}");
        assert!(
            parse(b"PK\x03\x04 zip")
                .unwrap_err()
                .0
                .contains("not a .npy")
        );
    }

    #[test]
    fn a_shape_whose_size_overflows_is_an_error_not_a_panic() {
        // 2^32 x 2^32 elements: the product (times 4 bytes) overflows 64 bits.
        let b = numpy_file();
        let text =
            String::from_utf8_lossy(&b[10..128]).replace("(2, 3)", "(4294967296, 4294967296)");
        let mut big = b[..10].to_vec();
        big[8..10].copy_from_slice(&(text.len() as u16).to_le_bytes());
        big.extend_from_slice(text.as_bytes());
        big.extend_from_slice(&b[128..]);
        let e = parse(&big).unwrap_err().0;
        assert!(e.contains("more than 2^64") && e.contains("has 24"), "{e}");
    }
}
