//! `poke calibrate`: the robot calibrates its camera itself (paper Sec. III).
//!
//! The arm moves the pusher marker over a grid of points at two heights; at
//! each point the marker's image centroid is paired with the marker position
//! from the nominal kinematics. The image-to-table mapping is fitted to those
//! pairs by least squares (normalized DLT, refined by minimizing the
//! reprojection error) and saved with its residuals. Kinematic errors enter
//! both sides in the same way, as the paper notes, so the mapping reports
//! positions in the robot's own (nominal) frame.
//!
//! Evaluation only: in simulation the true marker positions (ground truth)
//! are compared too, and reported separately. The fit never sees them.

use anyhow::{anyhow, Context as _};
use crate::ipc_set::{Clock, WatchedGate};
use poke_executive::{Pacer, TruthRecorder, DEFAULT_FRAME_TICKS};
use crate::set::{finish, RunningSet, SetOptions};
use nalgebra::Vector3;
use iceoryx2::port::subscriber::Subscriber;
use perception::{
    Calibration, CalibrationOptions, CalibrationSample, DistortionTerms, MarkerGeometry, PerceptionConfig, Registration, Tracker,
};
use poke_executive::MAX_STALE_RETRIES;
use poke_runtime::client::{ClientError, ControllerClient};
use poke_runtime::process;
use poke_contract::*;
use poke_description::{RobotDescription, TableDescription};
use poke_kinematics::KinematicChain;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// `poke calibrate`: the robot calibrates the camera-to-table mapping with its pusher marker.
#[derive(clap::Args, Debug)]
pub struct CalibrateArgs {
    /// hoap3 or pa10, or a robot description file
    #[arg(long, value_name = "NAME", default_value = "hoap3")]
    robot: String,
    /// N x N points per height, two heights (8: 128 points)
    #[arg(long, value_name = "N", default_value_t = 8, value_parser = clap::value_parser!(u64).range(4..=20))]
    grid: u64,
    /// Where to save the calibration [default: out/calibration_<robot>.toml]
    #[arg(long, value_name = "FILE")]
    out: Option<PathBuf>,
    /// iceoryx2 domain
    #[arg(long, value_name = "NAME", default_value = "calibrate", value_parser = crate::cli::domain)]
    domain: Domain,
    /// Simulate the nominal arm (the deliberate model error off)
    #[arg(long)]
    no_kinematic_error: bool,
    /// Directory with robots/ objects/ config/
    #[arg(long, value_name = "DIR")]
    data: Option<String>,
    #[command(flatten)]
    rt: crate::cli::RealtimeFlags,
}

/// Settings of one calibration run.
pub struct CalibrateOptions {
    pub set: SetOptions,
    pub grid: usize,
    pub out: PathBuf,
    /// Calibrate on the set already running in this domain (realtime).
    pub attach: Option<Domain>,
}

/// The processes a calibration needs of an attached set.
const CALIBRATE_NEEDS: [(ProcessKind, &str); 2] = [(ProcessKind::Hardware, "hardware"), (ProcessKind::RtControl, "rt_control")];

/// What a calibration run measured.
pub struct CalibrateResult {
    pub calibration: Calibration,
    pub points: usize,
    pub rejected_frames: usize,
    /// Evaluation against the simulator's ground truth: RMS and max distance
    /// between the mapped marker centroid and the true marker position, m.
    pub truth_rms_m: f64,
    pub truth_max_m: f64,
    /// The same for the nominal kinematics alone (the sim's kinematic error).
    pub kinematic_rms_m: f64,
    /// Points the fitted mapping cannot invert (outside its valid image region).
    pub unmapped: usize,
    /// Evaluation: the mapped markers taken through the registration into
    /// the table frame, against the true markers, RMS m (`None` without a
    /// registration).
    pub registered_rms_m: Option<f64>,
    /// Whether a ground truth existed (a simulator's truth topic): the
    /// `truth_*`, `kinematic_rms_m` and `registered_rms_m` evaluations are
    /// measured only then.
    pub ground_truth: bool,
    /// Why there is no registration, if there is none.
    pub registration_note: Option<String>,
    pub wall_s: f64,
}

