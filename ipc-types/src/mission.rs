//! Missions as they travel on the bus.

use crate::header::Header;
use iceoryx2::prelude::ZeroCopySend;
use serde::{Deserialize, Serialize};

/// What a mission item asks.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, ZeroCopySend, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
#[repr(C)]
pub enum MissionItemKind {
    /// Go to the point at the given depth and speed (LOS guidance, Eq. 46-47).
    #[default]
    Waypoint = 0,
    /// Go to the surface and end the mission.
    Surface = 1,
}

/// One mission item. Positions are NED relative to the navigation origin.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, Serialize, Deserialize)]
#[repr(C)]
pub struct MissionItem {
    pub kind: MissionItemKind,
    #[serde(skip)]
    pub reserved: u32,
    pub north_m: f64,
    pub east_m: f64,
    /// Depth to hold on the leg towards this item (m, down positive); NaN when the leg holds
    /// an altitude instead.
    pub depth_m: f64,
    /// Altitude above the seafloor to hold on the leg (m); NaN when the leg holds a depth.
    pub altitude_m: f64,
    /// Surge speed on the leg (m/s); used when `segment_time_s` is 0.
    pub speed_mps: f64,
    /// Time the leg should take (s; timed arrival, Eq. 61-62); 0: fly at `speed_mps`.
    pub segment_time_s: f64,
    /// The item is reached within this horizontal distance (m).
    pub acceptance_radius_m: f64,
}

/// A whole mission, on `mission/plan` (history 1: the latest plan is what control flies).
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("auv::MissionPlan@2")]
#[repr(C)]
pub struct MissionPlan {
    pub header: Header,
    /// Changes with every new plan.
    pub mission_id: u32,
    /// Number of valid entries in `items`.
    pub count: u32,
    pub items: [MissionItem; MissionPlan::CAPACITY],
}

impl MissionPlan {
    pub const CAPACITY: usize = 64;

    /// The valid items.
    pub fn items(&self) -> &[MissionItem] {
        &self.items[..(self.count as usize).min(Self::CAPACITY)]
    }
}

impl Default for MissionPlan {
    fn default() -> Self {
        Self {
            header: Header::default(),
            mission_id: 0,
            count: 0,
            items: [MissionItem::default(); Self::CAPACITY],
        }
    }
}

impl Serialize for MissionPlan {
    fn serialize<S: serde::Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        #[derive(Serialize)]
        struct View<'a> {
            header: &'a Header,
            mission_id: u32,
            items: &'a [MissionItem],
        }
        View {
            header: &self.header,
            mission_id: self.mission_id,
            items: self.items(),
        }
        .serialize(serializer)
    }
}

impl<'de> Deserialize<'de> for MissionPlan {
    fn deserialize<D: serde::Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        #[derive(Deserialize)]
        struct Owned {
            header: Header,
            mission_id: u32,
            items: Vec<MissionItem>,
        }
        let owned = Owned::deserialize(deserializer)?;
        let mut plan = Self {
            header: owned.header,
            mission_id: owned.mission_id,
            ..Self::default()
        };
        plan.count = crate::json::fill("items", &mut plan.items, &owned.items)?;
        Ok(plan)
    }
}
