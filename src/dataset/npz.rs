//! NumPy `.npz` archives (a zip of `.npy` v1.0 arrays, DEFLATE-compressed, little-endian), as
//! the ECE 276A course ships them (`../shared/docs/DATASETS.md` §1).
//!
//! Reading: the zip container is read with `zip`, each `.npy` header with `npyz` (Fortran and
//! C order, 0-d scalars, any shape), and the data with `npyz`'s typed readers. Every failure —
//! a missing file, a truncated or corrupt zip, a bad header, a missing array, a wrong dtype or
//! shape — is a one-line [`Error::File`] naming the archive, e.g.
//! `data/Encoders20.npz: array "counts" has shape (3, 10), expected (4, N)`. Nothing here panics
//! on bad bytes: sizes are checked before any allocation.
//!
//! Writing: [`npy_bytes`] produces the exact bytes `numpy.save` (NumPy 2) writes — same header
//! text, the same 21-character growth padding and 64-byte alignment — so files written by the
//! simulator and by test fixtures are indistinguishable from the course's.

use crate::base::limits::{self, LimitedReadError};
use crate::error::{Error, Result};
use std::io::{Cursor, Write};
use std::path::{Path, PathBuf};

/// Element types the course files use (and the other plain numeric dtypes).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Dtype {
    Bool,
    I8,
    I16,
    I32,
    I64,
    U8,
    U16,
    U32,
    U64,
    F32,
    F64,
}

impl Dtype {
    /// NumPy's name, for error messages (`int16`, `float64`, ...).
    pub fn name(self) -> &'static str {
        match self {
            Dtype::Bool => "bool",
            Dtype::I8 => "int8",
            Dtype::I16 => "int16",
            Dtype::I32 => "int32",
            Dtype::I64 => "int64",
            Dtype::U8 => "uint8",
            Dtype::U16 => "uint16",
            Dtype::U32 => "uint32",
            Dtype::U64 => "uint64",
            Dtype::F32 => "float32",
            Dtype::F64 => "float64",
        }
    }

    /// The `descr` NumPy writes for it (little-endian).
    pub fn descr(self) -> &'static str {
        match self {
            Dtype::Bool => "|b1",
            Dtype::I8 => "|i1",
            Dtype::I16 => "<i2",
            Dtype::I32 => "<i4",
            Dtype::I64 => "<i8",
            Dtype::U8 => "|u1",
            Dtype::U16 => "<u2",
            Dtype::U32 => "<u4",
            Dtype::U64 => "<u8",
            Dtype::F32 => "<f4",
            Dtype::F64 => "<f8",
        }
    }

    pub fn size_bytes(self) -> usize {
        match self {
            Dtype::Bool | Dtype::I8 | Dtype::U8 => 1,
            Dtype::I16 | Dtype::U16 => 2,
            Dtype::I32 | Dtype::U32 | Dtype::F32 => 4,
            Dtype::I64 | Dtype::U64 | Dtype::F64 => 8,
        }
    }

    pub fn is_integer(self) -> bool {
        !matches!(self, Dtype::Bool | Dtype::F32 | Dtype::F64)
    }

    pub fn is_float(self) -> bool {
        matches!(self, Dtype::F32 | Dtype::F64)
    }
}

/// Array elements in storage order (C or Fortran, see [`NpyArray::fortran_order`]).
#[derive(Clone, Debug, PartialEq)]
pub enum NpyData {
    Bool(Vec<bool>),
    I8(Vec<i8>),
    I16(Vec<i16>),
    I32(Vec<i32>),
    I64(Vec<i64>),
    U8(Vec<u8>),
    U16(Vec<u16>),
    U32(Vec<u32>),
    U64(Vec<u64>),
    F32(Vec<f32>),
    F64(Vec<f64>),
}

