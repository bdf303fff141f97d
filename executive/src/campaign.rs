//! The exploration campaign (paper Sec. IV and VI).
//!
//! The robot pokes the object at random points and angles of contact, and
//! later where its current model is least certain, and appends every poke and
//! the object's measured response to a data set.
//!
//! # One poke
//!
//! 1. wait for a settled valid pose (consecutive valid, still estimates);
//!    reset the object to the centre of the reach box if it is outside the
//!    pokeable region;
//! 2. choose `(phi, alpha)`: uniformly at random for the first
//!    `active_after` pokes, then, every `retrain_every` pokes, retrain a
//!    small model (architecture search on a small grid with a bootstrap
//!    ensemble) and take the reachable candidate of highest ensemble
//!    uncertainty among `candidates` random ones. Pokes that point away from
//!    the object (`|alpha| > pi/2`) are drawn too; the learner is not told
//!    that they leave the object still;
//! 3. plan the geometry ([`learner::poke_geometry`]) and send the poke,
//!    follow its phases;
//! 4. measure the response from the poses before the push start and after the
//!    push end ([`learner::measure`]) and append the record (fsynced) before
//!    the next poke starts.

use crate::ctx::{Ctx, CtxError};
use crate::region::Region;
use crate::running_set::{RunningSet, SetError};
use crate::session::{flag_names, Outcome, Session};
use learner::measure::MeasureConfig;
use poke_planning::{GeometryError, PokeGeometry, PokeSetup, MAX_VIA};
use learner::{quality, search, DatasetError, PokeDataset, PokeModel, PokeRecord, SearchConfig, SearchError, Source, SplitMix64};
use poke_contract::PokeRejection;
use poke_description::{ObjectDescription, RobotDescription};
use std::f64::consts::PI;
use std::path::PathBuf;
use std::time::{Duration, Instant};

/// Resets in a row without a poke before the campaign gives up.
pub const MAX_RESETS_IN_A_ROW: usize = 6;
/// Candidate draws before giving up on a pose (then the object is reset).
pub const MAX_DRAWS: usize = 2000;
/// Poke requests refused in a row before the campaign gives up.
pub const MAX_REFUSED_IN_A_ROW: usize = 20;

/// Settings of a campaign's decisions.
#[derive(Debug, Clone, PartialEq)]
pub struct CampaignOptions {
    /// Total pokes the data set should hold.
    pub pokes: usize,
    /// Random pokes before active selection.
    pub active_after: usize,
    /// Pokes between retrainings.
    pub retrain_every: usize,
    /// Candidates per active choice.
    pub candidates: usize,
    /// Pusher speed, m/s.
    pub speed: f64,
    /// Seed of the choices.
    pub seed: u64,
}

