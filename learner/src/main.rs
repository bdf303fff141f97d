//! `learner`: the offline learner process.
//!
//! In a running set it observes what perception reports (object pose and
//! pusher estimates; never the simulator's ground truth) and counts it in its
//! heartbeat. With `--observe FILE.csv` it also records the pokes someone
//! else does (a human demonstrator; in the simulation the scripted external
//! pusher of `sim_robot --demonstrator`): it feeds perception's object poses
//! and demonstrator-stick positions to [`learner::observed::ObservedPokeDetector`]
//! and appends every observed poke to the data set. Exploration campaigns and
//! training are the `poke explore` and `poke train` commands, which use this
//! crate's library.

use anyhow::{anyhow, bail, Context as _};
use clap::Parser;
use learner::dataset::{DatasetError, PokeDataset};
use learner::measure::PoseSample;
use learner::observed::{ObservedPokeDetector, ObserverConfig, StickSample};
use learner::record::PokeRecord;
use poke_contract::*;
use poke_description::ObjectDescription;
use poke_runtime::process::{self, HeartbeatPublisher};
use std::collections::VecDeque;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Duration;

/// learner: the offline learner process.
#[derive(Debug, Parser)]
#[command(name = "learner", about = "learner: the offline learner process")]
struct Cli {
    /// iceoryx2 domain
    #[arg(long, value_name = "NAME", default_value = "default", value_parser = Domain::new)]
    domain: Domain,
    /// the object on the table: objects/NAME.toml or a path; its footprint for --observe
    #[arg(long, value_name = "NAME|FILE", default_value = "square")]
    object: String,
    /// record the pokes of a demonstrator (someone else's stick, seen by
    /// perception on poke/perception/demonstrator) into this data set
    /// (created, or continued if it exists)
    #[arg(long, value_name = "FILE.csv")]
    observe: Option<PathBuf>,
    /// radius of the demonstrator's stick, m, in (0, 0.05] [default: the
    /// [demonstrator] stick_radius of the perception config]
    #[arg(long, value_name = "M", value_parser = parse_stick_radius, allow_negative_numbers = true)]
    stick_radius: Option<f64>,
    /// perception settings [default: DATA/config/perception.toml]
    #[arg(long, value_name = "FILE")]
    perception_config: Option<PathBuf>,
    /// accepted for symmetry with the other processes
    #[arg(long)]
    lockstep: bool,
    /// accepted for symmetry with the other processes
    #[arg(long)]
    realtime: bool,
    /// data directory
    #[arg(long, value_name = "DIR")]
    data: Option<String>,
}

/// Most samples of one stream held while waiting for the other stream.
const MAX_PENDING: usize = 256;

/// What a demonstrator's stick radius must be.
const STICK_RADIUS_RANGE: &str = "must be a number in (0, 0.05] m";

fn stick_radius_ok(r: f64) -> bool {
    r.is_finite() && r > 0.0 && r <= 0.05
}

/// `--stick-radius M`.
fn parse_stick_radius(s: &str) -> anyhow::Result<f64> {
    match s.parse::<f64>() {
        Ok(r) if stick_radius_ok(r) => Ok(r),
        _ => Err(anyhow!(STICK_RADIUS_RANGE)),
    }
}

fn main() -> ExitCode {
    process::install_termination_handler();
    let config = match load(Cli::parse()) {
        Ok(c) => c,
        Err(e) => {
            eprintln!("learner: error: {e:#}");
            return ExitCode::from(2);
        }
    };
    match run(config) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("learner: error: {e:#}");
            ExitCode::from(1)
        }
    }
}

/// What `--observe` needs.
struct Observe {
    csv: PathBuf,
    vertices: Vec<[f64; 2]>,
    stick_radius: f64,
}

struct Config {
    domain: Domain,
    object: String,
    observe: Option<Observe>,
}

/// The `[demonstrator] stick_radius` of a perception configuration file.
fn stick_radius_from(path: &Path) -> anyhow::Result<f64> {
    let text = std::fs::read_to_string(path).with_context(|| format!("cannot read {}", path.display()))?;
    let value: toml::Value = toml::from_str(&text).with_context(|| path.display().to_string())?;
    let Some(r) = value.get("demonstrator").and_then(|d| d.get("stick_radius")).and_then(|r| r.as_float()) else {
        bail!(
            "{}: no [demonstrator] stick_radius: give --stick-radius M or configure the demonstrator marker",
            path.display()
        );
    };
    if !stick_radius_ok(r) {
        bail!("{}: demonstrator.stick_radius = {r}: {STICK_RADIUS_RANGE}", path.display());
    }
    Ok(r)
}

