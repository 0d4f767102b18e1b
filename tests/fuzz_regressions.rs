//! Inputs found by the fuzz targets (`fuzz/`, see `fuzz/README.md`) that crashed a reader or made
//! it accept a broken value, each written inline. Every one must now give a one-line error
//! naming the cause.

use gridslam::dataset::clouds::parse_mat_cloud;
use gridslam::graph::g2o::{self, AnyG2o};
use std::path::Path;

fn err_text<T: std::fmt::Debug>(r: gridslam::Result<T>) -> String {
    let e = r.expect_err("expected an error").to_string();
    assert!(!e.contains('\n'), "error must be one line: {e}");
    e
}

/// The 128-byte MAT-file header of `model.mat` (116 bytes of text, 8 bytes of subsystem
/// offset, version 0x0100, endian indicator `IM`).
fn mat_header() -> Vec<u8> {
    let mut h =
        b"MATLAB 5.0 MAT-file, Platform: GLNXA64, Created on: Thu Apr  7 23:04:17 2016".to_vec();
    h.resize(116, b' ');
    h.extend_from_slice(&[0; 8]);
    h.extend_from_slice(&[0x00, 0x01, b'I', b'M']);
    h
}

/// fuzz target `mat`, crash-e4882a8d: a dimensions sub-element claiming 0xffffffff bytes. The
/// `matfile` crate rounded that size up to a multiple of 8 without overflow checks: a panic
/// ("attempt to multiply with overflow", matfile 0.5 parse.rs:185) where overflow checks are
/// on, garbage sizes and a meaningless error (`Tag`) where they are off.
#[test]
fn mat_element_size_beyond_the_file_is_an_error() {
    let mut bytes = mat_header();
    bytes.extend_from_slice(&[
        0x0e, 0x00, 0x00, 0x00, 0xb8, 0x01, 0x00, 0x00, // miMATRIX, 440 bytes
        0x06, 0x00, 0x00, 0x00, 0x08, 0x00, 0x00, 0x00, // miUINT32 array flags, 8 bytes
        0x06, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, // mxDOUBLE_CLASS
        0x05, 0x00, 0x00, 0x00, 0xff, 0xff, 0xff,
        0xff, // miINT32 dimensions, 4294967295 bytes
        0xff, 0xff, 0x08, 0x00, 0x00, 0x00, 0x03, 0x00, 0x00, 0x00, 0x10, 0x00, 0x00, 0x00, 0x01,
        0x00, 0x00, 0x00, 0x05, 0x00, 0x00, 0x00, b'M', b'd', b'A', b't', b'a', 0x00,
    ]);
    bytes.resize(128 + 8 + 440, 0);
    let e = err_text(parse_mat_cloud(
        Path::new("model.mat"),
        &bytes[..],
        "Mdata",
        1e-3,
    ));
    assert!(
        e.starts_with("model.mat: not a readable MAT-file: data element of 4294967295 bytes"),
        "{e}"
    );
}

/// The reader that replaced `matfile` still reads a plain (uncompressed) double matrix.
#[test]
fn mat_plain_double_matrix_reads() {
    let mut bytes = mat_header();
    let mut matrix = Vec::new();
    matrix.extend_from_slice(&[6, 0, 0, 0, 8, 0, 0, 0, 6, 0, 0, 0, 0, 0, 0, 0]); // flags
    matrix.extend_from_slice(&[5, 0, 0, 0, 8, 0, 0, 0, 3, 0, 0, 0, 2, 0, 0, 0]); // (3, 2)
    matrix.extend_from_slice(&[
        1, 0, 0, 0, 5, 0, 0, 0, b'M', b'd', b'a', b't', b'a', 0, 0, 0,
    ]);
    matrix.extend_from_slice(&[9, 0, 0, 0, 48, 0, 0, 0]); // miDOUBLE, 6 values
    for v in [1000.0f64, 2000.0, 3000.0, -1.0, -2.0, -3.0] {
        matrix.extend_from_slice(&v.to_le_bytes());
    }
    bytes.extend_from_slice(&[14, 0, 0, 0]);
    bytes.extend_from_slice(&(matrix.len() as u32).to_le_bytes());
    bytes.extend_from_slice(&matrix);
    let points = parse_mat_cloud(Path::new("m.mat"), &bytes[..], "Mdata", 1e-3).unwrap();
    assert_eq!(points.len(), 2);
    assert_eq!((points[0].x, points[0].y, points[0].z), (1.0, 2.0, 3.0));
    assert_eq!(
        (points[1].x, points[1].y, points[1].z),
        (-0.001, -0.002, -0.003)
    );
    let e = err_text(parse_mat_cloud(
        Path::new("m.mat"),
        &bytes[..],
        "other",
        1e-3,
    ));
    assert_eq!(e, "m.mat: no variable \"other\"");
}

