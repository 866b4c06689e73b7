//! A service's tunable parameters: the table it publishes on `param/table`, the changes it
//! takes from `param/set` (range-checked, then checked as a whole by the service's own config
//! validation), and a parameter file that keeps them across restarts.
//!
//! The parameter file holds only what was changed from the ground, as TOML:
//!
//! ```toml
//! [params]
//! STR_ETA = 0.6
//! ```
//!
//! At start the service's config file gives every value and the parameter file's entries go on
//! top; setting a parameter back to its config value removes it from the file. The file is
//! written off the service's loop, by a thread on normal scheduling (write a temporary file,
//! fsync, rename: a crash leaves the old file or the new one, never half of one).

use ipc_types::{Header, Name16, ParamEntry, ParamKind, ParamSet, ParamSetResult, ParamTable};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc::{SyncSender, TrySendError, sync_channel};

/// One parameter: its MAVLink name (at most 16 characters), range and kind.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ParamSpec {
    pub id: &'static str,
    pub min: f64,
    pub max: f64,
    pub kind: ParamKind,
}

impl ParamSpec {
    pub const fn real(id: &'static str, min: f64, max: f64) -> Self {
        Self {
            id,
            min,
            max,
            kind: ParamKind::Real,
        }
    }

    pub const fn flag(id: &'static str) -> Self {
        Self {
            id,
            min: 0.0,
            max: 1.0,
            kind: ParamKind::Flag,
        }
    }

    /// Whether `value` is one this parameter can take.
    pub fn admits(&self, value: f64) -> bool {
        match self.kind {
            ParamKind::Real => value.is_finite() && value >= self.min && value <= self.max,
            ParamKind::Flag => value == 0.0 || value == 1.0,
        }
    }
}

/// A config whose parameters can be read and changed by index (the index into
/// [`Tunable::specs`]).
pub trait Tunable: Clone {
    /// The parameters, in table order.
    fn specs() -> &'static [ParamSpec];
    fn get(&self, index: usize) -> f64;
    /// Sets a value [`ParamSpec::admits`] accepted (flags: 0 or 1).
    fn set(&mut self, index: usize, value: f64);
    /// The service's own check of the whole config (what its config file gets).
    fn check(&self) -> Result<(), String>;
}

/// The parameters of a service that has none the ground station may change.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct NoParams;

impl Tunable for NoParams {
    fn specs() -> &'static [ParamSpec] {
        &[]
    }

    fn get(&self, _index: usize) -> f64 {
        f64::NAN
    }

    fn set(&mut self, _index: usize, _value: f64) {}

    fn check(&self) -> Result<(), String> {
        Ok(())
    }
}

/// The parameter file could not be used.
#[derive(Debug, thiserror::Error)]
pub enum ParamFileError {
    #[error("cannot read the parameter file {path}: {source}")]
    Read {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("the parameter file {path} is not valid: {message}")]
    Parse { path: PathBuf, message: String },
}

#[derive(Debug, Default, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct ParamFile {
    #[serde(default)]
    params: BTreeMap<String, f64>,
}

/// Reads the parameter file; a missing file holds no changes.
pub fn read_param_file(path: &Path) -> Result<BTreeMap<String, f64>, ParamFileError> {
    let text = match std::fs::read_to_string(path) {
        Ok(text) => text,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(BTreeMap::new()),
        Err(source) => {
            return Err(ParamFileError::Read {
                path: path.to_owned(),
                source,
            });
        }
    };
    toml::from_str::<ParamFile>(&text)
        .map(|file| file.params)
        .map_err(|e| ParamFileError::Parse {
            path: path.to_owned(),
            message: e.message().to_owned(),
        })
}

/// Writes `params` to `path` atomically and durably (temporary file, fsync, rename, fsync of
/// the folder).
pub fn write_param_file(
    path: &Path,
    owner: &str,
    params: &BTreeMap<String, f64>,
) -> std::io::Result<()> {
    use std::io::Write;
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir)?;
    }
    let body = toml::to_string(&ParamFile {
        params: params.clone(),
    })
    .map_err(std::io::Error::other)?;
    let tmp = path.with_extension("toml.tmp");
    {
        let mut file = std::fs::File::create(&tmp)?;
        writeln!(
            file,
            "# auv-{owner}: parameters changed from the ground (PARAM_SET, `auv param set`).\n\
             # The config file gives the rest; delete a line to go back to the config's value."
        )?;
        file.write_all(body.as_bytes())?;
        file.sync_all()?;
    }
    std::fs::rename(&tmp, path)?;
    sync_parent(path)
}