macro_rules! each_variant {
    ($data:expr, $v:ident => $body:expr) => {
        match $data {
            NpyData::Bool($v) => $body,
            NpyData::I8($v) => $body,
            NpyData::I16($v) => $body,
            NpyData::I32($v) => $body,
            NpyData::I64($v) => $body,
            NpyData::U8($v) => $body,
            NpyData::U16($v) => $body,
            NpyData::U32($v) => $body,
            NpyData::U64($v) => $body,
            NpyData::F32($v) => $body,
            NpyData::F64($v) => $body,
        }
    };
}

impl NpyData {
    pub fn dtype(&self) -> Dtype {
        match self {
            NpyData::Bool(_) => Dtype::Bool,
            NpyData::I8(_) => Dtype::I8,
            NpyData::I16(_) => Dtype::I16,
            NpyData::I32(_) => Dtype::I32,
            NpyData::I64(_) => Dtype::I64,
            NpyData::U8(_) => Dtype::U8,
            NpyData::U16(_) => Dtype::U16,
            NpyData::U32(_) => Dtype::U32,
            NpyData::U64(_) => Dtype::U64,
            NpyData::F32(_) => Dtype::F32,
            NpyData::F64(_) => Dtype::F64,
        }
    }

    pub fn len(&self) -> usize {
        each_variant!(self, v => v.len())
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Every element as f64 (exact for f32 and for integers up to 2^53).
    pub fn to_f64(&self) -> Vec<f64> {
        match self {
            NpyData::Bool(v) => v.iter().map(|&b| f64::from(u8::from(b))).collect(),
            NpyData::I8(v) => v.iter().map(|&x| f64::from(x)).collect(),
            NpyData::I16(v) => v.iter().map(|&x| f64::from(x)).collect(),
            NpyData::I32(v) => v.iter().map(|&x| f64::from(x)).collect(),
            NpyData::I64(v) => v.iter().map(|&x| x as f64).collect(),
            NpyData::U8(v) => v.iter().map(|&x| f64::from(x)).collect(),
            NpyData::U16(v) => v.iter().map(|&x| f64::from(x)).collect(),
            NpyData::U32(v) => v.iter().map(|&x| f64::from(x)).collect(),
            NpyData::U64(v) => v.iter().map(|&x| x as f64).collect(),
            NpyData::F32(v) => v.iter().map(|&x| f64::from(x)).collect(),
            NpyData::F64(v) => v.clone(),
        }
    }

    /// Every element as i128 for integer dtypes (`None` for bool and floats).
    fn to_i128(&self) -> Option<Vec<i128>> {
        Some(match self {
            NpyData::I8(v) => v.iter().map(|&x| i128::from(x)).collect(),
            NpyData::I16(v) => v.iter().map(|&x| i128::from(x)).collect(),
            NpyData::I32(v) => v.iter().map(|&x| i128::from(x)).collect(),
            NpyData::I64(v) => v.iter().map(|&x| i128::from(x)).collect(),
            NpyData::U8(v) => v.iter().map(|&x| i128::from(x)).collect(),
            NpyData::U16(v) => v.iter().map(|&x| i128::from(x)).collect(),
            NpyData::U32(v) => v.iter().map(|&x| i128::from(x)).collect(),
            NpyData::U64(v) => v.iter().map(|&x| i128::from(x)).collect(),
            NpyData::Bool(_) | NpyData::F32(_) | NpyData::F64(_) => return None,
        })
    }

    /// Little-endian element bytes in storage order.
    fn to_le_bytes(&self) -> Vec<u8> {
        let mut out = Vec::with_capacity(self.len() * self.dtype().size_bytes());
        match self {
            NpyData::Bool(v) => out.extend(v.iter().map(|&b| u8::from(b))),
            NpyData::I8(v) => v.iter().for_each(|x| out.extend(x.to_le_bytes())),
            NpyData::I16(v) => v.iter().for_each(|x| out.extend(x.to_le_bytes())),
            NpyData::I32(v) => v.iter().for_each(|x| out.extend(x.to_le_bytes())),
            NpyData::I64(v) => v.iter().for_each(|x| out.extend(x.to_le_bytes())),
            NpyData::U8(v) => out.extend_from_slice(v),
            NpyData::U16(v) => v.iter().for_each(|x| out.extend(x.to_le_bytes())),
            NpyData::U32(v) => v.iter().for_each(|x| out.extend(x.to_le_bytes())),
            NpyData::U64(v) => v.iter().for_each(|x| out.extend(x.to_le_bytes())),
            NpyData::F32(v) => v.iter().for_each(|x| out.extend(x.to_le_bytes())),
            NpyData::F64(v) => v.iter().for_each(|x| out.extend(x.to_le_bytes())),
        }
        out
    }
}

/// One `.npy` array: shape, memory order and the elements in storage order.
#[derive(Clone, Debug, PartialEq)]
pub struct NpyArray {
    /// NumPy shape; empty for a 0-d scalar.
    pub shape: Vec<usize>,
    /// Column-major storage (NumPy `fortran_order`): element (r, c) of a 2-d array sits at
    /// `c * rows + r` instead of `r * cols + c`.
    pub fortran_order: bool,
    pub data: NpyData,
}

impl NpyArray {
    /// An array, checking that `data` holds exactly `shape.product()` elements.
    pub fn new(shape: Vec<usize>, fortran_order: bool, data: NpyData) -> Result<Self> {
        let n: usize = shape.iter().product();
        if n != data.len() {
            return Err(Error::msg(format!(
                "npy array of shape {} needs {n} elements, got {}",
                shape_text(&shape),
                data.len()
            )));
        }
        Ok(Self {
            shape,
            fortran_order,
            data,
        })
    }

