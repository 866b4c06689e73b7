//! `auv`: the launcher and tools of the AUV stack.

use anyhow::Context;
use auv_launcher::config::StackConfig;
use auv_launcher::supervisor::{Supervisor, UpOptions};
use auv_launcher::tools;
use auv_runtime::{DEFAULT_DOMAIN, Domain};
use clap::{Parser, Subcommand};
use std::io::Write;
use std::path::PathBuf;

#[derive(Debug, Parser)]
#[command(name = "auv", version, about = "Launcher and tools of the AUV stack")]
struct Cli {
    #[command(subcommand)]
    command: Commands,
}

#[derive(Debug, Subcommand)]
enum Commands {
    /// Start a stack and supervise it until Ctrl-C or SIGTERM.
    Up {
        /// The stack config.
        #[arg(long, default_value = "configs/fixture.toml")]
        config: PathBuf,
        #[arg(long, default_value = DEFAULT_DOMAIN)]
        domain: String,
        /// Stop by itself after this many seconds.
        #[arg(long)]
        run_for_s: Option<f64>,
        /// A folder for the services that write files (the flight recorder); without one they
        /// are not started.
        #[arg(long)]
        run_dir: Option<PathBuf>,
    },
    /// Play a recording (an MCAP file from the flight recorder) back onto the bus, with its
    /// original timing or faster; prints what it played as JSON.
    Replay {
        /// The MCAP file (e.g. runs/run-…/recording/recording-000.mcap).
        file: PathBuf,
        #[arg(long, default_value = DEFAULT_DOMAIN)]
        domain: String,
        /// Playback speed (2: twice as fast).
        #[arg(long, default_value_t = 1.0, conflicts_with = "as_fast_as_possible")]
        speed: f64,
        /// No pauses between messages (as fast as the subscribers' buffers allow).
        #[arg(long)]
        as_fast_as_possible: bool,
        /// Only these topics (comma separated; default: the sensor topics, sensor/*).
        #[arg(long, value_delimiter = ',', conflicts_with = "all_topics")]
        topics: Vec<String>,
        /// Every recorded topic, setpoints, aborts, plans and parameter sets included.
        #[arg(long)]
        all_topics: bool,
        /// Start this many seconds into the recording.
        #[arg(long, default_value_t = 0.0)]
        from_s: f64,
        /// Play into a domain where a launcher runs (refused without it: it would drive that
        /// stack).
        #[arg(long)]
        into_live_domain: bool,
    },
    /// Fly a mission: bring the simulated (or real) stack up, send the mission, watch it, bring
    /// the stack down, write the run folder. Exits 0 when the mission completed.
    Run {
        /// The stack config.
        #[arg(long, default_value = "configs/sim.toml")]
        config: PathBuf,
        /// The mission.
        #[arg(long, default_value = "missions/default.toml")]
        mission: PathBuf,
        #[arg(long, default_value = DEFAULT_DOMAIN)]
        domain: String,
        /// Also write the summary (JSON) here.
        #[arg(long)]
        summary: Option<PathBuf>,
        /// Run folders go under this directory.
        #[arg(long, default_value = "runs")]
        runs_dir: PathBuf,
        /// How long to wait for every service to be ready (s).
        #[arg(long, default_value_t = 90.0)]
        ready_timeout_s: f64,
        /// No live status line.
        #[arg(long)]
        quiet: bool,
    },
    /// Make a MAVLink 2 signing key for the ground link (32 random bytes; mode 0600) and print
    /// how to enter the same key in QGroundControl, MAVProxy and pymavlink.
    Keygen {
        /// Where to write it, e.g. /etc/auv/ground-link.key (never overwritten).
        path: std::path::PathBuf,
    },
    /// Show the services of a running stack.
    Status {
        #[arg(long, default_value = DEFAULT_DOMAIN)]
        domain: String,
        /// An array of objects, one per service.
        #[arg(long)]
        json: bool,
    },
    /// Print samples of a topic as JSON lines.
    Echo {
        /// The topic, e.g. `health` or `sensor/imu` (see `auv topics`).
        topic: String,
        #[arg(long, default_value = DEFAULT_DOMAIN)]
        domain: String,
        /// Stop after this many samples.
        #[arg(long)]
        count: Option<u64>,
        /// Stop after this many seconds.
        #[arg(long)]
        timeout_s: Option<f64>,
    },
    /// Send an operator command to a running stack.
    Command {
        #[command(subcommand)]
        what: CommandWhat,
        #[arg(long, global = true, default_value = DEFAULT_DOMAIN)]
        domain: String,
    },
    /// Read or change the services' tunable parameters (what a ground station's PARAM
    /// protocol reaches; docs/telemetry.md lists them).
    Param {
        #[command(subcommand)]
        what: ParamWhat,
        #[arg(long, global = true, default_value = DEFAULT_DOMAIN)]
        domain: String,
    },
    /// List the topics of the bus.
    Topics,
    /// Fly the default mission on the simulated vehicle while injecting random faults; check
    /// the invariants throughout and report each fault's detection, safe-state and recovery
    /// times. Exits non-zero when an invariant broke.
    Chaos {
        /// How long to inject faults for (2m, 600s, ...).
        #[arg(long, default_value = "10m", value_parser = auv_launcher::inject::parse_duration_s)]
        duration: f64,
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Also write the report (JSON) here.
        #[arg(long)]
        report: Option<PathBuf>,
        #[arg(long, default_value = "configs/sim.toml")]
        config: PathBuf,
        #[arg(long, default_value = "missions/default.toml")]
        mission: PathBuf,
        /// Default: a fresh `chaos-<pid>` domain.
        #[arg(long)]
        domain: Option<String>,
        /// Seconds between one fault's recovery and the next: uniform in MIN..MAX.
        #[arg(long, default_value_t = 5.0)]
        min_gap_s: f64,
        #[arg(long, default_value_t = 15.0)]
        max_gap_s: f64,
        /// Record the soak here, as `auv up --run-dir` does (every topic, the services' logs).
        #[arg(long)]
        run_dir: Option<PathBuf>,
    },
    /// Inject a fault into a running stack; every injection is recorded on `fault/injected`.
    ///
    /// Process faults take a service (see `auv status`): kill, stop --for D, crash-loop,
    /// slow --for D [--load F] [--priority P]. Sensor faults take a simulated device (imu, dvl,
    /// gps, depth, sonar, hull): dropout, corrupt --rate R, truncate, stuck, glitch --metres M,
    /// bottom-lock-loss, nan, and the hull's leak --ml-per-s V, battery --level F,
    /// overheat --by C, drop-weight-stuck, each lasting --for D or until `clear`.
    Inject {
        /// kill, stop, crash-loop, slow, dropout, corrupt, truncate, stuck, glitch,
        /// bottom-lock-loss, nan, leak, battery, overheat, drop-weight-stuck, clear
        fault: String,
        /// The service, or the simulated device for a sensor fault.
        target: String,
        #[arg(long, default_value = DEFAULT_DOMAIN)]
        domain: String,
        /// How long the fault lasts (2s, 500ms, 1m); default: until cleared.
        #[arg(long = "for", value_parser = auv_launcher::inject::parse_duration_s)]
        for_s: Option<f64>,
        /// slow: the fraction of the target CPU's time the competing load takes.
        #[arg(long, default_value_t = 1.0)]
        load: f64,
        /// slow: SCHED_FIFO priority of the competing load (0: normal scheduling).
        #[arg(long, default_value_t = 0)]
        priority: i32,
        /// corrupt: the probability that each byte is flipped.
        #[arg(long, default_value_t = 0.01)]
        rate: f64,
        /// glitch: how far the GPS position jumps (m).
        #[arg(long, default_value_t = 50.0)]
        metres: f64,
        /// leak: how fast water comes into the hull (ml/s).
        #[arg(long, default_value_t = 5.0)]
        ml_per_s: f64,
        /// battery: the charge left, a fraction of the capacity.
        #[arg(long, default_value_t = 0.1)]
        level: f64,
        /// overheat: how much warmer the hull's air is (°C).
        #[arg(long, default_value_t = 30.0)]
        by: f64,
    },
}

