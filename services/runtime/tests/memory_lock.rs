//! `auv_runtime::rt::lock_memory` locks the executable whole and everything else as it is
//! touched: after it, every mapping of the test binary is locked and resident, and some shared
//! library is locked but only partly resident (a plain `mlockall(MCL_CURRENT | MCL_FUTURE)`
//! makes every locked mapping resident whole). Its own test binary: the lock is process-wide.

/// One mapping of `/proc/self/smaps`: its file (or `[stack]`, `[heap]`, empty), size and
/// resident KiB, and whether it is locked (`lo` in its `VmFlags`).
#[derive(Debug)]
struct Mapping {
    name: String,
    size_kib: u64,
    rss_kib: u64,
    locked: bool,
}

fn mappings() -> Vec<Mapping> {
    let text = std::fs::read_to_string("/proc/self/smaps").unwrap();
    let mut out: Vec<Mapping> = Vec::new();
    for line in text.lines() {
        let mut fields = line.split_whitespace();
        let first = fields.next().unwrap_or("");
        let value = fields.clone().next().and_then(|v| v.parse::<u64>().ok());
        match first {
            "Size:" => out.last_mut().unwrap().size_kib = value.unwrap_or(0),
            "Rss:" => out.last_mut().unwrap().rss_kib = value.unwrap_or(0),
            "VmFlags:" => out.last_mut().unwrap().locked = fields.any(|f| f == "lo"),
            _ if first.contains('-') && !first.ends_with(':') => out.push(Mapping {
                name: fields.nth(4).unwrap_or("").to_owned(),
                size_kib: 0,
                rss_kib: 0,
                locked: false,
            }),
            _ => {}
        }
    }
    out
}

#[test]
fn the_executable_is_locked_whole_and_the_libraries_only_as_used() {
    if !auv_runtime::rt::lock_memory() {
        // Refused (no CAP_IPC_LOCK and a small RLIMIT_MEMLOCK): the service reports itself
        // rt_degraded (tests/tests/launcher.rs covers that path), and nothing is locked.
        assert!(
            mappings().iter().all(|m| !m.locked),
            "a refused lock locked"
        );
        eprintln!("mlockall refused here; the locked layout is not checked");
        return;
    }
    let maps = mappings();
    let exe = std::fs::read_link("/proc/self/exe").unwrap();
    let own: Vec<&Mapping> = maps
        .iter()
        .filter(|m| std::path::Path::new(&m.name) == exe)
        .collect();
    assert!(!own.is_empty());
    for m in &own {
        assert!(m.locked, "the executable's mappings are locked: {m:?}");
        assert_eq!(m.rss_kib, m.size_kib, "and resident whole: {m:?}");
    }
    // Every mapping is locked (MCL_CURRENT, MCL_FUTURE) ...
    assert!(
        maps.iter()
            .filter(|m| m.size_kib > 0
                && m.name != "[vsyscall]"
                && m.name != "[vvar]"
                && m.name != "[vvar_vclock]"
                && m.name != "[vdso]")
            .all(|m| m.locked),
        "every mapping is locked: {maps:?}"
    );
    // ... but under MCL_ONFAULT a library is resident only as far as it is used.
    assert!(
        maps.iter()
            .any(|m| m.name.contains(".so") && m.locked && m.rss_kib < m.size_kib),
        "libraries are locked only as used: {maps:?}"
    );
}