/// Moves a parameter file that cannot be used out of the way, to
/// `<file>.corrupt-<seconds since the epoch>` beside it, and makes the rename durable; returns
/// where it went (`None` when it could not be moved: the next start finds it again).
fn move_aside(path: &Path) -> Option<PathBuf> {
    let seconds = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_secs());
    let name = path.file_name()?.to_string_lossy().into_owned();
    let aside = (0..100).map(|n| {
        let suffix = if n == 0 {
            String::new()
        } else {
            format!(".{n}")
        };
        path.with_file_name(format!("{name}.corrupt-{seconds}{suffix}"))
    });
    let target = aside.into_iter().find(|p| !p.exists())?;
    match std::fs::rename(path, &target) {
        Ok(()) => {
            if let Err(error) = sync_parent(path) {
                tracing::warn!(path = %path.display(), %error, "cannot sync the parameter folder");
            }
            Some(target)
        }
        Err(error) => {
            tracing::error!(path = %path.display(), %error, "cannot move the corrupt parameter file aside");
            None
        }
    }
}

/// fsyncs the folder holding `path`, so that a rename in it survives a power cut.
fn sync_parent(path: &Path) -> std::io::Result<()> {
    let dir = match path.parent() {
        Some(dir) if !dir.as_os_str().is_empty() => dir,
        _ => Path::new("."),
    };
    std::fs::File::open(dir)?.sync_all()
}

/// What the parameter file changed at start, for the service's log.
#[derive(Debug, Clone, PartialEq)]
pub enum LoadNote {
    Applied {
        id: String,
        value: f64,
    },
    /// Not a parameter of this service (renamed or removed): ignored.
    Unknown {
        id: String,
    },
    /// Outside the parameter's range: ignored.
    OutOfRange {
        id: String,
        value: f64,
    },
    /// The changes together fail the service's config check: all ignored.
    Invalid {
        why: String,
    },
    /// The file could not be read or parsed: the config's values are used, and the file was
    /// moved to `moved_to` (kept for the post-mortem; `None` when even the move failed).
    Corrupt {
        why: String,
        moved_to: Option<PathBuf>,
    },
}

/// Changes to save, sent to the saver thread.
type Snapshot = [Option<f64>; ParamTable::CAPACITY];

/// A service's parameters: the config in force and the table that shows it.
pub struct Params<T: Tunable> {
    config: T,
    current: T,
    table: ParamTable,
    saver: Option<SyncSender<Snapshot>>,
    save_errors: Arc<AtomicU64>,
    problem: Option<String>,
}

impl<T: Tunable> Params<T> {
    /// The parameters of `owner` starting from `config`, with the changes in `file` on top
    /// (when given). A file that cannot be read or parsed does not stop the start: the config's
    /// values are used and the file is moved aside ([`LoadNote::Corrupt`]); entries that do not
    /// fit are ignored. Both are reported in the notes.
    pub fn load(
        owner: &str,
        config: T,
        file: Option<&Path>,
    ) -> Result<(Self, Vec<LoadNote>), ParamFileError> {
        assert!(
            T::specs().len() <= ParamTable::CAPACITY,
            "too many parameters"
        );
        let mut notes = Vec::new();
        let mut current = config.clone();
        if let Some(path) = file {
            let saved = match read_param_file(path) {
                Ok(saved) => saved,
                Err(error) => {
                    notes.push(LoadNote::Corrupt {
                        why: error.to_string(),
                        moved_to: move_aside(path),
                    });
                    BTreeMap::new()
                }
            };
            let mut candidate = config.clone();
            let mut applied = Vec::new();
            for (id, value) in saved {
                match T::specs().iter().position(|s| s.id == id) {
                    None => notes.push(LoadNote::Unknown { id }),
                    Some(i) if !T::specs()[i].admits(value) => {
                        notes.push(LoadNote::OutOfRange { id, value })
                    }
                    Some(i) => {
                        candidate.set(i, value);
                        applied.push(LoadNote::Applied { id, value });
                    }
                }
            }
            match candidate.check() {
                Ok(()) => {
                    current = candidate;
                    notes.extend(applied);
                }
                Err(why) => notes.push(LoadNote::Invalid { why }),
            }
        }
        let mut params = Self {
            config,
            current,
            table: ParamTable {
                owner: Name16::new(owner),
                ..ParamTable::default()
            },
            saver: None,
            save_errors: Arc::new(AtomicU64::new(0)),
            problem: None,
        };
        params.refresh_table();
        if let Some(path) = file {
            params.saver = Some(spawn_saver(
                owner.to_owned(),
                path.to_owned(),
                T::specs(),
                params.save_errors.clone(),
            ));
        }
        Ok((params, notes))
    }

