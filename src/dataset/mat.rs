//! MATLAB Level 5 MAT-files (the ICP warm-up's `model.mat`): finds one numeric matrix by name.
//!
//! Replaces the `matfile` crate, which panics on malformed files (unchecked size arithmetic,
//! found by `fuzz/`, see `tests/fuzz_regressions.rs`) and prints decoder errors to stderr.
//! Every size read from the file is checked against the bytes present before it is used, and
//! compressed variables (`miCOMPRESSED`) are inflated with a fixed limit.
//!
//! Layout: a 128-byte header ending in the endian indicator (`IM` little-endian, `MI`
//! big-endian), then data elements: an 8-byte tag (type, byte count) — or a 4-byte
//! "small element" tag with the data in the next 4 bytes — padded to 8 bytes. A `miMATRIX`
//! holds the sub-elements array flags, dimensions, name, real part and, when complex, the
//! imaginary part.

use std::io::Read;

/// Largest inflated size of one compressed variable (bytes).
pub const MAX_INFLATED_BYTES: u64 = 1 << 29;

const MI_INT8: u32 = 1;
const MI_INT32: u32 = 5;
const MI_UINT32: u32 = 6;
const MI_MATRIX: u32 = 14;
const MI_COMPRESSED: u32 = 15;
/// `mxDOUBLE_CLASS`.
pub const CLASS_DOUBLE: u8 = 6;

/// A numeric matrix: dimensions, MATLAB class, real part as f64 in column-major order.
#[derive(Clone, Debug, PartialEq)]
pub struct MatMatrix {
    pub dims: Vec<usize>,
    pub class: u8,
    pub real: Vec<f64>,
}

#[derive(Clone, Copy)]
struct Endian {
    little: bool,
}

impl Endian {
    fn u32(self, b: &[u8]) -> u32 {
        let a = [b[0], b[1], b[2], b[3]];
        if self.little {
            u32::from_le_bytes(a)
        } else {
            u32::from_be_bytes(a)
        }
    }
}

/// One data element: its type and its data (without tag or padding), and the rest after it.
fn element(e: Endian, b: &[u8]) -> Result<(u32, &[u8], &[u8]), String> {
    if b.len() < 8 {
        return Err(format!("truncated data element tag ({} bytes)", b.len()));
    }
    let first = e.u32(&b[..4]);
    if first >> 16 != 0 {
        // Small data element: type in the low 16 bits, size (≤ 4) in the high 16.
        let size = (first >> 16) as usize;
        if size > 4 {
            return Err(format!("small data element of {size} bytes (at most 4)"));
        }
        return Ok((first & 0xffff, &b[4..4 + size], &b[8..]));
    }
    let size = e.u32(&b[4..8]) as usize;
    let rest = &b[8..];
    if size > rest.len() {
        return Err(format!(
            "data element of {size} bytes, only {} left in the file",
            rest.len()
        ));
    }
    // Compressed elements are not padded; everything else is padded to 8 bytes (a last
    // element may end without its padding).
    let padded = if first == MI_COMPRESSED {
        size
    } else {
        size.div_ceil(8).saturating_mul(8).min(rest.len())
    };
    Ok((first, &rest[..size], &rest[padded..]))
}

/// The numeric data of a sub-element as f64.
fn numbers(e: Endian, typ: u32, data: &[u8]) -> Result<Vec<f64>, String> {
    let size = match typ {
        1 | 2 => 1,
        3 | 4 => 2,
        5..=7 => 4,
        9 | 12 | 13 => 8,
        _ => return Err(format!("numeric data of unsupported type {typ}")),
    };
    if !data.len().is_multiple_of(size) {
        return Err(format!(
            "numeric data of {} bytes is not a whole number of {size}-byte values",
            data.len()
        ));
    }
    let value = |c: &[u8]| -> f64 {
        let mut a = [0u8; 8];
        if e.little {
            a[..size].copy_from_slice(c);
        } else {
            for (k, &x) in c.iter().rev().enumerate() {
                a[k] = x;
            }
        }
        let u = u64::from_le_bytes(a);
        match typ {
            1 => f64::from(u as u8 as i8),
            2 => f64::from(u as u8),
            3 => f64::from(u as u16 as i16),
            4 => f64::from(u as u16),
            5 => f64::from(u as u32 as i32),
            6 => f64::from(u as u32),
            7 => f64::from(f32::from_bits(u as u32)),
            9 => f64::from_bits(u),
            12 => u as i64 as f64,
            _ => u as f64,
        }
    };
    Ok(data.chunks_exact(size).map(value).collect())
}