/// Why a campaign stopped before the data set was full.
#[derive(Debug, thiserror::Error)]
pub enum CampaignError {
    /// The running set failed or a stop was requested.
    #[error(transparent)]
    Set(#[from] SetError),
    /// The tools' kinematics.
    #[error(transparent)]
    Ctx(#[from] CtxError),
    /// The data set could not be appended to.
    #[error(transparent)]
    Dataset(#[from] DatasetError),
    /// The object does not fit the robot's reach.
    #[error("object {object} (circumradius {circumradius:.3} m) does not fit the reach of {robot}: no pokeable region")]
    NoPokeableRegion {
        /// The object.
        object: String,
        /// Its circumradius, m.
        circumradius: f64,
        /// The robot.
        robot: String,
    },
    /// The object was reset too often without a poke.
    #[error("{resets} object resets in a row without a poke (last pose {last:?}): check the calibration and the camera")]
    TooManyResets {
        /// Resets in a row (allowed: up to [`MAX_RESETS_IN_A_ROW`]).
        resets: usize,
        /// The last pose seen.
        last: Option<[f64; 3]>,
    },
    /// The controller refused too many pokes in a row.
    #[error("more than {MAX_REFUSED_IN_A_ROW} poke requests refused in a row")]
    TooManyRefused,
}

/// What a campaign did.
#[derive(Debug, Clone, Default)]
pub struct ExploreSummary {
    /// Pokes in the file when the run started.
    pub pokes_before: usize,
    /// Pokes recorded by this run.
    pub pokes_recorded: usize,
    /// Of those, with the VALID flag.
    pub valid: usize,
    /// Of those, aborted by the controller.
    pub aborted: usize,
    /// Of those, with lost markers.
    pub marker_lost: usize,
    /// Of those, chosen by model uncertainty.
    pub active: usize,
    /// Object resets (a person putting the object back).
    pub resets: usize,
    /// Poke requests the controller refused.
    pub rejected: usize,
    /// Times the pusher was moved out of the camera's view to see the object.
    pub parks: usize,
    /// Wall time of the campaign (without the calibration), s.
    pub wall_s: f64,
    /// Simulated (robot) time of the campaign, s.
    pub sim_s: f64,
    /// Wall time of the model retrainings, s.
    pub train_s: f64,
    /// The data set.
    pub data_set: PathBuf,
}

/// A planned candidate poke.
struct Candidate {
    tool: usize,
    geometry: PokeGeometry,
    uncertainty: f64,
}

/// Plans `(phi, alpha)` with the first tool that reaches it.
/// `from[t]`: where tool `t`'s tip is now (its approach starts there).
fn plan(setups: &[PokeSetup], pose: [f64; 3], phi: f64, alpha: f64, from: &[[f64; 2]]) -> Result<(usize, PokeGeometry), GeometryError> {
    let mut last = None;
    for (i, s) in setups.iter().enumerate() {
        match PokeGeometry::plan(s, pose, phi, alpha, from[i]) {
            Ok(g) => return Ok((i, g)),
            Err(e) => last = Some(e),
        }
    }
    Err(last.unwrap_or(GeometryError::NoRoute { needed: MAX_VIA + 1 }))
}

/// A random `(phi, alpha)`: phi in [0, 2 pi), alpha in (-pi, pi].
pub fn draw(rng: &mut SplitMix64) -> (f64, f64) {
    let phi = rng.uniform(0.0, 2.0 * PI).min(2.0 * PI - 1e-12);
    // (-pi, pi]: flip the excluded end.
    let mut alpha = rng.uniform(-PI, PI);
    if alpha <= -PI {
        alpha = PI;
    }
    (phi, alpha)
}

/// Random reachable candidate, or the most uncertain of `n` reachable ones.
fn choose(
    setups: &[PokeSetup],
    pose: [f64; 3],
    from: &[[f64; 2]],
    model: Option<&PokeModel>,
    n: usize,
    rng: &mut SplitMix64,
) -> Option<Candidate> {
    let wanted = if model.is_some() { n } else { 1 };
    let mut best: Option<Candidate> = None;
    let mut found = 0;
    for _ in 0..MAX_DRAWS {
        let (phi, alpha) = draw(rng);
        let Ok((tool, geometry)) = plan(setups, pose, phi, alpha, from) else { continue };
        let uncertainty = model.map(|m| m.uncertainty(phi, alpha)).unwrap_or(f64::NAN);
        found += 1;
        if best.as_ref().is_none_or(|b| uncertainty > b.uncertainty) {
            best = Some(Candidate { tool, geometry, uncertainty });
        }
        if found >= wanted {
            break;
        }
    }
    best
}

/// The campaign's state between pokes.
struct State<'a> {
    rng: SplitMix64,
    id_base: u64,
    next_id: u64,
    model: Option<PokeModel>,
    model_at: usize,
    resets_in_a_row: usize,
    refused_in_a_row: usize,
    after_ns: u64,
    ctx: Ctx<'a>,
}

/// An exploration campaign: the robot, the object, the tools' setups and the
/// settings of the choices.
pub struct Campaign<'a> {
    /// Settings.
    pub opts: &'a CampaignOptions,
    /// The robot.
    pub desc: &'a RobotDescription,
    /// The object (its shape: what vision knows of it).
    pub object: &'a ObjectDescription,
    /// One setup per tool.
    pub setups: &'a [PokeSetup],
    /// The pokeable region.
    region: Region,
    /// The measurement settings.
    mcfg: MeasureConfig,
}

impl<'a> Campaign<'a> {
    /// A campaign; fails if the object has no pokeable region.
    pub fn new(
        opts: &'a CampaignOptions,
        desc: &'a RobotDescription,
        object: &'a ObjectDescription,
        setups: &'a [PokeSetup],
    ) -> Result<Self, CampaignError> {
        let region = Region::new(setups);
        if region.is_empty() {
            return Err(CampaignError::NoPokeableRegion {
                object: object.name().to_string(),
                circumradius: object.circumradius(),
                robot: desc.name.clone(),
            });
        }
        Ok(Campaign { opts, desc, object, setups, region, mcfg: MeasureConfig::default() })
    }

    /// The measurement settings the session's pose stream must use.
    pub fn measure_config(&self) -> &MeasureConfig {
        &self.mcfg
    }