/// fuzz target `g2o` (the written graph must read back): a zero quaternion was normalised to
/// NaN, so the reader returned a graph with a NaN rotation that its own writer's output then
/// failed to read ("non-finite value NaN").
#[test]
fn g2o_zero_quaternion_is_an_error() {
    let text = "VERTEX_SE3:QUAT 0 0 0 0 0 0 0 1\n\
                VERTEX_SE3:QUAT 1 1 0 0 0 0 0 0\n";
    let e = err_text(g2o::parse_g2o_any(Path::new("z.g2o"), text));
    assert_eq!(
        e,
        "z.g2o: line 2: VERTEX_SE3:QUAT: quaternion (0, 0, 0, 0) has norm 0, cannot be normalised"
    );
    let edge = "EDGE_SE3:QUAT 0 1 1 0 0 0 0 0 0 1 0 0 0 0 0 1 0 0 0 0 1 0 0 0 1 0 0 1 0 1\n";
    let e = err_text(g2o::parse_g2o_any(Path::new("z.g2o"), edge));
    assert!(
        e.starts_with("z.g2o: line 1: EDGE_SE3:QUAT: quaternion (0, 0, 0, 0)"),
        "{e}"
    );
    // Components whose squares overflow: no finite norm either.
    let big = "VERTEX_SE3:QUAT 0 0 0 0 1e200 0 0 1e200\n";
    let e = err_text(g2o::parse_g2o_any(Path::new("z.g2o"), big));
    assert!(e.contains("has norm inf"), "{e}");
    // A valid unnormalised quaternion still reads.
    let ok = "VERTEX_SE3:QUAT 0 0 0 0 0 0 0 2\n";
    assert!(matches!(
        g2o::parse_g2o_any(Path::new("z.g2o"), ok),
        Ok(AnyG2o::Se3(_))
    ));
}

/// fuzz target `npy`, oom-de672e20: a version-2 header declaring 1669005430 header bytes in a
/// 144-byte file. npyz allocated the declared length (1.6 GB) before reading it; the first 16
/// bytes of the input are enough.
#[test]
fn npy_header_longer_than_the_file_is_refused_before_allocating() {
    let bytes: &[u8] = b"\x93NUMPY\x02\x00\x76\x00\x7b\x63\x64\x73\x27\x21";
    let e = gridslam::dataset::npz::parse_npy(bytes).unwrap_err();
    assert_eq!(
        e,
        "truncated npy header: 1669005430 bytes declared, 4 present"
    );
    let e = err_text(gridslam::dataset::clouds::parse_npy_cloud(
        Path::new("0.npy"),
        bytes,
    ));
    assert_eq!(
        e,
        "0.npy: truncated npy header: 1669005430 bytes declared, 4 present"
    );
}