    /// A 0-d array (`numpy.array(x)`).
    pub fn scalar(data: NpyData) -> Self {
        debug_assert_eq!(data.len(), 1);
        Self {
            shape: vec![],
            fortran_order: false,
            data,
        }
    }

    /// A 1-d array of shape (N,).
    pub fn vector(data: NpyData) -> Self {
        Self {
            shape: vec![data.len()],
            fortran_order: false,
            data,
        }
    }

    /// A Fortran-order (rows, N) array from its columns concatenated (column c = record c).
    pub fn fortran_columns(rows: usize, data: NpyData) -> Result<Self> {
        if rows == 0 || !data.len().is_multiple_of(rows) {
            return Err(Error::msg(format!(
                "{} elements do not split into columns of {rows}",
                data.len()
            )));
        }
        let cols = data.len() / rows;
        Self::new(vec![rows, cols], true, data)
    }

    pub fn dtype(&self) -> Dtype {
        self.data.dtype()
    }

    /// The storage index of element (r, c) of a 2-d array.
    fn index2(&self, r: usize, c: usize) -> usize {
        let (rows, cols) = (self.shape[0], self.shape[1]);
        if self.fortran_order {
            c * rows + r
        } else {
            r * cols + c
        }
    }
}

/// `(4, 4956)`, `(1081,)`, `()` — NumPy's tuple notation.
pub fn shape_text(shape: &[usize]) -> String {
    match shape {
        [] => "()".to_string(),
        [n] => format!("({n},)"),
        _ => format!(
            "({})",
            shape
                .iter()
                .map(|d| d.to_string())
                .collect::<Vec<_>>()
                .join(", ")
        ),
    }
}

/// The exact bytes `numpy.save` writes for `array` (format version 1.0).
pub fn npy_bytes(array: &NpyArray) -> Vec<u8> {
    let fortran = if array.fortran_order { "True" } else { "False" };
    let mut header = format!(
        "{{'descr': '{}', 'fortran_order': {fortran}, 'shape': {}, }}",
        array.dtype().descr(),
        shape_text(&array.shape)
    );
    // NumPy ≥ 1.24 leaves room to grow the streaming axis in place (GROWTH_AXIS_MAX_DIGITS).
    if !array.shape.is_empty() {
        let axis = if array.fortran_order {
            array.shape.len() - 1
        } else {
            0
        };
        let digits = array.shape[axis].to_string().len();
        header.push_str(&" ".repeat(21usize.saturating_sub(digits)));
    }
    // Magic (6) + version (2) + u16 length (2) + text + '\n', padded to 64 bytes; NumPy adds a
    // full 64 when already aligned.
    let hlen = header.len() + 1;
    let padlen = 64 - ((10 + hlen) % 64);
    header.push_str(&" ".repeat(padlen));
    header.push('\n');
    let mut out = Vec::with_capacity(10 + header.len() + array.data.len() * 8);
    out.extend_from_slice(b"\x93NUMPY\x01\x00");
    // Headers here are < 200 bytes; version 1.0's u16 length always suffices.
    out.extend_from_slice(&(header.len() as u16).to_le_bytes());
    out.extend_from_slice(header.as_bytes());
    out.extend_from_slice(&array.data.to_le_bytes());
    out
}

/// Parses one `.npy` file held in memory; `Err` holds the reason (no path).
pub fn parse_npy(bytes: &[u8]) -> std::result::Result<NpyArray, String> {
    check_npy_header_len(bytes)?;
    let mut rest = bytes;
    let header =
        npyz::NpyHeader::from_reader(&mut rest).map_err(|e| format!("bad npy header: {e}"))?;
    let shape: Vec<usize> = header
        .shape()
        .iter()
        .map(|&d| usize::try_from(d).map_err(|_| "npy shape too large".to_string()))
        .collect::<std::result::Result<_, _>>()?;
    let n = shape
        .iter()
        .try_fold(1usize, |acc, &d| acc.checked_mul(d))
        .ok_or("npy shape too large")?;
    let npyz::DType::Plain(type_str) = header.dtype() else {
        return Err(format!(
            "unsupported npy dtype {} (structured)",
            header.dtype().descr()
        ));
    };
    let dtype = dtype_of(&type_str)?;
    let needed = n
        .checked_mul(dtype.size_bytes())
        .ok_or("npy shape too large")?;
    if rest.len() < needed {
        return Err(format!(
            "truncated npy data: shape {} of {} needs {needed} bytes, found {}",
            shape_text(&shape),
            dtype.name(),
            rest.len()
        ));
    }
    let fortran_order = header.order() == npyz::Order::Fortran && shape.len() > 1;
    let npy = npyz::NpyFile::with_header(header, &rest[..needed]);
    let data = read_data(npy, dtype).map_err(|e| format!("bad npy data: {e}"))?;
    Ok(NpyArray {
        shape,
        fortran_order,
        data,
    })
}

/// Errors when the header length a `.npy` file declares exceeds the bytes present (npyz
/// allocates the declared length before reading it, and versions 2 and 3 declare it as a u32:
/// 12 bytes could make it allocate 4 GiB; found by `fuzz/`, target `npy`), or when its
/// brackets nest too deep (see [`MAX_NPY_HEADER_NESTING`]).
pub fn check_npy_header_len(bytes: &[u8]) -> std::result::Result<(), String> {
    if !bytes.starts_with(b"\x93NUMPY") {
        return Ok(()); // npyz reports the bad magic string
    }
    let len_size = match bytes.get(6) {
        Some(1) => 2,
        Some(2 | 3) => 4,
        _ => return Ok(()), // npyz reports the unknown version
    };
    let Some(field) = bytes.get(8..8 + len_size) else {
        return Ok(()); // npyz reports the truncation
    };
    let declared = field
        .iter()
        .rev()
        .fold(0usize, |a, &b| (a << 8) | usize::from(b));
    let present = bytes.len() - (8 + len_size);
    if declared > present {
        return Err(format!(
            "truncated npy header: {declared} bytes declared, {present} present"
        ));
    }
    check_npy_header_nesting(&bytes[8 + len_size..8 + len_size + declared])
}

/// The deepest bracket nesting a `.npy` header may have: numpy writes a dict holding a shape
/// tuple (depth 2; a simple structured dtype, which gridslam refuses by name, depth 3).
pub const MAX_NPY_HEADER_NESTING: usize = 3;

/// Errors when the header's brackets nest deeper than [`MAX_NPY_HEADER_NESTING`]: npyz's
/// Python-literal parser backtracks exponentially in the depth (100 `[` took over 10 s, found
/// by `fuzz/`, target `npy`; under the fuzzer's instrumentation depth 5 took 6 ms, depth 7
/// 23 ms, each level about doubling).
fn check_npy_header_nesting(header: &[u8]) -> std::result::Result<(), String> {
    let mut depth = 0usize;
    for &b in header {
        match b {
            b'(' | b'[' | b'{' => {
                depth += 1;
                if depth > MAX_NPY_HEADER_NESTING {
                    return Err(format!(
                        "bad npy header: brackets nested more than {MAX_NPY_HEADER_NESTING} \
                         deep (a numpy header is a dict with a shape tuple)"
                    ));
                }
            }
            b')' | b']' | b'}' => depth = depth.saturating_sub(1),
            _ => {}
        }
    }
    Ok(())
}

fn dtype_of(ts: &npyz::TypeStr) -> std::result::Result<Dtype, String> {
    use npyz::TypeChar as C;
    let dtype = match (ts.type_char(), ts.size_field()) {
        (C::Bool, 1) => Dtype::Bool,
        (C::Int, 1) => Dtype::I8,
        (C::Int, 2) => Dtype::I16,
        (C::Int, 4) => Dtype::I32,
        (C::Int, 8) => Dtype::I64,
        (C::Uint, 1) => Dtype::U8,
        (C::Uint, 2) => Dtype::U16,
        (C::Uint, 4) => Dtype::U32,
        (C::Uint, 8) => Dtype::U64,
        (C::Float, 4) => Dtype::F32,
        (C::Float, 8) => Dtype::F64,
        _ => return Err(format!("unsupported npy dtype {ts}")),
    };
    Ok(dtype)
}

fn read_data(npy: npyz::NpyFile<&[u8]>, dtype: Dtype) -> std::io::Result<NpyData> {
    Ok(match dtype {
        Dtype::Bool => NpyData::Bool(npy.into_vec()?),
        Dtype::I8 => NpyData::I8(npy.into_vec()?),
        Dtype::I16 => NpyData::I16(npy.into_vec()?),
        Dtype::I32 => NpyData::I32(npy.into_vec()?),
        Dtype::I64 => NpyData::I64(npy.into_vec()?),
        Dtype::U8 => NpyData::U8(npy.into_vec()?),
        Dtype::U16 => NpyData::U16(npy.into_vec()?),
        Dtype::U32 => NpyData::U32(npy.into_vec()?),
        Dtype::U64 => NpyData::U64(npy.into_vec()?),
        Dtype::F32 => NpyData::F32(npy.into_vec()?),
        Dtype::F64 => NpyData::F64(npy.into_vec()?),
    })
}

/// Reads a single `.npy` file (e.g. `data/test_ranges.npy`).
pub fn read_npy(path: &Path) -> Result<NpyArray> {
    let bytes = std::fs::read(path).map_err(|e| Error::file(path, e))?;
    parse_npy(&bytes).map_err(|e| Error::file(path, e))
}

/// An `.npz` archive opened for reading (the whole file is held in memory).
pub struct NpzFile {
    path: PathBuf,
    zip: zip::ZipArchive<Cursor<Vec<u8>>>,
    names: Vec<String>,
    /// The most bytes one array may decompress to ([`limits::max_decompressed_bytes`]).
    limit: u64,
}

impl NpzFile {
    /// Opens `path`; a missing file or a corrupt zip is an error naming it.
    pub fn open(path: &Path) -> Result<Self> {
        let bytes = std::fs::read(path).map_err(|e| Error::file(path, e))?;
        Self::from_bytes(path, bytes)
    }