    /// [`Params::load`], logging what the parameter file did: applied entries at info, the
    /// ignored ones as warnings.
    pub fn load_logged(
        owner: &str,
        config: T,
        file: Option<&Path>,
    ) -> Result<Self, ParamFileError> {
        let (mut params, notes) = Self::load(owner, config, file)?;
        for note in notes {
            match note {
                LoadNote::Applied { id, value } => {
                    tracing::info!(%id, value, "parameter from the parameter file")
                }
                LoadNote::Corrupt { why, moved_to } => {
                    let kept = moved_to.as_ref().map_or_else(
                        || "could not be moved aside".to_owned(),
                        |p| format!("kept as {}", p.display()),
                    );
                    tracing::error!(%why, %kept, "parameter file unusable: running on the config's values");
                    params.problem = Some(format!(
                        "parameter file unusable, config values in force ({kept})"
                    ));
                }
                LoadNote::Invalid { why } => {
                    tracing::error!(%why, "parameter file's changes refused together: running on the config's values");
                    params.problem = Some(format!("parameter file refused: {why}"));
                }
                other => tracing::warn!(note = ?other, "parameter file entry ignored"),
            }
        }
        Ok(params)
    }

    /// What was wrong with the parameter file at start (unusable, or its changes refused), for
    /// the service to report as degraded; cleared once a change from the ground is applied
    /// (the file is then written anew).
    pub fn file_problem(&self) -> Option<&str> {
        self.problem.as_deref()
    }

    /// The config in force.
    pub fn current(&self) -> &T {
        &self.current
    }

    /// The table to publish (its header unstamped: [`Params::stamped_table`]).
    pub fn table(&self) -> &ParamTable {
        &self.table
    }

    /// The table stamped at `now_ns` from `source` (a [`ipc_types::source`] value).
    pub fn stamped_table(&self, now_ns: u64, source: u16) -> ParamTable {
        let mut table = self.table;
        table.header = Header::stamped(now_ns, source);
        table
    }

    /// Times the parameter file could not be written.
    pub fn save_errors(&self) -> u64 {
        self.save_errors.load(Ordering::Relaxed)
    }

    /// Takes a request: `None` when it names none of this service's parameters; otherwise what
    /// became of it (the table now shows the result, and the value in force). An applied change
    /// is handed to the saver thread; allocation-free.
    pub fn handle(&mut self, request: &ParamSet) -> Option<ParamSetResult> {
        let index = T::specs()
            .iter()
            .position(|s| s.id == request.id.as_str())?;
        let result = self.set(index, request.value);
        self.table.last_request_id = request.request_id;
        self.table.last_result = result;
        Some(result)
    }

    /// Sets parameter `index` (as [`Params::handle`], without a request).
    pub fn set(&mut self, index: usize, value: f64) -> ParamSetResult {
        let Some(spec) = T::specs().get(index) else {
            return ParamSetResult::OutOfRange;
        };
        if !spec.admits(value) {
            return ParamSetResult::OutOfRange;
        }
        let mut candidate = self.current.clone();
        candidate.set(index, value);
        if let Err(why) = candidate.check() {
            tracing::warn!(id = spec.id, value, %why, "parameter change refused");
            return ParamSetResult::Invalid;
        }
        self.current = candidate;
        self.refresh_table();
        match &self.saver {
            None => ParamSetResult::Applied,
            Some(saver) => match saver.try_send(self.changes()) {
                Ok(()) => {
                    self.problem = None;
                    ParamSetResult::Applied
                }
                Err(TrySendError::Full(_) | TrySendError::Disconnected(_)) => {
                    self.save_errors.fetch_add(1, Ordering::Relaxed);
                    ParamSetResult::NotSaved
                }
            },
        }
    }

    /// The index of parameter `id`.
    pub fn index_of(id: &str) -> Option<usize> {
        T::specs().iter().position(|s| s.id == id)
    }