#[derive(Debug, Subcommand)]
enum ParamWhat {
    /// Every parameter: owner, value (`*`: changed from the config), the config's value, range.
    List {
        /// Only the parameters whose names start with this (STR_, NAV_, ...).
        prefix: Option<String>,
        /// The owners' tables as JSON lines.
        #[arg(long)]
        json: bool,
    },
    /// Change one parameter; it applies at once and is saved for the next start.
    Set { id: String, value: f64 },
}

#[derive(Debug, Subcommand)]
enum CommandWhat {
    /// Change the control mode (idle, manual, heading-hold, depth-hold, mission, surface).
    Mode {
        mode: String,
        /// Heading to hold (degrees, from north); default: the current heading.
        #[arg(long)]
        heading_deg: Option<f64>,
        /// Depth to hold (m); default: the current depth.
        #[arg(long)]
        depth_m: Option<f64>,
        #[arg(long, default_value_t = 0.0)]
        speed_mps: f64,
    },
    /// Switch a navigation aid (gps, dvl, depth) on or off.
    Aid { aid: String, state: String },
    /// Go on with the loaded mission from waypoint N (0-based).
    Waypoint { index: u32 },
    /// Clear the failsafe supervisor's latched action and override: the operator's word that
    /// the vehicle is safe (a row whose condition still holds trips again).
    ClearSafety,
}