    /// Reads an archive already in memory; `path` is used in error messages. Each array
    /// decompresses to at most [`limits::max_decompressed_bytes`].
    pub fn from_bytes(path: &Path, bytes: Vec<u8>) -> Result<Self> {
        let limit = limits::max_decompressed_bytes()?;
        Self::from_bytes_limited(path, bytes, limit)
    }

    /// [`NpzFile::from_bytes`] with each array refused beyond `limit` decompressed bytes.
    pub fn from_bytes_limited(path: &Path, bytes: Vec<u8>, limit: u64) -> Result<Self> {
        let zip = zip::ZipArchive::new(Cursor::new(bytes))
            .map_err(|e| Error::file(path, format!("not a valid npz (zip) archive: {e}")))?;
        let names = zip
            .file_names()
            .filter_map(|n| n.strip_suffix(".npy"))
            .map(str::to_string)
            .collect::<Vec<_>>();
        Ok(Self {
            path: path.to_path_buf(),
            zip,
            names,
            limit,
        })
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Array names (zip entry names without `.npy`), in archive order.
    pub fn array_names(&self) -> &[String] {
        &self.names
    }

    pub fn contains(&self, name: &str) -> bool {
        self.names.iter().any(|n| n == name)
    }

    fn err(&self, msg: impl std::fmt::Display) -> Error {
        Error::file(&self.path, msg)
    }

    /// The raw `.npy` bytes of one array.
    pub fn npy_bytes(&mut self, name: &str) -> Result<Vec<u8>> {
        if !self.contains(name) {
            return Err(self.err(format!("missing array \"{name}\"")));
        }
        let path = self.path.clone();
        let entry_err = |e: &dyn std::fmt::Display| {
            Error::file(&path, format!("array \"{name}\": corrupt zip entry: {e}"))
        };
        let mut entry = self
            .zip
            .by_name(&format!("{name}.npy"))
            .map_err(|e| entry_err(&e))?;
        // The declared size only sizes the first allocation (it may be a lie): capped by what
        // the compressed size can inflate to (deflate: at most 1032:1) and by 64 MiB.
        let plausible = entry.compressed_size().saturating_mul(1032);
        let capacity = entry.size().min(plausible).min(self.limit).min(1 << 26);
        let mut bytes = Vec::with_capacity(capacity as usize);
        match limits::read_limited(&mut entry, self.limit, &mut bytes) {
            Ok(()) => Ok(bytes),
            Err(LimitedReadError::Io(e)) => Err(entry_err(&e)),
            Err(LimitedReadError::TooLarge) => Err(Error::file(
                &path,
                format!(
                    "array \"{name}\": {}",
                    limits::too_large("the zip entry", self.limit)
                ),
            )),
        }
    }

    /// One array, any dtype and shape.
    pub fn array(&mut self, name: &str) -> Result<NpyArray> {
        let bytes = self.npy_bytes(name)?;
        parse_npy(&bytes).map_err(|e| self.err(format!("array \"{name}\": {e}")))
    }

    fn expect_dtype(&self, name: &str, a: &NpyArray, ok: bool, expected: &str) -> Result<()> {
        if ok {
            Ok(())
        } else {
            Err(self.err(format!(
                "array \"{name}\" has dtype {}, expected {expected}",
                a.dtype().name()
            )))
        }
    }

    fn shape_err(&self, name: &str, a: &NpyArray, expected: &str) -> Error {
        self.err(format!(
            "array \"{name}\" has shape {}, expected {expected}",
            shape_text(&a.shape)
        ))
    }

    /// A single number: shape `()`, `(1,)` or `(1, 1)` (the course stores `angle_increment`
    /// as `[[x]]`), float or integer dtype.
    pub fn scalar_f64(&mut self, name: &str) -> Result<f64> {
        let a = self.array(name)?;
        self.expect_dtype(
            name,
            &a,
            a.dtype() != Dtype::Bool,
            "a float or integer type",
        )?;
        if a.data.len() != 1 || a.shape.iter().any(|&d| d != 1) {
            return Err(self.shape_err(name, &a, "() (a single value)"));
        }
        Ok(a.data.to_f64()[0])
    }

    /// A single integer: shape `()`, `(1,)` or `(1, 1)`, integer dtype, or a float holding a
    /// whole number.
    pub fn scalar_i64(&mut self, name: &str) -> Result<i64> {
        let a = self.array(name)?;
        if a.data.len() != 1 || a.shape.iter().any(|&d| d != 1) {
            return Err(self.shape_err(name, &a, "() (a single value)"));
        }
        if let Some(v) = a.data.to_i128() {
            return i64::try_from(v[0])
                .map_err(|_| self.err(format!("array \"{name}\": {} is out of range", v[0])));
        }
        let x = a.data.to_f64()[0];
        if a.dtype().is_float() && x.fract() == 0.0 && x.abs() < 9.0e15 {
            Ok(x as i64)
        } else {
            Err(self.err(format!(
                "array \"{name}\" holds {x} ({}), expected an integer",
                a.dtype().name()
            )))
        }
    }

    /// A 1-d float64 array of shape (N,) (singleton axes such as (1, N) are accepted).
    pub fn vector_f64(&mut self, name: &str) -> Result<Vec<f64>> {
        let a = self.array(name)?;
        // float32 would silently ruin unix time stamps (~128 s resolution), so float64 only.
        self.expect_dtype(name, &a, a.dtype() == Dtype::F64, "float64")?;
        if a.shape.iter().filter(|&&d| d != 1).count() > 1 || a.shape.is_empty() {
            return Err(self.shape_err(name, &a, "(N,)"));
        }
        Ok(a.data.to_f64())
    }

    /// A (R, N) array and its N (C or Fortran order).
    fn columns<const R: usize>(&mut self, name: &str) -> Result<(NpyArray, usize)> {
        let a = self.array(name)?;
        if a.shape.len() != 2 || a.shape[0] != R {
            return Err(self.shape_err(name, &a, &format!("({R}, N)")));
        }
        let n = a.shape[1];
        Ok((a, n))
    }

    /// A float64 array of shape (R, N) as N columns `[f64; R]` (the IMU's (3, N)).
    pub fn columns_f64<const R: usize>(&mut self, name: &str) -> Result<Vec<[f64; R]>> {
        let (a, n) = self.columns::<R>(name)?;
        self.expect_dtype(name, &a, a.dtype() == Dtype::F64, "float64")?;
        let flat = a.data.to_f64();
        Ok((0..n)
            .map(|c| std::array::from_fn(|r| flat[a.index2(r, c)]))
            .collect())
    }

    /// An integer array of shape (R, N) as N columns `[i16; R]` (the encoders' (4, N)); other
    /// integer dtypes are accepted when every value fits in int16.
    pub fn columns_i16<const R: usize>(&mut self, name: &str) -> Result<Vec<[i16; R]>> {
        let (a, n) = self.columns::<R>(name)?;
        let Some(flat) = a.data.to_i128() else {
            return Err(self.err(format!(
                "array \"{name}\" has dtype {}, expected int16",
                a.dtype().name()
            )));
        };
        if let Some(bad) = flat.iter().find(|&&v| i16::try_from(v).is_err()) {
            return Err(self.err(format!(
                "array \"{name}\": value {bad} does not fit in int16"
            )));
        }
        Ok((0..n)
            .map(|c| std::array::from_fn(|r| flat[a.index2(r, c)] as i16))
            .collect())
    }

    /// A float array of shape (B, N) (any B ≥ 1) as N columns of B values, as f32
    /// (the Hokuyo `ranges`: rows = beams, columns = scans).
    pub fn matrix_columns_f32(&mut self, name: &str) -> Result<Vec<Vec<f32>>> {
        let a = self.array(name)?;
        self.expect_dtype(name, &a, a.dtype().is_float(), "float32 or float64")?;
        if a.shape.len() != 2 || a.shape[0] == 0 {
            return Err(self.shape_err(name, &a, "(beams, N)"));
        }
        let (rows, cols) = (a.shape[0], a.shape[1]);
        let column = |c: usize| -> Vec<f32> {
            (0..rows)
                .map(|r| match &a.data {
                    NpyData::F32(v) => v[a.index2(r, c)],
                    // The course stores float32-rounded metres as float64: exact.
                    NpyData::F64(v) => v[a.index2(r, c)] as f32,
                    _ => f32::NAN,
                })
                .collect()
        };
        Ok((0..cols).map(column).collect())
    }
}

/// Builds an `.npz` in memory and writes it atomically on [`NpzWriter::finish`]: DEFLATE
/// entries named `{name}.npy` with NumPy's exact `.npy` bytes and the 1980-01-01 time stamp
/// NumPy's zipfile uses, so output is byte-for-byte reproducible.
pub struct NpzWriter {
    path: PathBuf,
    zip: zip::ZipWriter<Cursor<Vec<u8>>>,
}

impl NpzWriter {
    pub fn new(path: &Path) -> Self {
        Self {
            path: path.to_path_buf(),
            zip: zip::ZipWriter::new(Cursor::new(Vec::new())),
        }
    }