/// `poke calibrate`: runs the calibration, prints its result.
pub fn main(args: CalibrateArgs) -> anyhow::Result<()> {
    let opts = options(args);
    let r = calibrate(&opts)?;
    print_result(&opts, &r);
    Ok(())
}

fn options(a: CalibrateArgs) -> CalibrateOptions {
    let mut set = SetOptions::new(a.domain);
    set.full_set = false;
    set.robot = a.robot;
    set.data = a.data;
    set.lockstep = !a.rt.realtime();
    if a.no_kinematic_error {
        set.sim_args.push("--no-kinematic-error".into());
    }
    let out = a.out.unwrap_or_else(|| {
        PathBuf::from(format!("out/calibration_{}.toml", set.robot.trim_end_matches(".toml").rsplit('/').next().unwrap_or("robot")))
    });
    CalibrateOptions { set, grid: a.grid as usize, out, attach: a.rt.attach }
}

pub fn print_result(opts: &CalibrateOptions, r: &CalibrateResult) {
    let c = &r.calibration;
    println!(
        "poke calibrate: {} points ({} frames refused), {} used in the fit, {} rejected as outliers",
        r.points, r.rejected_frames, c.n_points, c.n_rejected
    );
    println!(
        "  fit residuals: {:.3} px RMS ({:.3} px max), {:.3} mm RMS ({:.3} mm max) on the table plane",
        c.residuals.rms_px,
        c.residuals.max_px,
        c.residuals.rms_m * 1e3,
        c.residuals.max_m * 1e3
    );
    if r.ground_truth {
        println!(
            "  evaluation against the simulator's ground truth (not used by the fit): mapped marker vs true marker {:.2} mm RMS, {:.2} mm max; nominal kinematics vs true {:.2} mm RMS; {} points outside the mapping's valid region",
            r.truth_rms_m * 1e3,
            r.truth_max_m * 1e3,
            r.kinematic_rms_m * 1e3,
            r.unmapped
        );
    } else {
        println!("  no ground truth (hardware): only the fit's own residuals above are measured");
    }
    match (&c.registration, &r.registration_note) {
        (Some(g), _) => println!(
            "  registration to the table frame from {} reference marks: residual {:.2} mm RMS ({:.2} mm max); shift [{:.1}, {:.1}] mm, rotation {:.2} deg{}",
            g.n_marks,
            g.rms_m * 1e3,
            g.max_m * 1e3,
            g.matrix[0][2] * 1e3,
            g.matrix[1][2] * 1e3,
            g.rotation().to_degrees(),
            r.registered_rms_m.map_or(String::new(), |e| format!("; evaluation: registered marker vs true {:.2} mm RMS", e * 1e3))
        ),
        (None, Some(note)) => println!("  {note}"),
        (None, None) => {}
    }
    println!("  saved to {} ({:.1} s wall)", opts.out.display(), r.wall_s);
}

/// Largest RMS distance, m, between where a fitted mapping puts the
/// calibration points on their planes and where the arm put them: beyond it
/// the fit is degenerate (its pixel residuals are sub-pixel, about 1 mm on
/// the table per pixel) and one with fewer distortion terms is tried.
const MAX_PLANE_RMS: f64 = 0.005;