/// Standard output that remembers whether a write failed because its reader went away
/// (`auv echo health | head -3`).
struct Stdout {
    out: std::io::StdoutLock<'static>,
    reader_gone: bool,
}

impl Stdout {
    fn noting(&mut self, result: std::io::Result<usize>) -> std::io::Result<usize> {
        if result
            .as_ref()
            .is_err_and(|e| e.kind() == std::io::ErrorKind::BrokenPipe)
        {
            self.reader_gone = true;
        }
        result
    }
}

impl Write for Stdout {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        let result = self.out.write(buf);
        self.noting(result)
    }

    fn flush(&mut self) -> std::io::Result<()> {
        let result = self.out.flush().map(|()| 0);
        self.noting(result).map(|_| ())
    }
}

fn main() -> std::process::ExitCode {
    let mut stdout = Stdout {
        out: std::io::stdout().lock(),
        reader_gone: false,
    };
    match run(&mut stdout) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        // The reader of the output stopped reading (a pipe into `head`): not a failure, and
        // nothing is left to tell it.
        Err(_) if stdout.reader_gone => std::process::ExitCode::SUCCESS,
        Err(e) => {
            // The full form first (with RUST_BACKTRACE set, the backtrace), then the error
            // and its causes on the last line, where a reader of a long log looks.
            eprintln!("Error: {e:?}");
            eprintln!("auv: error: {e:#}");
            std::process::ExitCode::FAILURE
        }
    }
}

