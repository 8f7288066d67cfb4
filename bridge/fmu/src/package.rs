//! The FMU archive: `modelDescription.xml` ([`crate::description`]), the shared library under
//! `binaries/<platform>/gtm_fmu.so` and the notional GTM data set in `resources/`
//! (docs/runtime.md §7). `gtm fmu` calls [`pack`].

use std::path::Path;

use plant::data::GTM_NOTIONAL_JSON;

use crate::description::{self, model_description, Causality, FmiVersion, MODEL_IDENTIFIER};
use crate::zip::archive;

/// A packed FMU, for the caller to report.
pub struct Packed {
    /// The archive's size, bytes.
    pub bytes: usize,
    /// Where the library sits in the archive.
    pub binary_path: String,
    /// Variables in the description, and how many are outputs.
    pub variables: (usize, usize),
}

/// Packs the FMU of FMI `version` with the shared library `library` into `out`; the error
/// names the file and the reason.
pub fn pack(out: &Path, library: &Path, version: FmiVersion) -> Result<Packed, String> {
    let fail = |what: &Path, e: &dyn std::fmt::Display| format!("{}: {e}", what.display());
    if !cfg!(all(target_os = "linux", target_arch = "x86_64")) {
        return Err("gtm fmu: the FMU is packed for x86_64 Linux only".into());
    }
    let binary = std::fs::read(library).map_err(|e| fail(library, &e))?;
    let xml = model_description(version);
    let binary_path = format!("binaries/{}/{MODEL_IDENTIFIER}.so", version.linux_platform());
    let zip = archive(&[
        ("modelDescription.xml", xml.as_bytes()),
        (&binary_path, &binary),
        ("resources/gtm_notional.json", GTM_NOTIONAL_JSON.as_bytes()),
    ])
    .map_err(|e| fail(out, &e))?;
    if let Some(dir) = out.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(|e| fail(dir, &e))?;
    }
    std::fs::write(out, &zip).map_err(|e| fail(out, &e))?;
    let variables = description::variables();
    let outputs = variables.iter().filter(|v| v.causality == Causality::Output).count();
    Ok(Packed { bytes: zip.len(), binary_path, variables: (variables.len(), outputs) })
}
