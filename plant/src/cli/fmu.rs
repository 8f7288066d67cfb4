//! `gtm fmu`: packs the plant as an FMI 2.0 (or, `--fmi 3`, 3.0) co-simulation FMU.
//!
//! The archive holds `modelDescription.xml` (from `plant::fmi`), the shared library
//! `binaries/linux64/gtm_fmu.so` (the `gtm-fmu` crate, built beside `gtm` by `cargo build
//! --release --workspace`) and the notional GTM data set in `resources/`.

use std::path::{Path, PathBuf};

use super::fly::sibling;
use super::zip::archive;
use super::CliError;
use crate::data::GTM_NOTIONAL_JSON;
use crate::fmi::{model_description, FmiVersion, MODEL_IDENTIFIER};

fn fail(what: &Path, reason: impl std::fmt::Display) -> CliError {
    CliError::Output { path: what.display().to_string(), reason: reason.to_string() }
}

/// The FMI platform directory of this build.
fn platform(version: FmiVersion) -> Result<&'static str, CliError> {
    if cfg!(all(target_os = "linux", target_arch = "x86_64")) {
        Ok(version.linux_platform())
    } else {
        Err(CliError::Output {
            path: "gtm fmu".into(),
            reason: "the FMU is packed for x86_64 Linux only".into(),
        })
    }
}

/// Writes the FMU of FMI `version` to `out` from `library` (the `gtm_fmu` shared library beside
/// `gtm` when absent; it exports both versions' functions); returns the printed summary.
pub fn run_fmu(out: &Path, library: Option<&Path>, version: FmiVersion) -> Result<String, CliError> {
    let library: PathBuf = match library {
        Some(p) => p.to_path_buf(),
        None => sibling(&format!("lib{MODEL_IDENTIFIER}.so"))?,
    };
    let binary = std::fs::read(&library).map_err(|e| fail(&library, e))?;
    let xml = model_description(version);
    let binary_path = format!("binaries/{}/{MODEL_IDENTIFIER}.so", platform(version)?);
    let zip = archive(&[
        ("modelDescription.xml", xml.as_bytes()),
        (&binary_path, &binary),
        ("resources/gtm_notional.json", GTM_NOTIONAL_JSON.as_bytes()),
    ])
    .map_err(|e| fail(out, e))?;
    if let Some(dir) = out.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(|e| fail(dir, e))?;
    }
    std::fs::write(out, &zip).map_err(|e| fail(out, e))?;
    let variables = crate::fmi::variables();
    Ok(format!(
        "wrote {} ({} bytes): FMI {} co-simulation, GUID {}, {} variables ({} outputs), {binary_path} from {}\n",
        out.display(),
        zip.len(),
        if version == FmiVersion::V2 { "2.0" } else { "3.0" },
        crate::fmi::guid(),
        variables.len(),
        variables.iter().filter(|v| v.causality == crate::fmi::Causality::Output).count(),
        library.display()
    ))
}
