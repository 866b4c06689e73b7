//! The scenario runner: the dissertation's experiments (chapter 4's navigation runs, chapter 6's
//! control and obstacle-avoidance runs) and the stack's default mission, in one process, faster
//! than real time, deterministic per seed (`auv-sim scenario NAME [--seed N] [--json FILE]
//! [--plot DIR] [--truth-nav]`).
//!
//! - [`nav`]: issue 5's cases: the sensor models moved along prescribed trajectories (the
//!   dissertation's gimbal, cart and tank rig) into the filter, and a 2 km lawn-mower flown by
//!   the plant.
//! - [`control`]: issue 6's cases and `default-mission`: the whole stack ([`stack::Stack`])
//!   closed around the plant.
//! - [`configs`]: the stack's config files, read as the processes read them.
//! - [`plot`]: SVG figures.
//!
//! Every scenario returns a [`Report`]: named figures (the JSON), the targets with pass/fail,
//! the settings used, and its plots. See `docs/results.md`.

pub mod configs;
pub mod control;
pub mod nav;
pub mod plot;
pub mod stack;

pub use configs::Configs;

use serde_json::{Map, Value, json};
use std::fmt::Write as _;

/// How a scenario is run.
#[derive(Debug, Clone)]
pub struct Options {
    pub seed: u64,
    /// The autopilot gets the true state instead of the filter's (issue 6's `--truth-nav`).
    pub truth_nav: bool,
    /// Fraction of the scenario's full length to run (tests use less); 1 is the full run.
    pub length: f64,
    /// The configs the processes would read.
    pub configs: Configs,
}

impl Options {
    pub fn new(seed: u64, configs: Configs) -> Self {
        Self {
            seed,
            truth_nav: false,
            length: 1.0,
            configs,
        }
    }

    /// `t_s` scaled by the run length, at least `min_s`.
    pub fn scaled(&self, t_s: f64, min_s: f64) -> f64 {
        (t_s * self.length.clamp(0.0, 1.0)).max(min_s.min(t_s))
    }
}

/// A target a figure is checked against.
#[derive(Debug, Clone, PartialEq)]
pub struct Check {
    pub figure: String,
    pub value: f64,
    /// `<=`, `>=` or `==`.
    pub op: &'static str,
    pub target: f64,
    /// The dissertation's figure, as text, where it gives one.
    pub published: Option<String>,
    pub pass: bool,
}

/// What a scenario produced.
#[derive(Debug, Clone)]
pub struct Report {
    pub scenario: String,
    pub seed: u64,
    pub nav: &'static str,
    pub description: String,
    pub figures: Map<String, Value>,
    pub checks: Vec<Check>,
    pub settings: Value,
    /// (file stem, SVG text).
    pub plots: Vec<(String, String)>,
    /// (file stem, CSV text): the run's records, for `--trace DIR`.
    pub traces: Vec<(String, String)>,
}

impl Report {
    pub fn new(scenario: &str, options: &Options, description: &str) -> Self {
        Self {
            scenario: scenario.to_owned(),
            seed: options.seed,
            nav: if options.truth_nav {
                "truth"
            } else {
                "estimator"
            },
            description: description.to_owned(),
            figures: Map::new(),
            checks: Vec::new(),
            settings: Value::Null,
            plots: Vec::new(),
            traces: Vec::new(),
        }
    }

    /// Records a figure (non-finite numbers become null in the JSON, and count in `nan`).
    pub fn figure(&mut self, name: &str, value: impl Into<Value>) {
        self.figures.insert(name.to_owned(), value.into());
    }

    pub fn number(&mut self, name: &str, value: f64) {
        self.figure(name, json_number(value));
    }

    /// A figure's value, if it is a number.
    pub fn value(&self, name: &str) -> Option<f64> {
        self.figures.get(name).and_then(Value::as_f64)
    }

    /// Checks figure `name` (already recorded) against `target`.
    pub fn check(&mut self, name: &str, op: &'static str, target: f64, published: Option<&str>) {
        let value = self.value(name).unwrap_or(f64::NAN);
        let pass = match op {
            "<=" => value <= target,
            ">=" => value >= target,
            "<" => value < target,
            ">" => value > target,
            _ => value == target,
        };
        self.checks.push(Check {
            figure: name.to_owned(),
            value,
            op,
            target,
            published: published.map(str::to_owned),
            pass,
        });
    }

    /// Every check passed.
    pub fn passed(&self) -> bool {
        self.checks.iter().all(|c| c.pass)
    }

    pub fn to_json(&self) -> Value {
        json!({
            "scenario": self.scenario,
            "seed": self.seed,
            "nav": self.nav,
            "description": self.description,
            "figures": self.figures,
            "checks": self.checks.iter().map(|c| json!({
                "figure": c.figure,
                "value": json_number(c.value),
                "op": c.op,
                "target": c.target,
                "published": c.published,
                "pass": c.pass,
            })).collect::<Vec<_>>(),
            "passed": self.passed(),
            "settings": self.settings,
        })
    }

