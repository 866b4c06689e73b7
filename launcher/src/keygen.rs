//! `auv keygen PATH`: a new MAVLink 2 signing key for the ground link, written where only its
//! owner can read it, with how to give the same key to the ground station.
//!
//! The file holds a passphrase: `auv-` and 32 random bytes in hex. The vehicle takes its
//! SHA-256 as the 32-byte signing key (`auv_telemetry::config::key_from_secret`), as
//! QGroundControl and MAVProxy derive theirs from the passphrase typed into them, so the same
//! text entered in all three gives the same key.

use std::io::Write;
use std::os::unix::fs::OpenOptionsExt;
use std::path::Path;

/// A new passphrase of 32 random bytes from the kernel.
pub fn new_passphrase() -> std::io::Result<String> {
    let mut bytes = [0u8; 32];
    auv_runtime::random::fill(&mut bytes)?;
    let mut text = String::with_capacity(4 + 64);
    text.push_str("auv-");
    for byte in bytes {
        text.push_str(&format!("{byte:02x}"));
    }
    Ok(text)
}

/// Writes a new passphrase to `path` (mode 0600; an existing file is never overwritten: a
/// vehicle and its ground stations would stop agreeing) and returns it.
pub fn write_key_file(path: &Path) -> anyhow::Result<String> {
    use anyhow::Context;
    let passphrase = new_passphrase().context("cannot read random bytes from the kernel")?;
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    }
    let mut file = std::fs::OpenOptions::new()
        .write(true)
        .create_new(true)
        .mode(0o600)
        .open(path)
        .with_context(|| {
            format!(
                "cannot create {} (an existing key is never overwritten: remove it first)",
                path.display()
            )
        })?;
    writeln!(file, "{passphrase}")
        .and_then(|()| file.sync_all())
        .with_context(|| format!("cannot write {}", path.display()))?;
    Ok(passphrase)
}

/// What `auv keygen` prints: where the key is and how to enter it elsewhere.
pub fn instructions(path: &Path, passphrase: &str) -> String {
    format!(
        "signing key written to {path} (mode 0600). Name it in the ground link's config:\n\
         \n  [signing]\n  key_file = \"{path}\"\n\
         \nand give the ground station the same passphrase:\n\
         \n  {passphrase}\n\
         \n- QGroundControl: Application Settings → MAVLink → Signing: paste it as the key.\
         \n- MAVProxy: `signing setup {passphrase}`, then `signing key {passphrase}` on later starts.\
         \n- pymavlink: mav.setup_signing(hashlib.sha256(b\"{passphrase}\").digest(), sign_outgoing=True)\n\
         \nKeep it secret: anyone with it can command the vehicle.",
        path = path.display()
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::os::unix::fs::PermissionsExt;

    #[test]
    fn a_key_file_is_new_private_random_and_never_overwritten() {
        let dir = std::env::temp_dir().join(format!("auv-keygen-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let path = dir.join("ground-link.key");
        let first = write_key_file(&path).unwrap();
        assert!(first.starts_with("auv-") && first.len() == 68, "{first}");
        assert!(first[4..].bytes().all(|b| b.is_ascii_hexdigit()));
        let mode = std::fs::metadata(&path).unwrap().permissions().mode() & 0o777;
        assert_eq!(mode, 0o600);
        assert_eq!(std::fs::read_to_string(&path).unwrap().trim(), first);
        let error = write_key_file(&path).unwrap_err();
        assert!(
            format!("{error:#}").contains("never overwritten"),
            "{error:#}"
        );
        assert_eq!(std::fs::read_to_string(&path).unwrap().trim(), first);
        let other = write_key_file(&dir.join("second.key")).unwrap();
        assert_ne!(first, other);
        let text = instructions(&path, &first);
        assert!(
            text.contains("QGroundControl") && text.contains("MAVProxy") && text.contains(&first)
        );
        let _ = std::fs::remove_dir_all(&dir);
    }
}