/// fuzz target `npy`, timeout-e85ee3e6: a 347-byte file whose 118-byte version-1 header opens
/// `{` and then 106 `[`. npyz's Python-literal parser (py_literal, pest) backtracks
/// exponentially in the nesting depth: over 10 s (libFuzzer's timeout) on this one header.
/// Brackets nested deeper than 3 are now refused before npyz sees the header.
#[test]
fn npy_header_nested_deeply_is_refused_before_parsing() {
    let bytes: &[u8] = &[
        0x93, 0x4e, 0x55, 0x4d, 0x50, 0x59, 0x01, 0x00, 0x76, 0x00, 0x7b, 0x5b, 0x5b, 0x5b, 0x5b,
        0x5b, 0x5b, 0x5b, 0x5b, 0x5b, 0x5b, 0x5b, 0x5b, 0x5b, 0x5b, 0x5b, 0x5b, 0x5b, 0x5b, 0x5b,
        0x5b, 0x5b, 0x5b, 0x5b, 0x5b, 0x5b, 0x5b, 0x5b, 0x5b, 0x5b, 0x5b, 0x5b, 0x5b, 0x5b, 0x5b,
        0x5b, 0x5b, 0x5b, 0x5b, 0x5b, 0x5b, 0x5b, 0x5b, 0x5b, 0x5b, 0x5b, 0x5b, 0x5b, 0x5b, 0x5b,
        0x5b, 0x5b, 0x5b, 0x5b, 0x5b, 0x5b, 0x5b, 0x5b, 0x5b, 0x5b, 0x5b, 0x5b, 0x5b, 0x5b, 0x5b,
        0x5b, 0x5b, 0x5b, 0x5b, 0x5b, 0x5b, 0x5b, 0x5b, 0x5b, 0x5b, 0x5b, 0x5b, 0x5b, 0x5b, 0x5b,
        0x5b, 0x5b, 0x5b, 0x5b, 0x5b, 0x5b, 0x5b, 0x5b, 0x5b, 0x5b, 0x5b, 0x5b, 0x5b, 0x5b, 0x5b,
        0x5b, 0x5b, 0x5b, 0x5b, 0x5b, 0x5b, 0x5b, 0x5b, 0x5b, 0x5b, 0x5b, 0x5b, 0x5b, 0x5b, 0x5b,
        0x5b, 0x5b, 0x27, 0x64, 0x65, 0x73, 0x63, 0x72, 0x27, 0x3a, 0x20, 0x27, 0x3c, 0x66, 0x38,
        0x27, 0x2c, 0x20, 0x27, 0x66, 0x6f, 0x72, 0x74, 0x72, 0x61, 0x6e, 0x5f, 0x6f, 0x72, 0x64,
        0x65, 0x72, 0x46, 0x61, 0x6c, 0x73, 0x65, 0x27, 0x3a, 0x20, 0x46, 0x61, 0x6c, 0x73, 0x65,
        0x2c, 0x20, 0x27, 0x73, 0x2d, 0x2d, 0x2d, 0x2d, 0x2d, 0x2d, 0x2d, 0x2d, 0x2d, 0x2d, 0x2d,
        0x2d, 0x2d, 0x2d, 0x20, 0x20, 0x20, 0x20, 0x20, 0x20, 0x20, 0x20, 0x20, 0x20, 0x46, 0x46,
        0x46, 0x46, 0x46, 0x46, 0x46, 0x46, 0x46, 0x46, 0x46, 0x46, 0x46, 0x46, 0x46, 0x46, 0x46,
        0x46, 0x46, 0x46, 0x46, 0x46, 0x46, 0x46, 0x46, 0x46, 0x46, 0x46, 0x46, 0x46, 0x46, 0x46,
        0x46, 0x46, 0x46, 0x46, 0x46, 0x46, 0x46, 0x46, 0x46, 0x46, 0x46, 0x46, 0x46, 0x46, 0x46,
        0x46, 0x46, 0x46, 0x46, 0x46, 0x46, 0x46, 0x46, 0x46, 0x46, 0x46, 0x46, 0x46, 0x46, 0x46,
        0x46, 0x46, 0x46, 0x46, 0x46, 0x20, 0x20, 0x20, 0x20, 0x20, 0x20, 0x20, 0x20, 0x20, 0x20,
        0x20, 0x20, 0x20, 0x20, 0x20, 0x20, 0x20, 0x46, 0x61, 0x6c, 0x73, 0x65, 0x2c, 0x20, 0x27,
        0x73, 0x68, 0x0d, 0x0a, 0x65, 0x20, 0x20, 0x20, 0x20, 0x20, 0x20, 0x20, 0x20, 0x20, 0x20,
        0x20, 0x20, 0x20, 0x20, 0x20, 0x20, 0x20, 0x20, 0x20, 0x20, 0x20, 0x20, 0x20, 0x20, 0x00,
        0xa0, 0x43, 0x8b, 0x91, 0x3f, 0x00, 0x00, 0x00, 0xa0, 0x43, 0x8b, 0xf4, 0xe9, 0x26, 0xf3,
        0x3f, 0x00, 0x00, 0x00, 0x40, 0x0c, 0x02, 0xf3, 0x3f, 0x00, 0x00, 0x00, 0x40, 0x0c, 0x02,
        0xf3, 0x3f,
    ];
    assert_eq!(bytes.len(), 347);
    let start = std::time::Instant::now();
    let e = gridslam::dataset::npz::parse_npy(bytes).unwrap_err();
    assert!(start.elapsed().as_secs_f64() < 1.0, "{:?}", start.elapsed());
    assert_eq!(
        e,
        "bad npy header: brackets nested more than 3 deep (a numpy header is a dict with a \
         shape tuple)"
    );
    let e = err_text(gridslam::dataset::clouds::parse_npy_cloud(
        Path::new("1.npy"),
        bytes,
    ));
    assert!(
        e.starts_with("1.npy: bad npy header: brackets nested more than 3 deep"),
        "{e}"
    );
    // A real header (depth 2) still reads; a simple structured dtype (depth 3) is still
    // refused by name, not by its nesting.
    let ok = npy_with_header(
        "{'descr': '<f8', 'fortran_order': False, 'shape': (2,), }",
        &[1.5f64.to_le_bytes(), 2.5f64.to_le_bytes()].concat(),
    );
    let a = gridslam::dataset::npz::parse_npy(&ok).unwrap();
    assert_eq!(a.data.to_f64(), vec![1.5, 2.5]);
    let structured = npy_with_header(
        "{'descr': [('x', '<f8')], 'fortran_order': False, 'shape': (1,), }",
        &1.5f64.to_le_bytes(),
    );
    let e = gridslam::dataset::npz::parse_npy(&structured).unwrap_err();
    assert!(e.contains("structured"), "{e}");
}

/// A version-1 `.npy` file with `header` (padded as numpy pads it) and `payload`.
fn npy_with_header(header: &str, payload: &[u8]) -> Vec<u8> {
    let mut h = header.to_string();
    while !(10 + h.len() + 1).is_multiple_of(64) {
        h.push(' ');
    }
    h.push('\n');
    let mut bytes = b"\x93NUMPY\x01\x00".to_vec();
    bytes.extend((h.len() as u16).to_le_bytes());
    bytes.extend(h.as_bytes());
    bytes.extend(payload);
    bytes
}