    /// The human-readable summary `auv-sim scenario` prints.
    pub fn text(&self) -> String {
        let mut out = String::new();
        let _ = writeln!(
            out,
            "scenario {} (seed {}, navigation: {})",
            self.scenario, self.seed, self.nav
        );
        let _ = writeln!(out, "  {}", self.description);
        for (name, value) in &self.figures {
            let shown = match value {
                Value::Number(n) => n
                    .as_f64()
                    .map_or_else(|| n.to_string(), |v| format!("{v:.4}")),
                Value::Array(items) => {
                    let parts: Vec<String> = items
                        .iter()
                        .map(|v| {
                            v.as_f64()
                                .map_or_else(|| v.to_string(), |x| format!("{x:.3}"))
                        })
                        .collect();
                    format!("[{}]", parts.join(", "))
                }
                other => other.to_string(),
            };
            let _ = writeln!(out, "  {name:<28} {shown}");
        }
        for c in &self.checks {
            let _ = writeln!(
                out,
                "  [{}] {} = {:.4} {} {}{}",
                if c.pass { "pass" } else { "FAIL" },
                c.figure,
                c.value,
                c.op,
                c.target,
                c.published
                    .as_ref()
                    .map(|p| format!("   (dissertation: {p})"))
                    .unwrap_or_default()
            );
        }
        let _ = writeln!(
            out,
            "  {}",
            if self.passed() {
                "every target met"
            } else {
                "TARGETS MISSED"
            }
        );
        out
    }
}

/// A JSON number, or null when not finite.
pub fn json_number(v: f64) -> Value {
    serde_json::Number::from_f64(v).map_or(Value::Null, Value::Number)
}

/// Why a scenario could not run.
#[derive(Debug, thiserror::Error)]
pub enum ScenarioError {
    #[error("no scenario `{0}`; `auv-sim scenario --list` lists them")]
    Unknown(String),
    #[error("{0}")]
    Setup(String),
    #[error(transparent)]
    Stack(#[from] stack::StackError),
}

/// A scenario: its name, what it reproduces, and the function that runs it.
pub struct Scenario {
    pub name: &'static str,
    pub summary: &'static str,
    pub run: fn(&Options) -> Result<Report, ScenarioError>,
}

/// Every scenario, in the order of the issues.
pub const SCENARIOS: &[Scenario] = &[
    Scenario {
        name: "ahrs-static",
        summary: "AHRS still for 60 s: attitude error range and RMS (dissertation 0.25°, 0.20°, 0.50°)",
        run: nav::ahrs_static,
    },
    Scenario {
        name: "ahrs-rotation",
        summary: "AHRS rocked ±25° about x then y: error range and RMS (0.45°, 0.60°, 0.80°)",
        run: nav::ahrs_rotation,
    },
    Scenario {
        name: "gps-ins-walk",
        summary: "GPS-INS cart walk A↔B 18.5 m, GPS off for one leg (max dynamic error 0.2 m)",
        run: nav::gps_ins_walk,
    },
    Scenario {
        name: "dvl-ins-tank",
        summary: "DVL-INS tank A→B→C→B→A: error at each waypoint (about 0.2 m)",
        run: nav::dvl_ins_tank,
    },
    Scenario {
        name: "dvl-ins-long",
        summary: "2 km submerged lawn-mower flown by the plant, DVL and depth only: drift ≤ 0.5 % of distance",
        run: nav::dvl_ins_long,
    },
    Scenario {
        name: "heading-step",
        summary: "hold 100° 5 s, 125° 20 s, 100° 20 s at 1.5 m/s from −5° roll: overshoot ≤ 2°",
        run: control::heading_step,
    },
    Scenario {
        name: "waypoint-square",
        summary: "LOS square (0,0) (0,12) (12,12) (12,0), ρ0 1 m: every waypoint captured",
        run: control::waypoint_square,
    },
    Scenario {
        name: "depth-step",
        summary: "0 → 2.5 m at 1.5 m/s: settled error ≤ 0.1 m, mass within ±0.1 m",
        run: control::depth_step,
    },
    Scenario {
        name: "heading-depth",
        summary: "section 6.4's combined heading and depth run: both tracked, coupling reported",
        run: control::heading_depth,
    },
    Scenario {
        name: "oa-square",
        summary: "200 m × 20 m square path, 1 m² and 16 m² obstacles left, right, both: clearance ≥ 2 m",
        run: control::oa_square,
    },
    Scenario {
        name: "oa-zigzag",
        summary: "100 m × 50 m zigzag, 16 m² obstacles, start (−50, 5) at 50°: clearance ≥ 2 m",
        run: control::oa_zigzag,
    },
    Scenario {
        name: "oa-timed",
        summary: "timed square, legs 15 s and 200 s, 1.03 m/s: total 645 s within 2 %, no collision",
        run: control::oa_timed,
    },
    Scenario {
        name: "oa-vertical-a",
        summary: "17 m deep, 3 m altitude, 1.5 m/s over obstacles A (blocks), single and multiple",
        run: control::oa_vertical_a,
    },
    Scenario {
        name: "oa-vertical-b",
        summary: "17 m deep, 3 m altitude, 1.5 m/s over obstacles B (seafloor ridges), single and multiple",
        run: control::oa_vertical_b,
    },
    Scenario {
        name: "default-mission",
        summary: "missions/default.toml in configs/simulator.toml's world, as `auv run` flies it",
        run: control::default_mission,
    },
    Scenario {
        name: "imu-outage",
        summary: "the default mission with the IMU silent 2.5 s mid-mission: attitude found again, depth kept",
        run: control::imu_outage,
    },
];

/// The scenario called `name`.
pub fn find(name: &str) -> Option<&'static Scenario> {
    SCENARIOS.iter().find(|s| s.name == name)
}

/// Runs scenario `name`.
pub fn run(name: &str, options: &Options) -> Result<Report, ScenarioError> {
    let scenario = find(name).ok_or_else(|| ScenarioError::Unknown(name.to_owned()))?;
    (scenario.run)(options)
}
