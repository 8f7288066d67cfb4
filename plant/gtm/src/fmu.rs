//! `gtm fmu`: packs the plant as an FMI 2.0 (or, `--fmi 3`, 3.0) co-simulation FMU
//! (`gtm_fmu::package`), from the shared library `gtm_fmu.so` built beside `gtm` by `cargo
//! build --release --workspace`.

use std::path::{Path, PathBuf};

use gtm_fmu::description::{guid, FmiVersion, MODEL_IDENTIFIER};

use super::fly::sibling;
use super::CliError;

/// Writes the FMU of FMI `version` to `out` from `library` (the `gtm_fmu` shared library beside
/// `gtm` when absent; it exports both versions' functions); returns the printed summary.
pub fn run_fmu(out: &Path, library: Option<&Path>, version: FmiVersion) -> Result<String, CliError> {
    let library: PathBuf = match library {
        Some(p) => p.to_path_buf(),
        None => sibling(&format!("lib{MODEL_IDENTIFIER}.so"))?,
    };
    let packed =
        gtm_fmu::package::pack(out, &library, version).map_err(|e| CliError::output("gtm fmu", e))?;
    Ok(format!(
        "wrote {} ({} bytes): FMI {} co-simulation, GUID {}, {} variables ({} outputs), {} from {}\n",
        out.display(),
        packed.bytes,
        if version == FmiVersion::V2 { "2.0" } else { "3.0" },
        guid(),
        packed.variables.0,
        packed.variables.1,
        packed.binary_path,
        library.display()
    ))
}