/// Parses a `miMATRIX`'s data: `Ok(Some(..))` when it is named `name` and numeric.
fn matrix(e: Endian, b: &[u8], name: &str) -> Result<Option<MatMatrix>, String> {
    let (typ, flags, rest) = element(e, b)?;
    if typ != MI_UINT32 || flags.len() < 8 {
        return Err("matrix without array flags".into());
    }
    let class = (e.u32(&flags[..4]) & 0xff) as u8;
    let (typ, dims, rest) = element(e, rest)?;
    if typ != MI_INT32 || dims.len() < 8 || !dims.len().is_multiple_of(4) {
        return Err("matrix without a dimensions array".into());
    }
    let dims: Vec<usize> = dims
        .chunks_exact(4)
        .map(|c| usize::try_from(e.u32(c) as i32).map_err(|_| "negative dimension".to_string()))
        .collect::<Result<_, _>>()?;
    let (typ, var_name, rest) = element(e, rest)?;
    if typ != MI_INT8 {
        return Err("matrix without a name".into());
    }
    if var_name != name.as_bytes() {
        return Ok(None);
    }
    // Numeric classes are 6 (double) to 15 (uint64); cells, structs, chars, sparse: no data
    // to convert.
    if !(6..=15).contains(&class) {
        return Ok(Some(MatMatrix {
            dims,
            class,
            real: Vec::new(),
        }));
    }
    let n = dims
        .iter()
        .try_fold(1usize, |a, &d| a.checked_mul(d))
        .ok_or("matrix dimensions overflow")?;
    let (typ, data, _) = element(e, rest)?;
    let real = numbers(e, typ, data)?;
    if real.len() != n {
        return Err(format!(
            "matrix of size {dims:?} holds {} values, expected {n}",
            real.len()
        ));
    }
    Ok(Some(MatMatrix { dims, class, real }))
}

/// The matrix `name` of a MAT-file held in `bytes`: `Ok(None)` when there is no variable of
/// that name, `Err` (the reason) when the file is malformed.
pub fn find_matrix(bytes: &[u8], name: &str) -> Result<Option<MatMatrix>, String> {
    if bytes.len() < 128 {
        return Err(format!(
            "{} bytes, shorter than the 128-byte header",
            bytes.len()
        ));
    }
    let e = match &bytes[126..128] {
        b"IM" => Endian { little: true },
        b"MI" => Endian { little: false },
        _ => return Err("no MATLAB 5 endian indicator (IM or MI) at byte 126".into()),
    };
    let mut rest = &bytes[128..];
    let mut inflated = Vec::new();
    while !rest.is_empty() {
        let (typ, data, next) = element(e, rest)?;
        rest = next;
        let found = match typ {
            MI_MATRIX => matrix(e, data, name)?,
            MI_COMPRESSED => {
                inflated.clear();
                flate2::read::ZlibDecoder::new(data)
                    .take(MAX_INFLATED_BYTES + 1)
                    .read_to_end(&mut inflated)
                    .map_err(|err| format!("corrupt compressed variable: {err}"))?;
                if inflated.len() as u64 > MAX_INFLATED_BYTES {
                    return Err(format!(
                        "a compressed variable inflates to more than {MAX_INFLATED_BYTES} bytes"
                    ));
                }
                let (typ, data, _) = element(e, &inflated)?;
                if typ == MI_MATRIX {
                    matrix(e, data, name)?
                } else {
                    None
                }
            }
            _ => None,
        };
        if found.is_some() {
            return Ok(found);
        }
    }
    Ok(None)
}
