//! An `.npz` that inflates: `x.npy` of float32 zeros, honestly declared in the archive and the
//! `.npy` header, deflated to about a thousandth of its size (the "zip bomb" of issue 30). Used
//! by touchstone-data's mutation test and touchstone-cli's trust tests (which include this file).

use std::io::Write;
use std::path::Path;

/// A `.npy` version 1 header for `descr` and `shape` (a Python tuple), padded to 64 bytes.
fn npy_header(descr: &str, shape: &str) -> Vec<u8> {
    let mut dict = format!("{{'descr': '{descr}', 'fortran_order': False, 'shape': {shape}, }}");
    while (10 + dict.len() + 1) % 64 != 0 {
        dict.push(' ');
    }
    dict.push('\n');
    let mut h = b"\x93NUMPY\x01\x00".to_vec();
    h.extend((dict.len() as u16).to_le_bytes());
    h.extend(dict.as_bytes());
    h
}

/// Writes at `path` an archive whose `x.npy` is about `bytes` of zeros, shaped (N, 10, 4), and
/// whose `y.npy` holds N zero labels. Streams the zeros: nothing of that size is held.
pub fn write_inflating_npz(path: &Path, bytes: u64) {
    let cases = bytes / 160;
    let opts =
        zip::write::SimpleFileOptions::default().compression_method(zip::CompressionMethod::Deflated).compression_level(Some(1)).large_file(true);
    let mut z = zip::ZipWriter::new(std::io::BufWriter::new(std::fs::File::create(path).unwrap()));
    z.start_file("x.npy", opts).unwrap();
    z.write_all(&npy_header("<f4", &format!("({cases}, 10, 4)"))).unwrap();
    let zeros = vec![0u8; 4 << 20];
    let mut left = cases * 160;
    while left > 0 {
        let k = left.min(zeros.len() as u64) as usize;
        z.write_all(&zeros[..k]).unwrap();
        left -= k as u64;
    }
    z.start_file("y.npy", opts).unwrap();
    z.write_all(&npy_header("<i8", &format!("({cases},)"))).unwrap();
    let mut left = cases * 8;
    while left > 0 {
        let k = left.min(zeros.len() as u64) as usize;
        z.write_all(&zeros[..k]).unwrap();
        left -= k as u64;
    }
    z.finish().unwrap();
}