/// Runs the calibration against a freshly started set and saves it.
pub fn calibrate(opts: &CalibrateOptions) -> anyhow::Result<CalibrateResult> {
    let wall = Instant::now();
    let desc = crate::run::load_robot(&opts.set)?;
    let data = process::data_root(opts.set.data.clone());
    let pconfig = PerceptionConfig::load(data.join("config/perception.toml"))?;
    // Calibrate on a clear table: the object goes to the table corner
    // farthest from the arm's reachable box (a person moving it aside).
    let mut set_opts = opts.set.clone();
    let t = &desc.tools[0];
    let c = [(t.reach_min[0] + t.reach_max[0]) * 0.5, (t.reach_min[1] + t.reach_max[1]) * 0.5];
    let corners = [[0.22, 0.32], [0.22, -0.32], [-0.22, 0.32], [-0.22, -0.32]];
    let far = corners
        .iter()
        .max_by(|a, b| {
            let da = (a[0] - c[0]).powi(2) + (a[1] - c[1]).powi(2);
            let db = (b[0] - c[0]).powi(2) + (b[1] - c[1]).powi(2);
            da.total_cmp(&db)
        })
        .unwrap();
    set_opts.sim_args.extend(["--object-pose".to_string(), format!("{},{},0", far[0], far[1])]);
    // Paced lockstep: the same frames at the same arm poses in every run.
    set_opts.paced = set_opts.lockstep;
    if let Some(d) = &opts.attach {
        println!(
            "poke calibrate: calibrating on a clear table: the object must stand away from the reach box x {:.3}..{:.3} m, y {:.3}..{:.3} m (e.g. at the table corner [{:.2}, {:.2}], table frame) (domain {d})",
            t.reach_min[0], t.reach_max[0], t.reach_min[1], t.reach_max[1], far[0], far[1]
        );
    }
    let mut set = RunningSet::start_or_attach(&set_opts, opts.attach.as_ref(), &CALIBRATE_NEEDS, Duration::from_secs(30))?;
    // The table's reference marks, for the registration (read once).
    let table = TableDescription::load(data.join("config/table.toml"));
    let result = run_points(&mut set, &desc, &pconfig, opts, table.as_ref().ok());
    let report = set.shutdown();
    let _ = finish(set, report);
    let (samples, truth_pairs, rejected_frames, mark_pixels) = result?;
    if let Ok(path) = std::env::var("POKE_DUMP_SAMPLES") {
        dump_samples(&path, &samples);
    }
    // The fit with the default distortion terms; if that mapping cannot map
    // the used points back to the table (a degenerate distortion fit: before
    // the fit had a prior on the distortion centre, the Hoap-3's samples, a
    // small part of the image at two heights 1.5 cm apart, fitted to 0.4 px
    // with the centre far outside the image, and inverted it put the points
    // 0.3 m off), fewer terms, down to none.
    let mut fit = None;
    let mut last_error = String::new();
    for terms in [DistortionTerms::K1K2Centre, DistortionTerms::K1K2, DistortionTerms::K1, DistortionTerms::None] {
        let mut fit_opts = CalibrationOptions::new(pconfig.image.width, pconfig.image.height);
        fit_opts.distortion = terms;
        match Calibration::fit(&samples, &fit_opts) {
            Ok(f) if f.calibration.residuals.rms_m <= MAX_PLANE_RMS && f.calibration.residuals.rms_px.is_finite() => {
                if terms != DistortionTerms::K1K2Centre {
                    eprintln!("poke calibrate: the fit with more distortion terms could not map every point back to the table; using {terms:?}");
                }
                fit = Some(f);
                break;
            }
            Ok(f) => {
                last_error = format!(
                    "distortion {terms:?}: residuals {} px, {} m RMS (more than {MAX_PLANE_RMS} m: the mapping does not take the points back to the table)",
                    f.calibration.residuals.rms_px, f.calibration.residuals.rms_m
                )
            }
            Err(e) => last_error = format!("distortion {terms:?}: {e}"),
        }
    }
    let mut fit = fit.ok_or_else(|| anyhow!("calibration fit failed: {last_error}"))?;
    // The registration to the table's frame, from its reference marks.
    let mut registration_note = None;
    match &table {
        Ok(table) => match register(&fit.calibration, &mark_pixels, table, &samples) {
            Ok(r) => fit.calibration.registration = Some(r),
            Err(e) => registration_note = Some(format!("no registration to the table: {e}")),
        },
        Err(e) => registration_note = Some(format!("no registration to the table: {e}")),
    }
    if let Some(parent) = opts.out.parent() {
        std::fs::create_dir_all(parent).with_context(|| format!("cannot create {}", parent.display()))?;
    }
    fit.calibration.arm = Some(arm_fingerprint(&desc, opts.set.accurate_arm()));
    fit.calibration.save(&opts.out)?;
    // Evaluation only: mapped centroids against the true marker positions.
    let (mut sq, mut max, mut ksq, mut unmapped, mut rsq) = (0.0, 0.0f64, 0.0, 0usize, 0.0);
    for (image, truth, nominal) in &truth_pairs {
        let Ok(mapped) = fit.calibration.image_to_plane(*image, truth[2]) else {
            unmapped += 1;
            continue;
        };
        let d = ((mapped[0] - truth[0]).powi(2) + (mapped[1] - truth[1]).powi(2)).sqrt();
        sq += d * d;
        max = max.max(d);
        ksq += (nominal[0] - truth[0]).powi(2) + (nominal[1] - truth[1]).powi(2);
        if let Some(g) = &fit.calibration.registration {
            let t = g.to_table(mapped);
            rsq += (t[0] - truth[0]).powi(2) + (t[1] - truth[1]).powi(2);
        }
    }
    let n = (truth_pairs.len() - unmapped).max(1) as f64;
    Ok(CalibrateResult {
        calibration: fit.calibration,
        points: samples.len(),
        rejected_frames,
        truth_rms_m: (sq / n).sqrt(),
        truth_max_m: max,
        unmapped,
        kinematic_rms_m: (ksq / n).sqrt(),
        registered_rms_m: fit.calibration.registration.filter(|_| !truth_pairs.is_empty()).map(|_| (rsq / n).sqrt()),
        ground_truth: !truth_pairs.is_empty(),
        registration_note,
        wall_s: wall.elapsed().as_secs_f64(),
    })
}