    /// Pokes until `records` holds `opts.pokes`, appending each record to
    /// `dataset` (and `records`) before the next poke starts.
    pub fn run<S: RunningSet>(
        &self,
        s: &mut Session<S>,
        dataset: &mut PokeDataset,
        records: &mut Vec<PokeRecord>,
        summary: &mut ExploreSummary,
        wall: Instant,
    ) -> Result<(), CampaignError> {
        let start_tick = s.set.latest_state().map(|s| s.tick);
        let mut st = State {
            rng: SplitMix64::derived(self.opts.seed, &[0xE4_9105, records.len() as u64]),
            id_base: (std::process::id() as u64) << 32,
            next_id: 0,
            model: None,
            model_at: 0,
            resets_in_a_row: 0,
            refused_in_a_row: 0,
            after_ns: 0,
            ctx: Ctx::new(self.desc, self.setups, 0)?,
        };
        while records.len() < self.opts.pokes {
            s.set.check()?;
            self.step(s, &mut st, dataset, records, summary, wall)?;
        }
        summary.parks = st.ctx.parks;
        if let (Some(a), Some(b)) = (start_tick, s.set.latest_state().map(|s| s.tick)) {
            summary.sim_s = b.saturating_sub(a) as f64 * 1e-3;
        } else if let Some(t0) = s.poses.first_t_ns {
            summary.sim_s = s.poses.latest_t_ns.saturating_sub(t0) as f64 * 1e-9;
        }
        Ok(())
    }

    /// One pass: a settled pose (or a reset), a choice, a poke (appended to
    /// `dataset` and `records`).
    fn step<S: RunningSet>(
        &self,
        s: &mut Session<S>,
        st: &mut State<'a>,
        dataset: &mut PokeDataset,
        records: &mut Vec<PokeRecord>,
        summary: &mut ExploreSummary,
        wall: Instant,
    ) -> Result<(), CampaignError> {
        // 1. A settled pose in the pokeable region.
        let pose = match s.wait_settled(st.after_ns, &mut st.ctx)? {
            Some(pose) if self.region.contains([pose[0], pose[1]]) => pose,
            other => {
                if st.resets_in_a_row >= MAX_RESETS_IN_A_ROW {
                    return Err(CampaignError::TooManyResets { resets: st.resets_in_a_row, last: other });
                }
                let why = match other {
                    Some(q) => format!("at [{:.3}, {:.3}] outside the pokeable region", q[0], q[1]),
                    None => "not seen settled".into(),
                };
                self.reset(s, st, other, summary)?;
                println!("  reset {}: object {} -> home of the reach box", summary.resets, why);
                return Ok(());
            }
        };
        // 2. The poke: random, or where the model is least certain.
        self.maybe_retrain(s, st, records, summary);
        let from = st.ctx.froms(s)?;
        let Some(c) = choose(self.setups, pose, &from, st.model.as_ref(), self.opts.candidates, &mut st.rng) else {
            // Nothing reachable from here: put the object back.
            self.reset(s, st, Some(pose), summary)?;
            println!("  reset {}: no reachable poke at [{:.3}, {:.3}]", summary.resets, pose[0], pose[1]);
            return Ok(());
        };
        self.poke(s, st, pose, c, dataset, records, summary, wall)
    }

    /// Parks around `pose` and puts the object back home.
    fn reset<S: RunningSet>(
        &self,
        s: &mut Session<S>,
        st: &mut State<'a>,
        pose: Option<[f64; 3]>,
        summary: &mut ExploreSummary,
    ) -> Result<(), CampaignError> {
        st.ctx.park(s, pose)?;
        st.next_id += 1;
        st.after_ns = s.reset_object(&self.region, self.object, self.setups, &mut st.rng, st.id_base + st.next_id)?;
        summary.resets += 1;
        st.resets_in_a_row += 1;
        Ok(())
    }

    /// Retrains the uncertainty model on the valid pokes so far when due,
    /// with the simulator parked (the CPUs go to training).
    fn maybe_retrain<S: RunningSet>(&self, s: &mut Session<S>, st: &mut State<'a>, records: &[PokeRecord], summary: &mut ExploreSummary) {
        let n = records.len();
        if !(n >= self.opts.active_after && (st.model.is_none() || n >= st.model_at + self.opts.retrain_every)) {
            return;
        }
        match retrain(s, self.object.name(), records, self.opts.seed) {
            Ok((m, secs)) => {
                summary.train_s += secs;
                println!(
                    "  model retrained on {} valid pokes in {:.1} s (validation RMSE vx {:.3}, vy {:.3}, omega {:.2})",
                    m.meta.n_pokes, secs, m.meta.validation_rmse[0], m.meta.validation_rmse[1], m.meta.validation_rmse[2]
                );
                st.model = Some(m);
            }
            Err(e) => println!("  model not retrained ({e}): choosing at random"),
        }
        st.model_at = n;
    }

