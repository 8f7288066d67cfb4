//! Minimal writers for NumPy's `.npy` format (version 1.0) and CSV, for exported matrices.

use std::io::Write;
use std::path::Path;

use nalgebra::DMatrix;

use super::CliError;

fn output_error(path: &Path, e: std::io::Error) -> CliError {
    CliError::Output { path: path.display().to_string(), reason: e.to_string() }
}

/// The .npy header for `descr` and `shape`, padded so that the data start on a 64-byte boundary.
fn header(descr: &str, shape: &str) -> Vec<u8> {
    let mut dict = format!("{{'descr': '{descr}', 'fortran_order': False, 'shape': {shape}, }}");
    let unpadded = 10 + dict.len() + 1;
    dict.push_str(&" ".repeat((64 - unpadded % 64) % 64));
    dict.push('\n');
    let mut bytes = b"\x93NUMPY\x01\x00".to_vec();
    bytes.extend_from_slice(&(dict.len() as u16).to_le_bytes());
    bytes.extend_from_slice(dict.as_bytes());
    bytes
}

/// Writes a float64 matrix, C order.
pub fn write_matrix_npy(path: &Path, m: &DMatrix<f64>) -> Result<(), CliError> {
    let mut bytes = header("<f8", &format!("({}, {})", m.nrows(), m.ncols()));
    for i in 0..m.nrows() {
        for j in 0..m.ncols() {
            bytes.extend_from_slice(&m[(i, j)].to_le_bytes());
        }
    }
    std::fs::write(path, bytes).map_err(|e| output_error(path, e))
}

/// Writes a 1-D array of strings (NumPy unicode, UTF-32).
pub fn write_names_npy(path: &Path, names: &[String]) -> Result<(), CliError> {
    let width = names.iter().map(|n| n.chars().count()).max().unwrap_or(1).max(1);
    let mut bytes = header(&format!("<U{width}"), &format!("({},)", names.len()));
    for name in names {
        let mut count = 0;
        for c in name.chars() {
            bytes.extend_from_slice(&(c as u32).to_le_bytes());
            count += 1;
        }
        bytes.extend(std::iter::repeat_n(0u8, 4 * (width - count)));
    }
    std::fs::write(path, bytes).map_err(|e| output_error(path, e))
}

/// Writes a matrix as CSV, full precision, one row per line.
pub fn write_matrix_csv(path: &Path, m: &DMatrix<f64>) -> Result<(), CliError> {
    let mut file = std::fs::File::create(path).map_err(|e| output_error(path, e))?;
    for i in 0..m.nrows() {
        let row: Vec<String> = (0..m.ncols()).map(|j| format!("{:e}", m[(i, j)])).collect();
        writeln!(file, "{}", row.join(",")).map_err(|e| output_error(path, e))?;
    }
    Ok(())
}

/// Writes names one per line (a one-column CSV).
pub fn write_names_csv(path: &Path, names: &[String]) -> Result<(), CliError> {
    std::fs::write(path, names.join("\n") + "\n").map_err(|e| output_error(path, e))
}