/// Calibration samples, evaluation triples (image, true marker, nominal
/// marker), refused frames, and the table marks' image centroids seen with
/// the arm at its ready pose.
type Pairs = (Vec<CalibrationSample>, Vec<([f64; 2], [f64; 3], [f64; 3])>, usize, Vec<[f64; 2]>);

/// The image centroids of the table's reference marks in the first frame:
/// whole blobs of the marks' colour class, off the image border.
fn table_mark_pixels(
    set: &mut RunningSet,
    pacer: &mut Pacer,
    gate: &mut Clock,
    frames: &Subscriber<Ipc, [u8], FrameHeader>,
    tracker: &mut Tracker,
    label: u8,
    cfg: &PerceptionConfig,
) -> anyhow::Result<Vec<[f64; 2]>> {
    let start = Instant::now();
    loop {
        set.check()?;
        if let Ok(Some(frame)) = frames.receive() {
            let h = *frame.user_header();
            if tracker.process(&h, frame.payload()).is_ok() {
                return Ok(tracker
                    .segmenter()
                    .blobs()
                    .iter()
                    .filter(|b| b.label == label && b.area >= cfg.tracker.min_area_px && b.fill >= cfg.tracker.min_fill && !b.touches_border)
                    .map(|b| b.centroid)
                    .collect());
            }
        }
        if start.elapsed() > Duration::from_secs(20) {
            return Err(anyhow!("no camera frame to look for the table's marks in"));
        }
        pacer.pace(&mut WatchedGate::new(gate, set), DEFAULT_FRAME_TICKS)?;
    }
}

/// Marks farther than this from the calibrated region (the samples' box on
/// the table) are not used for the registration, m: there the mapping is an
/// extrapolation of the camera model. (The Hoap-3 calibrates over 10 x 16 cm;
/// its marks, 20-40 cm away, gave a registration 8.7 mm RMS off the sim's
/// truth where the calibration alone was 4.7 mm off.)
const MAX_MARK_DISTANCE: f64 = 0.08;

/// The registration robot frame -> table frame: each mark seen is mapped to
/// the table plane (z = 0) through `cal` and paired with the nearest known
/// mark within 5 cm; marks more than [`MAX_MARK_DISTANCE`] from the region
/// the `samples` cover are left out.
fn register(cal: &Calibration, pixels: &[[f64; 2]], table: &TableDescription, samples: &[CalibrationSample]) -> anyhow::Result<Registration> {
    let mut lo = [f64::INFINITY; 2];
    let mut hi = [f64::NEG_INFINITY; 2];
    for s in samples {
        for k in 0..2 {
            lo[k] = lo[k].min(s.world[k]);
            hi[k] = hi[k].max(s.world[k]);
        }
    }
    let outside = |p: [f64; 2]| {
        let d = [0, 1].map(|k| (lo[k] - p[k]).max(p[k] - hi[k]).max(0.0));
        d[0].hypot(d[1])
    };
    let mut pairs = Vec::new();
    let mut far = 0;
    for px in pixels {
        let Ok(p) = cal.image_to_plane(*px, 0.0) else { continue };
        if outside(p) > MAX_MARK_DISTANCE {
            far += 1;
            continue;
        }
        let nearest = table.marks.iter().min_by(|a, b| {
            (a[0] - p[0]).hypot(a[1] - p[1]).total_cmp(&(b[0] - p[0]).hypot(b[1] - p[1]))
        });
        if let Some(m) = nearest.filter(|m| (m[0] - p[0]).hypot(m[1] - p[1]) < 0.05) {
            if !pairs.iter().any(|(_, t): &([f64; 2], [f64; 2])| t == m) {
                pairs.push((p, *m));
            }
        }
    }
    Registration::fit(&pairs).map_err(|e| {
        anyhow!(
            "{e} (of {} marks in {}; {far} seen more than {:.0} cm from the calibrated region)",
            table.marks.len(),
            table.origin,
            MAX_MARK_DISTANCE * 100.0
        )
    })
}