    /// Sends the chosen poke, follows and measures it, and appends its
    /// record (nothing if the controller refused it).
    #[allow(clippy::too_many_arguments)]
    fn poke<S: RunningSet>(
        &self,
        s: &mut Session<S>,
        st: &mut State<'a>,
        pose: [f64; 3],
        c: Candidate,
        dataset: &mut PokeDataset,
        records: &mut Vec<PokeRecord>,
        summary: &mut ExploreSummary,
        wall: Instant,
    ) -> Result<(), CampaignError> {
        let n = records.len();
        let speed = self.opts.speed.min(self.desc.control.max_tip_speed);
        let g = &c.geometry;
        st.next_id += 1;
        let poke_id = st.id_base + st.next_id;
        let reply = s.send_poke(g, c.tool, speed, poke_id)?;
        if reply.accepted != 1 {
            summary.rejected += 1;
            st.refused_in_a_row += 1;
            eprintln!(
                "poke explore: poke refused: {:?} (value {}, limit {})",
                PokeRejection::from_code(reply.reason),
                reply.value,
                reply.limit
            );
            if st.refused_in_a_row > MAX_REFUSED_IN_A_ROW {
                return Err(CampaignError::TooManyRefused);
            }
            std::thread::sleep(Duration::from_millis(20));
            return Ok(());
        }
        st.refused_in_a_row = 0;
        st.resets_in_a_row = 0;
        st.ctx.tool = c.tool;
        // 3. Follow it, 4. measure it.
        let (flags, response, status) = match s.follow(poke_id)? {
            Outcome::Aborted(status) => {
                summary.aborted += 1;
                (quality::ABORTED, [f64::NAN; 3], status)
            }
            Outcome::Done(status) => match s.measure(&mut st.ctx, &status, pose, g.travel_after_contact, &self.mcfg)? {
                Ok(m) => (m.flags, m.response, status),
                Err(e) => {
                    let now = s.robot_now_ns();
                    eprintln!(
                        "poke explore: poke {}: {e} (push {:.3}..{:.3} s, newest pose {:.3} s, robot time {:.3} s)",
                        n + 1,
                        status.push_start_ns as f64 * 1e-9,
                        status.push_end_ns as f64 * 1e-9,
                        s.poses.latest_t_ns as f64 * 1e-9,
                        now as f64 * 1e-9
                    );
                    (quality::MARKER_LOST, [f64::NAN; 3], status)
                }
            },
        };
        st.after_ns = s.poses.latest_t_ns;
        let record = PokeRecord {
            object: self.object.name().to_string(),
            phi: g.phi,
            alpha: g.alpha,
            speed,
            push_length: g.travel_after_contact,
            vx: response[0],
            vy: response[1],
            omega: response[2],
            flags,
            t_start_ns: status.push_start_ns,
            t_end_ns: status.push_end_ns.max(status.push_start_ns),
            source: Source::Commanded,
        };
        dataset.append(&record)?;
        records.push(record);
        summary.pokes_recorded += 1;
        summary.valid += (flags & quality::VALID != 0) as usize;
        summary.marker_lost += (flags & quality::MARKER_LOST != 0) as usize;
        summary.active += st.model.is_some() as usize;
        println!(
            "poke {:>4}/{}: phi {:6.1} deg, alpha {:6.1} deg{}, response [{:7.3}, {:7.3}, {:7.2}] {} (speed {:.3}){}, resets {}, wall {:.1} s",
            records.len(),
            self.opts.pokes,
            g.phi.to_degrees(),
            g.alpha.to_degrees(),
            if g.inward { "" } else { " (away)" },
            response[0],
            response[1],
            response[2],
            flag_names(flags),
            response[0].hypot(response[1]),
            if st.model.is_some() { format!(", uncertainty {:.3}", c.uncertainty) } else { String::new() },
            summary.resets,
            wall.elapsed().as_secs_f64()
        );
        Ok(())
    }
}

/// Retrains the uncertainty model on the valid pokes so far, with the
/// simulator parked (the CPUs go to training).
fn retrain<S: RunningSet>(s: &mut Session<S>, object: &str, records: &[PokeRecord], seed: u64) -> Result<(PokeModel, f64), SearchError> {
    let t = Instant::now();
    let cfg = SearchConfig { hidden1: [1, 6], hidden2: [1, 4], ensemble_members: 4, seed, threads: 2, ..SearchConfig::default() };
    let r = s.parked(|| search(object, records, &cfg))?;
    Ok((r.model, t.elapsed().as_secs_f64()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn draws_cover_the_documented_ranges() {
        let mut rng = SplitMix64::new(3);
        let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
        for _ in 0..10_000 {
            let (phi, alpha) = draw(&mut rng);
            assert!((0.0..2.0 * PI).contains(&phi));
            assert!(alpha > -PI && alpha <= PI);
            lo = lo.min(alpha);
            hi = hi.max(alpha);
        }
        assert!(lo < -3.1 && hi > 3.1);
    }
}