/// Loads the files the command line names.
fn load(cli: Cli) -> anyhow::Result<Config> {
    let _ = (cli.lockstep, cli.realtime);
    let data = process::data_root(cli.data);
    let object_path = process::data_file(&data, "objects", &cli.object);
    // The object's name (as recorded in the data set): the description's
    // when it is loaded (for --observe), else the argument.
    let Some(csv) = cli.observe else {
        return Ok(Config { domain: cli.domain, object: cli.object, observe: None });
    };
    let object = ObjectDescription::load(&object_path).with_context(|| format!("--object {}", cli.object))?;
    let stick_radius = match cli.stick_radius {
        Some(r) => r,
        None => stick_radius_from(&cli.perception_config.unwrap_or_else(|| data.join("config/perception.toml")))?,
    };
    Ok(Config {
        domain: cli.domain,
        object: object.name().to_string(),
        observe: Some(Observe { csv, vertices: object.vertices().to_vec(), stick_radius }),
    })
}

/// The detector, the data set and the two input streams merged in time order.
struct Observer {
    detector: ObservedPokeDetector,
    dataset: PokeDataset,
    poses: VecDeque<PoseSample>,
    sticks: VecDeque<StickSample>,
    recorded: u64,
}

impl Observer {
    /// Feeds the pending samples in exposure-time order (a pose before the
    /// stick of the same frame); a sample is held until the other stream has
    /// one as recent, unless too many pile up (the other stream is silent).
    fn feed(&mut self) -> Result<(), DatasetError> {
        loop {
            let next_pose = match (self.poses.front(), self.sticks.front()) {
                (Some(p), Some(s)) => p.t_ns <= s.t_ns,
                (Some(_), None) if self.poses.len() > MAX_PENDING => true,
                (None, Some(_)) if self.sticks.len() > MAX_PENDING => false,
                _ => return Ok(()),
            };
            if next_pose {
                let Some(p) = self.poses.pop_front() else { return Ok(()) };
                if let Some(poke) = self.detector.push_pose(p) {
                    self.record(&poke)?;
                }
            } else if let Some(s) = self.sticks.pop_front() {
                self.detector.push_stick(s);
            }
        }
    }

    fn record(&mut self, poke: &PokeRecord) -> Result<(), DatasetError> {
        match self.dataset.append(poke) {
            Ok(()) => {
                self.recorded += 1;
                eprintln!(
                    "learner: observed poke {} ({} in {}): phi {:.1} deg, alpha {:.1} deg, travel {:.4} m at {:.3} m/s, response [{:.3}, {:.3}, {:.3}], flags {:#x}",
                    self.recorded,
                    self.dataset.len(),
                    self.dataset.path().display(),
                    poke.phi.to_degrees(),
                    poke.alpha.to_degrees(),
                    poke.push_length,
                    poke.speed,
                    poke.vx,
                    poke.vy,
                    poke.omega,
                    poke.flags
                );
                Ok(())
            }
            Err(DatasetError::Record(e)) => {
                eprintln!("learner: observed poke not recorded: {e}");
                Ok(())
            }
            Err(e) => Err(e),
        }
    }
}