fn run_points(
    set: &mut RunningSet,
    desc: &RobotDescription,
    pconfig: &PerceptionConfig,
    opts: &CalibrateOptions,
    table: Option<&TableDescription>,
) -> anyhow::Result<Pairs> {
    let node = &set.node;
    let mut client = ControllerClient::new(node)?;
    let frames = camera_image(node)?.subscriber_builder().create().map_err(|e| anyhow!("{e:?}"))?;
    let states = joint_state(node)?.subscriber_builder().create().map_err(|e| anyhow!("{e:?}"))?;
    // Evaluation only, and only where a simulator publishes a ground truth.
    let truth = match TruthRecorder::exists(&set.domain) {
        true => Some(ground_truth(node)?.subscriber_builder().create().map_err(|e| anyhow!("{e:?}"))?),
        false => None,
    };
    let mut tracker = Tracker::new(pconfig)?;
    let mut gate = Clock::open(node, set.realtime)?;
    let gate = &mut gate;
    let mut pacer = match set.realtime {
        true => Pacer::realtime(Duration::from_secs(60)),
        false => Pacer::new(set.paced, Duration::from_secs(60)),
    };
    let chain = KinematicChain::nominal(desc, 0)?;
    let tool = &desc.tools[0];
    let mark_pixels = match table.and_then(|t| tracker.class_label(&t.marker_class)) {
        // Without a frame the calibration goes on, without a registration.
        Some(l) => table_mark_pixels(set, &mut pacer, gate, &frames, &mut tracker, l, pconfig).unwrap_or_default(),
        None => Vec::new(),
    };
    // Calibrated with tool 0: its marker's colour class is the one tracked.
    let label = tracker.class_label(&tool.marker_class).ok_or_else(|| {
        anyhow!("robot {} tool[0].marker_class = {:?}: no colour class of that name in the perception config", desc.name, tool.marker_class)
    })?;
    tracker.set_pusher_label(label);
    let z0 = desc.control.pushing_height;
    let heights = [z0, (z0 + 0.04).min(tool.reach_max[2])];
    let (lo, hi) = (Vector3::from(tool.reach_min), Vector3::from(tool.reach_max));
    let margin = 0.1;
    let n = opts.grid;
    let mut samples = Vec::new();
    let mut pairs = Vec::new();
    let mut rejected = 0usize;
    let mut latest_truth: Option<GroundTruth> = None;
    let mut latest_state: Option<JointState> = None;
    for &z in heights.iter() {
        for i in 0..n {
            for j in 0..n {
                set.check()?;
                if process::termination_requested() {
                    return Err(anyhow!("interrupted"));
                }
                // Boustrophedon order keeps the moves short.
                let jj = if i % 2 == 0 { j } else { n - 1 - j };
                let fx = margin + (1.0 - 2.0 * margin) * i as f64 / (n - 1) as f64;
                let fy = margin + (1.0 - 2.0 * margin) * jj as f64 / (n - 1) as f64;
                let target = Vector3::new(lo.x + (hi.x - lo.x) * fx, lo.y + (hi.y - lo.y) * fy, z);
                let mut goal = PusherGoal {
                    goal_id: client.new_goal_id(),
                    kind: GoalKind::Polyline.code(),
                    n_points: 1,
                    speed: 0.15_f64.min(desc.control.max_tip_speed),
                    ..PusherGoal::default()
                };
                goal.points[0] = [target.x, target.y, target.z];
                let mut attempt = 0;
                let done = loop {
                    client.send_goal_watching(&goal, Duration::from_secs(10), || set.check().map_err(|e| e.to_string()))?;
                    let start = Instant::now();
                    let r = loop {
                        if let Some(r) = client.poll_goal(goal.goal_id, |_| {}) {
                            break r;
                        }
                        set.check()?;
                        if start.elapsed() > Duration::from_secs(60) {
                            return Err(anyhow!("the arm did not reach {target:?} within 60 s of wall time"));
                        }
                        pacer.pace(&mut WatchedGate::new(gate, set), DEFAULT_FRAME_TICKS)?;
                    };
                    match r {
                        // Realtime: a goal aborted by a moment of stale hardware
                        // state is sent again.
                        Err(ClientError::Aborted { faults, .. })
                            if set.realtime && faults & controller_faults::STALE_STATE != 0 && attempt < MAX_STALE_RETRIES =>
                        {
                            attempt += 1;
                            eprintln!("poke calibrate: goal to {target:?} aborted by stale hardware state (faults {faults:#x}): sending it again ({attempt}/{MAX_STALE_RETRIES})");
                            goal.goal_id = client.new_goal_id();
                        }
                        r => break r?,
                    }
                };
                // Let the arm settle, then take a frame exposed after that.
                let settle_ns = done.stamp.t_ns + 100_000_000;
                let start = Instant::now();
                let mut got = None;
                while got.is_none() {
                    set.check()?;
                    while let Ok(Some(s)) = states.receive() {
                        latest_state = Some(*s.payload());
                    }
                    while let Some(Ok(Some(t))) = truth.as_ref().map(|t| t.receive()) {
                        latest_truth = Some(*t.payload());
                    }
                    while let Ok(Some(frame)) = frames.receive() {
                        let h = *frame.user_header();
                        if h.stamp.t_ns < settle_ns {
                            continue;
                        }
                        let Some(js) = latest_state else { continue };
                        let q = poke_kinematics::joint_vector(&js);
                        let marker = chain.marker_position(&q);
                        tracker.set_pusher_marker_geometry(Some(MarkerGeometry { radius: tool.marker_radius, height: marker.z }));
                        if let Ok(dir) = std::env::var("POKE_DUMP_FRAMES") {
                            dump_ppm(&dir, samples.len() + rejected, &h, frame.payload());
                        }
                        match tracker.process(&h, frame.payload()) {
                            Ok(obs) if obs.pusher.is_valid() => got = Some((obs.pusher.centroid, marker)),
                            other => {
                                if std::env::var("POKE_DUMP_FRAMES").is_ok() {
                                    eprintln!("calibrate: point {target:?}: pusher marker not usable: {:?}", other.map(|o| o.pusher));
                                }
                                rejected += 1;
                                got = Some(([f64::NAN; 2], marker));
                            }
                        }
                        break;
                    }
                    if start.elapsed() > Duration::from_secs(20) {
                        return Err(anyhow!("no camera frame after the arm settled at {target:?}"));
                    }
                    pacer.pace(&mut WatchedGate::new(gate, set), DEFAULT_FRAME_TICKS)?;
                }
                let (image, marker) = got.unwrap();
                if !image[0].is_finite() {
                    continue;
                }
                samples.push(CalibrationSample { image, world: [marker.x, marker.y, marker.z] });
                if let Some(t) = latest_truth {
                    // The true marker: the true tip plus the same marker offset.
                    let offset = marker - chain.tip(&poke_kinematics::joint_vector(&latest_state.unwrap())).position;
                    let true_marker = [t.pusher[0] + offset.x, t.pusher[1] + offset.y, t.pusher[2] + offset.z];
                    pairs.push((image, true_marker, [marker.x, marker.y, marker.z]));
                }
            }
        }
    }
    Ok((samples, pairs, rejected, mark_pixels))
}