    pub fn add(&mut self, name: &str, array: &NpyArray) -> Result<()> {
        let options = zip::write::SimpleFileOptions::default()
            .compression_method(zip::CompressionMethod::Deflated)
            .last_modified_time(zip::DateTime::default())
            .unix_permissions(0o644);
        self.zip
            .start_file(format!("{name}.npy"), options)
            .map_err(|e| Error::file(&self.path, e))?;
        self.zip
            .write_all(&npy_bytes(array))
            .map_err(|e| Error::file(&self.path, e))
    }

    /// Writes the archive to its path (via a temporary file and rename).
    pub fn finish(self) -> Result<()> {
        let bytes = self
            .zip
            .finish()
            .map_err(|e| Error::file(&self.path, e))?
            .into_inner();
        crate::base::atomic::write_file(&self.path, &bytes)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn header_matches_numpy_layout() {
        // numpy 2.2: np.save of np.zeros((4, 4956), np.int16, order='F') has a 118-byte header.
        let a = NpyArray::fortran_columns(4, NpyData::I16(vec![0; 4 * 4956])).unwrap();
        let b = npy_bytes(&a);
        let hlen = u16::from_le_bytes([b[8], b[9]]) as usize;
        assert_eq!(hlen, 118);
        assert_eq!((10 + hlen) % 64, 0);
        let text = std::str::from_utf8(&b[10..10 + hlen]).unwrap();
        assert!(text.starts_with("{'descr': '<i2', 'fortran_order': True, 'shape': (4, 4956), }"));
        assert!(text.ends_with(" \n"));
    }

    #[test]
    fn round_trip_scalars_and_orders() {
        let s = NpyArray::scalar(NpyData::I64(vec![30]));
        assert_eq!(parse_npy(&npy_bytes(&s)).unwrap(), s);
        let m = NpyArray::new(
            vec![2, 3],
            false,
            NpyData::F32(vec![1., 2., 3., 4., 5., 6.]),
        )
        .unwrap();
        let back = parse_npy(&npy_bytes(&m)).unwrap();
        assert_eq!(back, m);
        assert_eq!(back.data.to_f64()[back.index2(1, 0)], 4.0);
        let f =
            NpyArray::new(vec![2, 3], true, NpyData::F32(vec![1., 4., 2., 5., 3., 6.])).unwrap();
        let back = parse_npy(&npy_bytes(&f)).unwrap();
        assert_eq!(back.data.to_f64()[back.index2(1, 0)], 4.0);
    }

    #[test]
    fn truncated_npy_is_an_error() {
        let a = NpyArray::vector(NpyData::F64(vec![1.0; 100]));
        let b = npy_bytes(&a);
        for cut in [0, 5, 20, 127, 128, 500, b.len() - 1] {
            assert!(parse_npy(&b[..cut]).is_err(), "cut {cut}");
        }
    }
}