fn run(mut stdout: &mut Stdout) -> anyhow::Result<()> {
    let cli = Cli::parse();
    auv_runtime::logging::install_stderr_subscriber();
    match cli.command {
        Commands::Up {
            config,
            domain,
            run_for_s,
            run_dir,
        } => {
            let domain = Domain::new(&domain)?;
            let mut config = StackConfig::load(&config)?;
            if let Some(dir) = &run_dir {
                std::fs::create_dir_all(dir)
                    .with_context(|| format!("cannot create the run folder {}", dir.display()))?;
                config.with_run_dir(Some(dir));
            }
            let supervisor = Supervisor::new(config, domain).context("cannot start the stack")?;
            let options = UpOptions {
                run_for_ns: run_for_s.map(|s| (s.max(0.0) * 1e9) as u64),
            };
            let summary = supervisor.run(&options)?;
            if !summary.leftover_files.is_empty() {
                anyhow::bail!(
                    "{} shared-memory files of the domain were left behind: {:?}",
                    summary.leftover_files.len(),
                    summary.leftover_files
                );
            }
            if summary.abort_latched {
                anyhow::bail!("the stack aborted: failed services {:?}", summary.failed);
            }
        }
        Commands::Replay {
            file,
            domain,
            speed,
            as_fast_as_possible,
            topics,
            all_topics,
            from_s,
            into_live_domain,
        } => {
            let domain = Domain::new(&domain)?;
            let options = auv_launcher::replay::ReplayOptions {
                file,
                speed: (!as_fast_as_possible).then_some(speed),
                topics: auv_launcher::replay::TopicSelection::from_args(topics, all_topics),
                from_s,
                into_live_domain,
            };
            let summary = auv_launcher::replay::replay(&domain, &options)?;
            serde_json::to_writer_pretty(&mut stdout, &summary)?;
            writeln!(stdout)?;
        }
        Commands::Run {
            config,
            mission,
            domain,
            summary,
            runs_dir,
            ready_timeout_s,
            quiet,
        } => {
            let domain = Domain::new(&domain)?;
            let config = StackConfig::load(&config)?;
            let options = auv_launcher::run::RunOptions {
                mission,
                summary,
                runs_dir,
                ready_timeout_s,
                live: !quiet,
            };
            let summary = auv_launcher::run::run(config, domain, &options)?;
            serde_json::to_writer_pretty(&mut stdout, &summary)?;
            writeln!(stdout)?;
            eprintln!("run folder: {}", summary.run_dir.display());
            if !summary.completed {
                anyhow::bail!(
                    "mission not completed: {}",
                    summary.abort_reason.as_deref().unwrap_or("unknown")
                );
            }
        }
        Commands::Keygen { path } => {
            let passphrase = auv_launcher::keygen::write_key_file(&path)?;
            writeln!(
                stdout,
                "{}",
                auv_launcher::keygen::instructions(&path, &passphrase)
            )?;
        }
        Commands::Status { domain, json } => {
            tools::status(&Domain::new(&domain)?, json, &mut stdout)?;
        }
        Commands::Echo {
            topic,
            domain,
            count,
            timeout_s,
        } => {
            let timeout_ns = timeout_s.map(|s| (s.max(0.0) * 1e9) as u64);
            tools::echo(
                &Domain::new(&domain)?,
                &topic,
                count,
                timeout_ns,
                &mut stdout,
            )?;
        }
        Commands::Topics => tools::list_topics(&mut stdout)?,
        Commands::Param { what, domain } => {
            let domain = Domain::new(&domain)?;
            match what {
                ParamWhat::List { prefix, json } => {
                    auv_launcher::param::list(&domain, prefix.as_deref(), json, &mut stdout)?
                }
                ParamWhat::Set { id, value } => {
                    auv_launcher::param::set(&domain, &id, value, &mut stdout)?
                }
            }
        }
        Commands::Chaos {
            duration,
            seed,
            report,
            config,
            mission,
            domain,
            min_gap_s,
            max_gap_s,
            run_dir,
        } => {
            let domain =
                Domain::new(&domain.unwrap_or_else(|| format!("chaos-{}", std::process::id())))?;
            let options = auv_launcher::chaos::ChaosOptions {
                duration_s: duration,
                seed,
                config,
                mission,
                domain,
                min_gap_s,
                max_gap_s: max_gap_s.max(min_gap_s),
                run_dir,
            };
            let outcome = auv_launcher::chaos::chaos(&options)?;
            let json = serde_json::to_string_pretty(&outcome)?;
            if let Some(path) = &report {
                std::fs::write(path, &json)
                    .with_context(|| format!("cannot write {}", path.display()))?;
            }
            writeln!(stdout, "{json}")?;
            eprintln!(
                "{} faults; detect p50 {:.1} ms, safe p50 {:.1} ms, recover p50 {:.0} ms (p90 {:.0}, max {:.0}); {} missions completed; deepest {:.2} m; {} invariants broken",
                outcome.faults.len(),
                outcome.detect_ms.p50,
                outcome.safe_ms.p50,
                outcome.recover_ms.p50,
                outcome.recover_ms.p90,
                outcome.recover_ms.max,
                outcome.missions_completed,
                outcome.deepest_m,
                outcome.violations.len()
            );
            if !outcome.violations.is_empty() {
                anyhow::bail!("invariants broken: {:#?}", outcome.violations);
            }
            if outcome.interrupted {
                anyhow::bail!(
                    "interrupted after {} faults: the stack was stopped, the report covers what ran",
                    outcome.faults.len()
                );
            }
        }
        Commands::Inject {
            fault,
            target,
            domain,
            for_s,
            load,
            priority,
            rate,
            metres,
            ml_per_s,
            level,
            by,
        } => {
            let kind = ipc_types::FaultKind::from_name(&fault).ok_or_else(|| {
                let names: Vec<&str> = ipc_types::FaultKind::ALL.iter().map(|k| k.name()).collect();
                anyhow::anyhow!("no fault `{fault}`: {}", names.join(", "))
            })?;
            let value = match kind {
                ipc_types::FaultKind::Slow => load,
                ipc_types::FaultKind::Corrupt => rate,
                ipc_types::FaultKind::Glitch => metres,
                ipc_types::FaultKind::Leak => ml_per_s,
                ipc_types::FaultKind::Battery => level,
                ipc_types::FaultKind::Overheat => by,
                _ => 0.0,
            };
            let injection = auv_launcher::inject::Injection {
                kind,
                target,
                duration_s: for_s.unwrap_or(0.0),
                value,
                priority,
            };
            let done = auv_launcher::inject::inject(&Domain::new(&domain)?, &injection)?;
            serde_json::to_writer(&mut stdout, &done.record)?;
            writeln!(stdout)?;
        }
        Commands::Command { what, domain } => {
            let domain = Domain::new(&domain)?;
            let mut command = ipc_types::Command {
                header: ipc_types::Header::stamped(
                    auv_runtime::monotonic_ns(),
                    ipc_types::source::TOOL,
                ),
                issuer: ipc_types::Name32::new("auv command"),
                heading_rad: f64::NAN,
                depth_m: f64::NAN,
                speed_mps: f64::NAN,
                ..ipc_types::Command::default()
            };
            match what {
                CommandWhat::Mode {
                    mode,
                    heading_deg,
                    depth_m,
                    speed_mps,
                } => {
                    use ipc_types::ControlMode as M;
                    command.kind = ipc_types::CommandKind::SetMode;
                    command.mode = match mode.as_str() {
                        "idle" => M::Idle,
                        "manual" => M::Manual,
                        "heading-hold" => M::HeadingHold,
                        "depth-hold" => M::DepthHold,
                        "mission" => M::Mission,
                        "surface" => M::Surface,
                        other => anyhow::bail!(
                            "no mode `{other}`: idle, manual, heading-hold, depth-hold, mission, surface"
                        ),
                    };
                    command.heading_rad = heading_deg.map_or(f64::NAN, f64::to_radians);
                    command.depth_m = depth_m.unwrap_or(f64::NAN);
                    command.speed_mps = speed_mps;
                }
                CommandWhat::Aid { aid, state } => {
                    command.arg = match aid.as_str() {
                        "gps" => ipc_types::aid::GPS as u32,
                        "dvl" => ipc_types::aid::DVL as u32,
                        "depth" => ipc_types::aid::DEPTH as u32,
                        other => anyhow::bail!("no aid `{other}`: gps, dvl, depth"),
                    };
                    command.kind = match state.as_str() {
                        "on" => ipc_types::CommandKind::EnableAid,
                        "off" => ipc_types::CommandKind::DisableAid,
                        other => anyhow::bail!("`{other}`: on or off"),
                    };
                }
                CommandWhat::Waypoint { index } => {
                    command.kind = ipc_types::CommandKind::SetWaypoint;
                    command.arg = index;
                }
                CommandWhat::ClearSafety => command.kind = ipc_types::CommandKind::ClearSafety,
            }
            tools::send_command(&domain, command)?;
        }
    }
    Ok(())
}
