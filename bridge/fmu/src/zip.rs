//! A minimal ZIP writer (stored entries, no compression) for the FMU archive: the FMI
//! standard asks for a ZIP file; every importer reads stored entries.
//!
//! Layout (APPNOTE.TXT 4.3): a local file header and the data per entry, then the central
//! directory and its end record. No ZIP64: an archive over 4 GiB is refused.

/// CRC-32 (IEEE 802.3, reflected, polynomial 0xEDB88320), as ZIP requires.
pub fn crc32(data: &[u8]) -> u32 {
    let mut table = [0u32; 256];
    for (n, entry) in table.iter_mut().enumerate() {
        let mut c = n as u32;
        for _ in 0..8 {
            c = if c & 1 != 0 { 0xEDB8_8320 ^ (c >> 1) } else { c >> 1 };
        }
        *entry = c;
    }
    !data.iter().fold(!0u32, |c, b| table[((c ^ u32::from(*b)) & 0xff) as usize] ^ (c >> 8))
}

/// The archive of `entries` (path inside the archive, contents), or why not.
pub fn archive(entries: &[(&str, &[u8])]) -> Result<Vec<u8>, String> {
    let mut out = Vec::new();
    let mut central = Vec::new();
    for (name, data) in entries {
        if name.contains('\\') || name.starts_with('/') {
            return Err(format!("'{name}': archive paths use '/' and are relative"));
        }
        let (size, offset) = (u32::try_from(data.len()), u32::try_from(out.len()));
        let (Ok(size), Ok(offset)) = (size, offset) else {
            return Err("the archive would exceed 4 GiB".into());
        };
        let crc = crc32(data);
        let name_len = name.len() as u16;
        // Local file header: version 2.0, no flags, stored, DOS time 1980-01-01 00:00.
        let fixed = |sig: u32, out: &mut Vec<u8>| {
            out.extend(sig.to_le_bytes());
        };
        fixed(0x0403_4b50, &mut out);
        for v in [20u16, 0, 0, 0, 0x21] {
            out.extend(v.to_le_bytes());
        }
        out.extend(crc.to_le_bytes());
        out.extend(size.to_le_bytes());
        out.extend(size.to_le_bytes());
        out.extend(name_len.to_le_bytes());
        out.extend(0u16.to_le_bytes());
        out.extend(name.as_bytes());
        out.extend_from_slice(data);
        // Central directory entry.
        fixed(0x0201_4b50, &mut central);
        for v in [20u16, 20, 0, 0, 0, 0x21] {
            central.extend(v.to_le_bytes());
        }
        central.extend(crc.to_le_bytes());
        central.extend(size.to_le_bytes());
        central.extend(size.to_le_bytes());
        for v in [name_len, 0, 0, 0, 0] {
            central.extend(v.to_le_bytes());
        }
        central.extend(0u32.to_le_bytes());
        central.extend(offset.to_le_bytes());
        central.extend(name.as_bytes());
    }
    let (count, start, size) = (entries.len() as u16, out.len() as u32, central.len() as u32);
    out.extend(central);
    out.extend(0x0605_4b50u32.to_le_bytes());
    for v in [0u16, 0, count, count] {
        out.extend(v.to_le_bytes());
    }
    out.extend(size.to_le_bytes());
    out.extend(start.to_le_bytes());
    out.extend(0u16.to_le_bytes());
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn crc_of_the_check_string() {
        assert_eq!(crc32(b"123456789"), 0xCBF4_3926);
    }

    #[test]
    fn python_reads_the_archive_back() {
        let zip = archive(&[("a.txt", b"hello"), ("dir/b.bin", &[0u8, 1, 2, 255])]).unwrap();
        let path = std::env::temp_dir().join(format!("gtm-zip-{}.zip", std::process::id()));
        std::fs::write(&path, &zip).unwrap();
        let script = format!(
            "import zipfile; z = zipfile.ZipFile({:?}); assert z.testzip() is None; \
             assert z.read('a.txt') == b'hello'; assert z.read('dir/b.bin') == bytes([0,1,2,255]); print('ok')",
            path.display().to_string()
        );
        let out = std::process::Command::new("python3").args(["-c", &script]).output().expect("python3");
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    }
}