/// Debugging aid: writes the fit's samples as CSV (`POKE_DUMP_SAMPLES=FILE`),
/// the format of perception's calibration regression data.
fn dump_samples(path: &str, samples: &[CalibrationSample]) {
    let mut t = String::from("image_u,image_v,world_x,world_y,world_z\n");
    for s in samples {
        t += &format!("{},{},{},{},{}\n", s.image[0], s.image[1], s.world[0], s.world[1], s.world[2]);
    }
    if let Err(e) = std::fs::write(path, t) {
        eprintln!("poke calibrate: POKE_DUMP_SAMPLES={path}: {e}");
    }
}

/// Debugging aid: writes a frame as a binary PPM (`POKE_DUMP_FRAMES=DIR`).
fn dump_ppm(dir: &str, index: usize, h: &FrameHeader, pixels: &[u8]) {
    let _ = std::fs::create_dir_all(dir);
    let mut out = format!("P6\n{} {}\n255\n", h.width, h.height).into_bytes();
    for row in 0..h.height as usize {
        let start = row * h.stride as usize;
        out.extend_from_slice(&pixels[start..start + h.width as usize * 3]);
    }
    let _ = std::fs::write(format!("{dir}/frame_{index:04}.ppm"), out);
}

/// The calibration of a run: `given`, or `out/calibration_<robot>.toml`,
/// made first with `grid` if missing. It calibrates the same arm as `set`
/// (with `--no-kinematic-error` among `set.sim_args`, the simulated arm
/// matching its model; otherwise with the robot file's deliberate error).
///
/// A calibration records the arm it was made for ([`arm_fingerprint`]). The
/// one in `out` is made again if it was made for another arm (the robot file
/// changed since, or the deliberate error was on and is now off) or records
/// none (made by an older poke); a `given` one made for another arm is an
/// error, and one that records none is used with a warning.
pub fn ensure_calibration(given: &Option<PathBuf>, out: &Path, set: &SetOptions, grid: usize) -> anyhow::Result<PathBuf> {
    let p = match given {
        Some(p) => p.clone(),
        None => out.join(format!("calibration_{}.toml", crate::explore::robot_stem(&set.robot))),
    };
    let want = arm_fingerprint(&crate::run::load_robot(set)?, set.accurate_arm());
    if p.is_file() {
        let made_for = Calibration::load(&p).map(|c| c.arm);
        match (given.is_some(), made_for) {
            (_, Ok(Some(arm))) if arm == want => return Ok(p),
            (true, Ok(Some(arm))) => {
                return Err(anyhow!(
                    "--calibration {}: made for another arm (arm = {arm:016x}; {} here is {want:016x}: the robot file changed, or --no-kinematic-error differs): run `poke calibrate` again",
                    p.display(),
                    set.robot
                ))
            }
            (true, Ok(None)) => {
                eprintln!("poke: warning: --calibration {} does not record the arm it was made for (an older poke); using it", p.display());
                return Ok(p);
            }
            (true, Err(e)) => return Err(anyhow!("--calibration {}: {e}", p.display())),
            (false, Ok(arm)) => println!(
                "poke: {} was made for another arm ({}; {} here is {want:016x}): calibrating again",
                p.display(),
                arm.map_or("arm not recorded".to_string(), |a| format!("arm = {a:016x}")),
                set.robot
            ),
            (false, Err(e)) => println!("poke: {}: {e}: calibrating again", p.display()),
        }
    } else if given.is_some() {
        return Err(anyhow!("--calibration {}: no such file", p.display()));
    } else {
        println!("poke: no calibration given: calibrating the camera first ({})", p.display());
    }
    let mut cset = SetOptions::new(set.domain.clone());
    cset.robot = set.robot.clone();
    cset.object = set.object.clone();
    cset.data = set.data.clone();
    cset.full_set = false;
    cset.record = set.record.as_ref().map(|r| r.with_suffix("calibrate"));
    if set.accurate_arm() {
        cset.sim_args.push("--no-kinematic-error".into());
    }
    cset.lockstep = set.lockstep;
    let copts = CalibrateOptions { set: cset, grid, out: p.clone(), attach: None };
    let r = calibrate(&copts)?;
    print_result(&copts, &r);
    Ok(p)
}

