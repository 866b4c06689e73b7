//! Random numbers from the kernel (getrandom(2)): keys, and ids that must differ across restarts
//! of any process and of the vehicle (a counter or the clock would repeat after a reboot).

/// Fills `bytes` from the kernel's random source (blocks only until it is seeded at boot).
pub fn fill(bytes: &mut [u8]) -> std::io::Result<()> {
    let mut filled = 0;
    while filled < bytes.len() {
        let rest = &mut bytes[filled..];
        // SAFETY: `rest` is valid for writes of `rest.len()` bytes.
        let n = unsafe { libc::getrandom(rest.as_mut_ptr().cast(), rest.len(), 0) };
        if n < 0 {
            let error = std::io::Error::last_os_error();
            if error.kind() == std::io::ErrorKind::Interrupted {
                continue;
            }
            return Err(error);
        }
        filled += n as usize;
    }
    Ok(())
}

/// A random id, never 0 (0 means "none" in the stack's messages). The kernel's random source
/// cannot fail once seeded; where it does, the monotonic clock mixed with the pid stands in.
pub fn nonzero_u32() -> u32 {
    let mut bytes = [0u8; 4];
    let id = match fill(&mut bytes) {
        Ok(()) => u32::from_ne_bytes(bytes),
        Err(_) => {
            let mixed = crate::monotonic_ns() ^ (u64::from(std::process::id()) << 40);
            (mixed ^ (mixed >> 32)) as u32
        }
    };
    if id == 0 { 1 } else { id }
}

#[cfg(test)]
mod tests {
    #[test]
    fn ids_differ_and_are_never_zero() {
        let ids: Vec<u32> = (0..64).map(|_| super::nonzero_u32()).collect();
        assert!(ids.iter().all(|&id| id != 0));
        let mut unique = ids.clone();
        unique.sort_unstable();
        unique.dedup();
        // 64 draws of 32 bits: a repeat has odds of about 5e-7.
        assert!(unique.len() >= 63, "{ids:x?}");
        let mut key = [0u8; 32];
        super::fill(&mut key).unwrap();
        assert_ne!(key, [0u8; 32]);
    }
}