    /// Values that differ from the config's.
    fn changes(&self) -> Snapshot {
        let mut changes = [None; ParamTable::CAPACITY];
        for (i, change) in changes.iter_mut().enumerate().take(T::specs().len()) {
            let value = self.current.get(i);
            if value != self.config.get(i) {
                *change = Some(value);
            }
        }
        changes
    }

    fn refresh_table(&mut self) {
        let specs = T::specs();
        for (i, spec) in specs.iter().enumerate() {
            self.table.entries[i] = ParamEntry {
                id: Name16::new(spec.id),
                value: self.current.get(i),
                config_value: self.config.get(i),
                min: spec.min,
                max: spec.max,
                kind: spec.kind,
                reserved: 0,
            };
        }
        self.table.count = specs.len() as u32;
    }
}

/// The saver thread's stack: a TOML file of at most 40 entries, written through `std::fs`.
const SAVER_STACK_BYTES: usize = 256 * 1024;

/// The saver thread's name (in `/proc/<pid>/task/<tid>/comm`).
pub const SAVER_THREAD_NAME: &str = "param-saver";

/// The saver: a thread on normal scheduling that writes each snapshot it gets.
fn spawn_saver(
    owner: String,
    path: PathBuf,
    specs: &'static [ParamSpec],
    errors: Arc<AtomicU64>,
) -> SyncSender<Snapshot> {
    let (sender, receiver) = sync_channel::<Snapshot>(16);
    let thread_errors = errors.clone();
    let builder = std::thread::Builder::new()
        .name(SAVER_THREAD_NAME.into())
        // A flight process locks its memory (mlockall MCL_FUTURE), which makes a thread's
        // whole stack resident: the default 2 MiB would be 2 MiB of RAM for a thread that
        // writes a small TOML file now and then.
        .stack_size(SAVER_STACK_BYTES);
    // Termination signals blocked, so that they reach the service's loop.
    let spawned = crate::shutdown::spawn_helper(builder, move || {
        normal_scheduling();
        while let Ok(first) = receiver.recv() {
            // Only the newest of a burst matters.
            let mut latest = first;
            while let Ok(next) = receiver.try_recv() {
                latest = next;
            }
            let changes: BTreeMap<String, f64> = specs
                .iter()
                .zip(latest)
                .filter_map(|(spec, value)| Some((spec.id.to_owned(), value?)))
                .collect();
            match write_param_file(&path, &owner, &changes) {
                Ok(()) => {
                    tracing::info!(path = %path.display(), changed = changes.len(), "parameters saved")
                }
                Err(error) => {
                    thread_errors.fetch_add(1, Ordering::Relaxed);
                    tracing::warn!(path = %path.display(), %error, "cannot save the parameters");
                }
            }
        }
    });
    if spawned.is_err() {
        errors.fetch_add(1, Ordering::Relaxed);
    }
    sender
}