/// The calibration of an executive attached to a running set: `given`, or
/// `out/calibration_<robot>.toml`; it must exist (it is not made here: the
/// set's perception was started with its own), and it is checked against
/// the calibration perception reports in its heartbeat, if it names one.
pub fn attached_calibration(given: &Option<PathBuf>, out: &Path, robot: &str, set: &RunningSet) -> anyhow::Result<PathBuf> {
    let p = match given {
        Some(p) => p.clone(),
        None => out.join(format!("calibration_{}.toml", crate::explore::robot_stem(robot))),
    };
    let detail = set.monitor.get(ProcessKind::Perception).map(|h| h.detail()).unwrap_or_default();
    if detail.starts_with("no calibration") {
        anyhow::bail!(
            "--attach {}: perception runs without a camera calibration ({detail}): start the set with `poke run --hardware CMD --calibration FILE`",
            set.domain
        );
    }
    if !p.is_file() {
        anyhow::bail!(
            "--attach {}: no calibration at {} (the one the set's perception was started with; give it with --calibration FILE)",
            set.domain,
            p.display()
        );
    }
    println!("poke: attached to domain {} (perception: {detail}); calibration {}", set.domain, p.display());
    Ok(p)
}

/// What a calibration records of the arm it was made for: a hash (FNV-1a,
/// 64 bits, stable across builds and platforms) of the robot's name, its
/// nominal kinematics (convention, base, joints) and the tool it calibrates
/// with; in simulation also of the deliberate kinematic error, unless
/// `accurate_arm` (or the robot file turns it off).
pub fn arm_fingerprint(desc: &RobotDescription, accurate_arm: bool) -> u64 {
    let error = if accurate_arm || !desc.sim_error.enabled { "none".to_string() } else { format!("{:?}", desc.sim_error) };
    let model = format!(
        "{}|{:?}|{:?}|{:?}|{:?}|{:?}|{error}",
        desc.name,
        desc.convention,
        desc.base,
        desc.base_dh,
        desc.joints,
        desc.tools.first()
    );
    model.bytes().fold(0xcbf2_9ce4_8422_2325u64, |h, b| (h ^ b as u64).wrapping_mul(0x0000_0100_0000_01b3))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn set() -> SetOptions {
        let mut s = SetOptions::new(Domain::new("calibrate_unit").unwrap());
        s.data = Some(env!("CARGO_MANIFEST_DIR").to_string());
        s
    }

    #[test]
    fn the_arm_fingerprint_follows_the_model_the_tool_and_the_deliberate_error() {
        let desc = crate::run::load_robot(&set()).unwrap();
        let a = arm_fingerprint(&desc, false);
        assert_eq!(a, arm_fingerprint(&desc.clone(), false));
        assert_ne!(a, arm_fingerprint(&desc, true));
        let mut moved = desc.clone();
        moved.tools[0].tip.xyz[0] += 0.01;
        assert_ne!(a, arm_fingerprint(&moved, false));
        let mut other_tool = desc.clone();
        other_tool.tools[1].marker_height += 0.01;
        assert_eq!(a, arm_fingerprint(&other_tool, false), "only the calibrating tool counts");
    }

    #[test]
    fn a_given_calibration_made_for_another_arm_is_refused() {
        let s = set();
        let desc = crate::run::load_robot(&s).unwrap();
        let samples: Vec<CalibrationSample> = (0..16)
            .map(|i| {
                let (x, y, z) = ((i % 4) as f64 * 0.03, (i / 4) as f64 * 0.03, if i % 2 == 0 { 0.045 } else { 0.06 });
                CalibrationSample { image: [100.0 + 1000.0 * x + 30.0 * z, 100.0 + 1000.0 * y - 50.0 * z], world: [x, y, z] }
            })
            .collect();
        let mut opts = CalibrationOptions::new(640, 480);
        opts.distortion = DistortionTerms::None;
        let mut cal = Calibration::fit(&samples, &opts).unwrap().calibration;
        let dir = std::env::temp_dir().join(format!("poke_calibrate_unit_{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("cal.toml");
        let given = Some(path.clone());
        cal.arm = Some(arm_fingerprint(&desc, false));
        cal.save(&path).unwrap();
        assert_eq!(ensure_calibration(&given, &dir, &s, 8).unwrap(), path);
        cal.arm = Some(0x00ab);
        cal.save(&path).unwrap();
        let e = ensure_calibration(&given, &dir, &s, 8).unwrap_err().to_string();
        assert!(e.contains("made for another arm (arm = 00000000000000ab;") && e.contains("poke calibrate"), "{e}");
        cal.arm = None;
        cal.save(&path).unwrap();
        assert_eq!(ensure_calibration(&given, &dir, &s, 8).unwrap(), path, "an older file is used, with a warning");
        let _ = std::fs::remove_dir_all(&dir);
    }
}
