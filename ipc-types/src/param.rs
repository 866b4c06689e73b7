//! Tunable parameters on the bus: each owning service (control, the estimator) publishes its
//! table of parameters on `param/table` (latched, one publisher per owner), and takes changes
//! from `param/set`. The ground link maps them to MAVLink's PARAM protocol; `auv param` reads
//! and sets them from a shell.
//!
//! An owner answers every set request it owns by republishing its table with the request's id
//! and the result in [`ParamTable::last_request_id`] / [`ParamTable::last_result`], so the
//! requester knows the value now in force whether the change was taken or not.

use crate::header::Header;
use crate::text::Name16;
use iceoryx2::prelude::ZeroCopySend;
use serde::{Deserialize, Serialize};

/// How a parameter's value is read.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, ZeroCopySend, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
#[repr(C)]
pub enum ParamKind {
    /// A real number within `[min, max]`.
    #[default]
    Real = 0,
    /// 0 (off) or 1 (on).
    Flag = 1,
}

/// One parameter as its owner holds it.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, Serialize, Deserialize)]
#[repr(C)]
pub struct ParamEntry {
    /// Its name, at most 16 ASCII characters (MAVLink's `param_id`), e.g. `STR_ETA`.
    pub id: Name16,
    /// The value in force, in the unit its name and docs/telemetry.md give (SI).
    pub value: f64,
    /// The value from the service's config file, before any change from the ground.
    pub config_value: f64,
    pub min: f64,
    pub max: f64,
    pub kind: ParamKind,
    #[serde(skip)]
    pub reserved: u32,
}

/// What became of a [`ParamSet`].
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, ZeroCopySend, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
#[repr(C)]
pub enum ParamSetResult {
    /// No request answered yet.
    #[default]
    None = 0,
    /// In force now, and saved for the next start.
    Applied = 1,
    /// Outside `[min, max]`, not 0 or 1 for a flag, or not finite.
    OutOfRange = 2,
    /// Within its range, but the service's config check refused the combination (e.g. a
    /// safe mass position beyond a new stroke limit).
    Invalid = 3,
    /// In force now, but it could not be saved (the parameter file is not writable).
    NotSaved = 4,
}

/// A service's parameter table, on `param/table` whenever it changes (latched).
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("auv::ParamTable@1")]
#[repr(C)]
pub struct ParamTable {
    pub header: Header,
    /// The owning service (`control`, `estimator`).
    pub owner: Name16,
    /// Valid entries in `entries`.
    pub count: u32,
    /// The last [`ParamSet::request_id`] this owner answered (0: none).
    pub last_request_id: u32,
    pub last_result: ParamSetResult,
    pub reserved: u32,
    pub entries: [ParamEntry; ParamTable::CAPACITY],
}

impl ParamTable {
    pub const CAPACITY: usize = 40;

    /// The valid entries.
    pub fn entries(&self) -> &[ParamEntry] {
        &self.entries[..(self.count as usize).min(Self::CAPACITY)]
    }

    /// The entry called `id`, and its index.
    pub fn find(&self, id: &str) -> Option<(usize, &ParamEntry)> {
        self.entries()
            .iter()
            .enumerate()
            .find(|(_, e)| e.id.as_str() == id)
    }
}

impl Default for ParamTable {
    fn default() -> Self {
        Self {
            header: Header::default(),
            owner: Name16::empty(),
            count: 0,
            last_request_id: 0,
            last_result: ParamSetResult::None,
            reserved: 0,
            entries: [ParamEntry::default(); Self::CAPACITY],
        }
    }
}

impl Serialize for ParamTable {
    fn serialize<S: serde::Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        #[derive(Serialize)]
        struct View<'a> {
            header: &'a Header,
            owner: &'a Name16,
            last_request_id: u32,
            last_result: ParamSetResult,
            entries: &'a [ParamEntry],
        }
        View {
            header: &self.header,
            owner: &self.owner,
            last_request_id: self.last_request_id,
            last_result: self.last_result,
            entries: self.entries(),
        }
        .serialize(serializer)
    }
}

impl<'de> Deserialize<'de> for ParamTable {
    fn deserialize<D: serde::Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        #[derive(Deserialize)]
        struct Owned {
            header: Header,
            owner: Name16,
            last_request_id: u32,
            last_result: ParamSetResult,
            entries: Vec<ParamEntry>,
        }
        let owned = Owned::deserialize(deserializer)?;
        let mut table = Self {
            header: owned.header,
            owner: owned.owner,
            last_request_id: owned.last_request_id,
            last_result: owned.last_result,
            ..Self::default()
        };
        table.count = crate::json::fill("entries", &mut table.entries, &owned.entries)?;
        Ok(table)
    }
}

/// A request to change one parameter, on `param/set`; only the owner of `id` answers.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, Serialize, Deserialize)]
#[type_name("auv::ParamSet@1")]
#[repr(C)]
pub struct ParamSet {
    pub header: Header,
    /// Chosen by the requester (not 0); echoed in the owner's [`ParamTable::last_request_id`].
    pub request_id: u32,
    #[serde(skip)]
    pub reserved: u32,
    pub id: Name16,
    pub value: f64,
}