fn run(config: Config) -> anyhow::Result<()> {
    let Config { domain, object, observe } = config;
    let node = create_node(&domain, "learner")?;
    let mut heartbeat = HeartbeatPublisher::new(&node, ProcessKind::Learner)?;
    let poses = object_pose(&node)?
        .subscriber_builder()
        .create()
        .map_err(|e| anyhow!("cannot subscribe to {OBJECT_POSE}: {e:?}"))?;
    let pushers = pusher_estimate(&node)?
        .subscriber_builder()
        .create()
        .map_err(|e| anyhow!("cannot subscribe to {PUSHER_ESTIMATE}: {e:?}"))?;
    let sticks = match &observe {
        Some(_) => Some(
            demonstrator_estimate(&node)?
                .subscriber_builder()
                .create()
                .map_err(|e| anyhow!("cannot subscribe to {DEMONSTRATOR_ESTIMATE}: {e:?}"))?,
        ),
        None => None,
    };
    let mut observer = match observe {
        Some(o) => {
            let cfg = ObserverConfig { pusher_radius: o.stick_radius, ..ObserverConfig::default() };
            let detector = ObservedPokeDetector::new(&object, &o.vertices, cfg).context("the observed-poke detector")?;
            let dataset = PokeDataset::open_or_create(&o.csv)?;
            if let Some(r) = dataset.repair() {
                eprintln!("learner: {}: cut a truncated last row (line {})", o.csv.display(), r.line);
            }
            eprintln!(
                "learner: observing the demonstrator's pokes of {object} into {} ({} rows so far), stick radius {} m",
                o.csv.display(),
                dataset.len(),
                o.stick_radius
            );
            Some(Observer {
                detector,
                dataset,
                poses: VecDeque::with_capacity(MAX_PENDING + 64),
                sticks: VecDeque::with_capacity(MAX_PENDING + 64),
                recorded: 0,
            })
        }
        None => None,
    };
    // Perception notifies with each frame it processed; the learner wakes on
    // the camera's event, so it does not spin.
    let frames = camera_image_ready(&node)?
        .listener_builder()
        .create()
        .map_err(|e| anyhow!("cannot listen on {CAMERA_IMAGE_READY}: {e:?}"))?;
    let what = if observer.is_some() { "observing and recording" } else { "observing" };
    heartbeat.set_state(ProcessState::Ready, &format!("{what} {object}"));
    eprintln!("learner: ready: {what} object {object} in domain {domain}");
    let mut seen = 0u64;
    let mut valid = 0u64;
    let mut robot_time = 0u64;
    while !process::termination_requested() {
        let _ = frames.timed_wait(|_| {}, Duration::from_millis(100));
        while let Ok(Some(s)) = poses.receive() {
            let e = s.payload();
            seen += 1;
            valid += e.valid as u64;
            robot_time = robot_time.max(e.stamp.t_ns);
            if let Some(o) = &mut observer {
                o.poses.push_back(PoseSample::from(e));
            }
        }
        while let Ok(Some(_)) = pushers.receive() {
            seen += 1;
        }
        if let (Some(sub), Some(o)) = (&sticks, &mut observer) {
            while let Ok(Some(s)) = sub.receive() {
                let e = s.payload();
                seen += 1;
                let ok = e.valid == 1 && e.position[0].is_finite() && e.position[1].is_finite();
                o.sticks.push_back(StickSample { t_ns: e.stamp.t_ns, valid: ok, xy: [e.position[0], e.position[1]] });
            }
            if let Err(e) = o.feed() {
                heartbeat.set_state(ProcessState::Fault, &e.to_string());
                return Err(e.into());
            }
        }
        let recorded = observer.as_ref().map_or(0, |o| o.recorded);
        heartbeat.set_counters(robot_time, &[seen, recorded, valid]);
        heartbeat.tick();
    }
    if let Some(o) = &observer {
        eprintln!("learner: stopped: {} observed pokes recorded in {}", o.recorded, o.dataset.path().display());
    }
    heartbeat.set_state(ProcessState::Stopping, "terminated");
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::CommandFactory;

    #[test]
    fn the_command_line_is_consistent_and_keeps_its_defaults() {
        Cli::command().debug_assert();
        let cli = Cli::try_parse_from(["learner"]).unwrap();
        assert_eq!((cli.domain.name(), cli.object.as_str()), ("default", "square"));
        assert!(cli.observe.is_none() && cli.stick_radius.is_none() && cli.perception_config.is_none());
        let cli = Cli::try_parse_from(["learner", "--observe", "d.csv", "--stick-radius", "0.05", "--lockstep"]).unwrap();
        assert_eq!((cli.observe, cli.stick_radius, cli.lockstep), (Some("d.csv".into()), Some(0.05), true));
    }

    #[test]
    fn the_stick_radius_is_checked_by_the_parser() {
        for bad in ["0", "-0.01", "0.0501", "NaN", "inf", "abc"] {
            let e = Cli::try_parse_from(["learner", "--stick-radius", bad]).unwrap_err();
            assert!(e.to_string().contains(STICK_RADIUS_RANGE) && e.to_string().contains(bad), "{bad}: {e}");
        }
        assert_eq!(parse_stick_radius("0.012").unwrap(), 0.012);
    }
}
