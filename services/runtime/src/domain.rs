//! Domains: `--domain NAME` maps to an iceoryx2 prefix, so two stacks on one machine never see
//! each other.

use crate::bus_service::BusService;
use crate::error::BusError;
use iceoryx2::config::Config;
use iceoryx2::node::NodeView;
use iceoryx2::prelude::*;
use std::path::{Path, PathBuf};

/// How many connections of publishers that have gone each subscriber keeps while they still
/// hold samples it has not taken, or has borrowed (iceoryx2's
/// `subscriber_expired_connection_buffer`; its default is 128). Every subscriber preallocates a
/// slot per connection, about 3.4 KiB each, which mlockall makes resident: at the default, 440
/// KiB more per subscriber (`services/runtime/tests/subscriber_memory.rs`), a third of the
/// estimator's resident memory with its six subscribers. A gone publisher's connection is freed
/// once the subscriber has taken what it left, which every loop does within a cycle or two; a
/// subscriber borrows at most 2 samples (iceoryx2's limit), so 8 slots always have room for the
/// ones with borrows. Past 8 gone publishers with samples not yet taken, iceoryx2 drops the
/// oldest such samples with a warning.
pub const EXPIRED_CONNECTION_BUFFER: usize = 8;

/// The default domain.
pub const DEFAULT_DOMAIN: &str = "auv";

/// A validated domain name: 1–32 characters of `a-z`, `0-9` and `-`.
///
/// The iceoryx2 prefix is `auv_<name>_`. Because `_` is not allowed in a name, no domain's
/// prefix is a prefix of another's, so a domain's files are exactly those starting with its
/// prefix.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Domain {
    name: String,
}

impl Domain {
    pub fn new(name: &str) -> Result<Self, BusError> {
        let valid = !name.is_empty()
            && name.len() <= 32
            && name
                .bytes()
                .all(|b| b.is_ascii_lowercase() || b.is_ascii_digit() || b == b'-');
        if !valid {
            return Err(BusError::InvalidDomain(name.to_owned()));
        }
        Ok(Self {
            name: name.to_owned(),
        })
    }

    pub fn name(&self) -> &str {
        &self.name
    }

    /// The iceoryx2 resource prefix of this domain.
    pub fn prefix(&self) -> String {
        format!("auv_{}_", self.name)
    }

    /// The iceoryx2 configuration of this domain: defaults, with the domain's prefix and a
    /// smaller expired-connection buffer ([`EXPIRED_CONNECTION_BUFFER`]).
    pub fn iceoryx_config(&self) -> Config {
        let mut config = Config::default();
        // The prefix is ASCII and at most 37 bytes, a valid file name.
        if let Ok(prefix) = FileName::new(self.prefix().as_bytes()) {
            config.global.prefix = prefix;
        }
        config
            .defaults
            .publish_subscribe
            .subscriber_expired_connection_buffer = EXPIRED_CONNECTION_BUFFER;
        config
    }

    /// Every file iceoryx2 keeps for this domain: shared memory in `/dev/shm` and the
    /// management files under its root path. Empty when nothing of the domain is running.
    pub fn resource_files(&self) -> Vec<PathBuf> {
        let prefix = self.prefix();
        let mut found = Vec::new();
        let root = self.iceoryx_config().global.root_path().to_string();
        for dir in [Path::new("/dev/shm"), Path::new(&root)] {
            collect_prefixed(dir, &prefix, &mut found, 0);
        }
        found.sort();
        found
    }

    /// Removes what dead processes of this domain left in shared memory (a process killed with
    /// SIGKILL cannot clean up after itself). Returns how many dead nodes were cleaned (by this
    /// call or by another process it waited for).
    pub fn remove_dead_nodes(&self) -> Result<usize, BusError> {
        let config = self.iceoryx_config();
        let mut cleaned = 0;
        let mut failures = Vec::new();
        Node::<BusService>::list(&config, |state| {
            if let NodeState::Dead(view) = state {
                // Every iceoryx2 node creation also cleans dead nodes, so another process of
                // the domain may be at it already: wait for it rather than fail.
                match view.blocking_remove_stale_resources(core::time::Duration::from_secs(1)) {
                    Ok(()) => cleaned += 1,
                    Err(e) => failures.push(format!("{e:?}")),
                }
            }
            CallbackProgression::Continue
        })
        .map_err(|e| BusError::Cleanup(format!("listing nodes failed: {e:?}")))?;
        if failures.is_empty() {
            Ok(cleaned)
        } else {
            Err(BusError::Cleanup(failures.join("; ")))
        }
    }

    /// Removes the domain's global management segment (iceoryx2's persistent node counter)
    /// when no process of the domain is alive, so a stopped stack leaves nothing in
    /// `/dev/shm`. Returns whether it removed it.
    pub fn remove_global_segment_if_idle(&self) -> bool {
        if !self.live_nodes().is_empty() {
            return false;
        }
        let config = self.iceoryx_config();
        // SAFETY: iceoryx2 requires that no process uses the domain; we checked just above that
        // no node is alive in it. A process that opens its first node in the instant between
        // the check and the removal would create the segment anew.
        unsafe { iceoryx2::testing::remove_global_mgmt_segment::<BusService>(&config) }
            .unwrap_or(false)
    }

    /// The live iceoryx2 nodes of this domain: (process id, node name).
    pub fn live_nodes(&self) -> Vec<(u32, String)> {
        let config = self.iceoryx_config();
        let mut nodes = Vec::new();
        let _ = Node::<BusService>::list(&config, |state| {
            if let NodeState::Alive(view) = state
                && let Some(details) = view.details()
            {
                nodes.push((
                    details.process_id().value() as u32,
                    details.name().to_string(),
                ));
            }
            CallbackProgression::Continue
        });
        nodes
    }
}

impl core::fmt::Display for Domain {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(&self.name)
    }
}

fn collect_prefixed(dir: &Path, prefix: &str, found: &mut Vec<PathBuf>, depth: usize) {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    for entry in entries.flatten() {
        let path = entry.path();
        let is_dir = entry.file_type().map(|t| t.is_dir()).unwrap_or(false);
        if entry.file_name().to_string_lossy().starts_with(prefix) {
            found.push(path.clone());
        }
        if is_dir && depth < 4 {
            collect_prefixed(&path, prefix, found, depth + 1);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_are_validated_and_prefixes_cannot_overlap() {
        assert!(Domain::new("auv").is_ok());
        assert!(Domain::new("test-42").is_ok());
        for bad in ["", "Upper", "a_b", "a/b", "a.b", &"x".repeat(33)] {
            assert!(Domain::new(bad).is_err(), "{bad:?} must be refused");
        }
        let a = Domain::new("a").unwrap().prefix();
        let ab = Domain::new("a-b").unwrap().prefix();
        assert!(!ab.starts_with(&a));
    }
}