/// Moves the calling thread to SCHED_OTHER (it inherits the service's SCHED_FIFO otherwise).
fn normal_scheduling() {
    let param = libc::sched_param { sched_priority: 0 };
    // SAFETY: sched_setscheduler on the calling thread (0) with a valid param; a refusal only
    // leaves the thread on the service's policy.
    unsafe {
        libc::sched_setscheduler(0, libc::SCHED_OTHER, &param);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::{Duration, Instant};

    #[derive(Debug, Clone, PartialEq)]
    struct Gains {
        eta: f64,
        limit: f64,
        use_gps: bool,
    }

    static SPECS: [ParamSpec; 3] = [
        ParamSpec::real("ETA", 0.0, 5.0),
        ParamSpec::real("LIMIT", 0.0, 1.0),
        ParamSpec::flag("USE_GPS"),
    ];

    impl Tunable for Gains {
        fn specs() -> &'static [ParamSpec] {
            &SPECS
        }
        fn get(&self, index: usize) -> f64 {
            match index {
                0 => self.eta,
                1 => self.limit,
                _ => f64::from(u8::from(self.use_gps)),
            }
        }
        fn set(&mut self, index: usize, value: f64) {
            match index {
                0 => self.eta = value,
                1 => self.limit = value,
                _ => self.use_gps = value != 0.0,
            }
        }
        fn check(&self) -> Result<(), String> {
            // A stand-in for a cross-field rule: eta must stay below 10 × limit.
            if self.eta < 10.0 * self.limit {
                Ok(())
            } else {
                Err("eta must be below 10 × limit".into())
            }
        }
    }

    const CONFIG: Gains = Gains {
        eta: 0.5,
        limit: 0.5,
        use_gps: true,
    };

    fn request(id: &str, value: f64, request_id: u32) -> ParamSet {
        ParamSet {
            request_id,
            id: Name16::new(id),
            value,
            ..ParamSet::default()
        }
    }

    fn temp_file(tag: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("auv-params-{}-{tag}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        dir.join("test.params.toml")
    }

    fn wait_for_file(path: &Path, expect: &BTreeMap<String, f64>) -> bool {
        let start = Instant::now();
        while start.elapsed() < Duration::from_secs(10) {
            if read_param_file(path).is_ok_and(|p| &p == expect) {
                return true;
            }
            std::thread::sleep(Duration::from_millis(10));
        }
        false
    }

    #[test]
    fn a_set_is_range_checked_then_checked_as_a_whole() {
        let (mut params, notes) = Params::load("test", CONFIG, None).unwrap();
        assert!(notes.is_empty());
        assert_eq!(params.table().count, 3);
        assert_eq!(params.handle(&request("NOPE", 1.0, 1)), None);
        assert_eq!(
            params.handle(&request("ETA", 7.0, 2)),
            Some(ParamSetResult::OutOfRange)
        );
        assert_eq!(
            params.handle(&request("ETA", f64::NAN, 3)),
            Some(ParamSetResult::OutOfRange)
        );
        assert_eq!(
            params.handle(&request("USE_GPS", 0.5, 4)),
            Some(ParamSetResult::OutOfRange)
        );
        // 4.9 is in range but not below 10 × 0.2 once LIMIT is 0.2.
        assert_eq!(
            params.handle(&request("LIMIT", 0.2, 5)),
            Some(ParamSetResult::Applied)
        );
        assert_eq!(
            params.handle(&request("ETA", 4.9, 6)),
            Some(ParamSetResult::Invalid)
        );
        assert_eq!(
            params.current().eta,
            0.5,
            "a refused change leaves the value"
        );
        assert_eq!(params.table().last_request_id, 6);
        assert_eq!(params.table().last_result, ParamSetResult::Invalid);
        assert_eq!(
            params.handle(&request("ETA", 1.5, 7)),
            Some(ParamSetResult::Applied)
        );
        let (_, eta) = params.table().find("ETA").unwrap();
        assert_eq!((eta.value, eta.config_value), (1.5, 0.5));
        assert_eq!(
            params.handle(&request("USE_GPS", 0.0, 8)),
            Some(ParamSetResult::Applied)
        );
        assert!(!params.current().use_gps);
    }

    #[test]
    fn changes_are_saved_and_come_back_at_the_next_start() {
        let path = temp_file("saved");
        {
            let (mut params, _) = Params::load("test", CONFIG, Some(&path)).unwrap();
            assert_eq!(
                params.handle(&request("ETA", 2.0, 1)),
                Some(ParamSetResult::Applied)
            );
            assert_eq!(
                params.handle(&request("USE_GPS", 0.0, 2)),
                Some(ParamSetResult::Applied)
            );
            let expect = BTreeMap::from([("ETA".to_owned(), 2.0), ("USE_GPS".to_owned(), 0.0)]);
            assert!(wait_for_file(&path, &expect), "the saver wrote {expect:?}");
            // Back to the config's value: the entry leaves the file.
            assert_eq!(
                params.handle(&request("USE_GPS", 1.0, 3)),
                Some(ParamSetResult::Applied)
            );
            let expect = BTreeMap::from([("ETA".to_owned(), 2.0)]);
            assert!(wait_for_file(&path, &expect));
        }
        let (params, notes) = Params::load("test", CONFIG, Some(&path)).unwrap();
        assert_eq!(params.current().eta, 2.0);
        assert!(params.current().use_gps);
        assert_eq!(
            notes,
            vec![LoadNote::Applied {
                id: "ETA".into(),
                value: 2.0
            }]
        );
        let _ = std::fs::remove_dir_all(path.parent().unwrap());
    }

    #[test]
    fn the_saver_thread_leaves_the_termination_signals_to_the_loop() {
        let path = temp_file("signals");
        let (_params, _) = Params::load("test", CONFIG, Some(&path)).unwrap();
        let termination = (1u64 << (libc::SIGTERM - 1)) | (1u64 << (libc::SIGINT - 1));
        // A thread names itself once it runs, so look until the saver has.
        let give_up = Instant::now() + Duration::from_secs(10);
        let mut savers = 0;
        while savers == 0 && Instant::now() < give_up {
            savers = saver_threads_blocking(termination);
            std::thread::sleep(Duration::from_millis(5));
        }
        assert!(savers >= 1, "no {SAVER_THREAD_NAME} thread found");
        let _ = std::fs::remove_dir_all(path.parent().unwrap());
    }

    /// The saver threads of this process, each checked to block `signals`.
    fn saver_threads_blocking(signals: u64) -> usize {
        let mut savers = 0;
        for task in std::fs::read_dir("/proc/self/task").unwrap() {
            let task = task.unwrap().path();
            // A thread of another test may have ended since the listing.
            let Ok(comm) = std::fs::read_to_string(task.join("comm")) else {
                continue;
            };
            if comm.trim() != SAVER_THREAD_NAME {
                continue;
            }
            let Ok(status) = std::fs::read_to_string(task.join("status")) else {
                continue;
            };
            let blocked = crate::shutdown::blocked_signals_in(&status).unwrap();
            assert_eq!(blocked & signals, signals, "{task:?}: {blocked:x}");
            savers += 1;
        }
        savers
    }

    /// A corrupt file must not keep the service from starting (control would fail, the
    /// launcher abort the mission, and nothing over the link could fix it): the service starts
    /// on its config values and the file is moved aside for the post-mortem.
    #[test]
    fn a_corrupt_file_is_moved_aside_and_the_config_values_used() {
        for (tag, body) in [
            ("type", b"[params]\nETA = \"fast\"\n".to_vec()),
            ("syntax", b"[params\nETA = 1.0\n".to_vec()),
            ("binary", vec![0xff, 0xfe, 0x00, 0x13, 0x80]),
        ] {
            let path = temp_file(&format!("corrupt-{tag}"));
            std::fs::create_dir_all(path.parent().unwrap()).unwrap();
            std::fs::write(&path, &body).unwrap();
            let (params, notes) = Params::load("test", CONFIG, Some(&path))
                .unwrap_or_else(|e| panic!("{tag}: a corrupt file stopped the start: {e}"));
            assert_eq!(params.current(), &CONFIG, "{tag}");
            let [LoadNote::Corrupt { moved_to, why }] = &notes[..] else {
                panic!("{tag}: {notes:?}");
            };
            assert!(!why.is_empty());
            let moved_to = moved_to.as_ref().expect("moved aside");
            assert!(!path.exists(), "{tag}: the bad file is no longer read");
            assert_eq!(
                std::fs::read(moved_to).unwrap(),
                body,
                "{tag}: kept as it was"
            );
            assert!(
                moved_to
                    .file_name()
                    .unwrap()
                    .to_string_lossy()
                    .starts_with("test.params.toml.corrupt-"),
                "{moved_to:?}"
            );
            // The next start finds no file: a clean start on the config.
            let (_, notes) = Params::load("test", CONFIG, Some(&path)).unwrap();
            assert!(notes.is_empty(), "{notes:?}");
            let _ = std::fs::remove_dir_all(path.parent().unwrap());
        }
    }

    #[test]
    fn bad_entries_are_skipped() {
        let path = temp_file("bad");
        std::fs::create_dir_all(path.parent().unwrap()).unwrap();
        std::fs::write(&path, "[params]\nETA = 9.0\nGONE = 1.0\nLIMIT = 0.3\n").unwrap();
        let (params, notes) = Params::load("test", CONFIG, Some(&path)).unwrap();
        assert_eq!(params.current().limit, 0.3);
        assert_eq!(params.current().eta, 0.5);
        assert!(notes.contains(&LoadNote::OutOfRange {
            id: "ETA".into(),
            value: 9.0
        }));
        assert!(notes.contains(&LoadNote::Unknown { id: "GONE".into() }));

        // Together the entries break the cross-field rule: all are ignored.
        std::fs::write(&path, "[params]\nETA = 4.0\nLIMIT = 0.1\n").unwrap();
        let (params, notes) = Params::load("test", CONFIG, Some(&path)).unwrap();
        assert_eq!(params.current(), &CONFIG);
        assert!(matches!(notes[..], [LoadNote::Invalid { .. }]), "{notes:?}");
        let _ = std::fs::remove_dir_all(path.parent().unwrap());
    }
}
