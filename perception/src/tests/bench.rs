//! Timing of the per-frame path (a benchmark, ignored in the default run),
//! the pose rate over random scenes and the no-allocation checks. Every
//! benchmark of the workspace runs with
//! `cargo test --release --workspace -- --ignored --nocapture`.

use super::pipeline::shared_calibration;
use super::scenes::*;
use super::sim_camera::SceneView;
use crate::config::VelocityConfig;
use crate::*;
use std::time::Instant;

fn percentile(sorted: &[f64], p: f64) -> f64 {
    let i = ((sorted.len() - 1) as f64 * p).round() as usize;
    sorted[i]
}

/// 200 scenes: the object at random poses, the pusher (with stick and hand) near it.
fn scenes(n: usize) -> Vec<SceneView> {
    let sq = square();
    let mut rng = SplitMix64::new(2024);
    (0..n)
        .map(|_| {
            let pose = [rng.uniform(-0.12, 0.22), rng.uniform(-0.17, 0.17), rng.uniform(-3.1, 3.1)];
            let mut s = SceneView::default();
            add_square(&mut s, &sq, pose);
            let a = rng.uniform(0.0, std::f64::consts::TAU);
            add_pusher(&mut s, [pose[0] + 0.08 * a.cos(), pose[1] + 0.08 * a.sin(), 0.0]);
            s
        })
        .collect()
}

/// A tracker and pose estimator for the square, calibrated.
fn square_tracker() -> (Tracker, ObjectPoseEstimator, crate::Calibration) {
    let cfg = perception_config();
    let cal = shared_calibration().calibration;
    let sq = square();
    let mut tracker = Tracker::new(&cfg).unwrap();
    tracker.set_calibration(Some(cal));
    tracker.set_object_marker_geometry(Some(sq.markers.geometry()));
    let est = ObjectPoseEstimator::new(sq.markers, cfg.pose).unwrap();
    (tracker, est, cal)
}

/// The object at 200 random poses with the pusher beside it: at least 150
/// frames give a pose.
#[test]
fn most_random_scenes_give_a_pose() {
    let (mut tracker, est, cal) = square_tracker();
    let mut r = renderer();
    let scenes = scenes(200);
    let mut f = vec![0u8; r.frame_len()];
    let mut valid = 0;
    for s in &scenes {
        r.render(s, &mut f).unwrap();
        let obs = tracker.process(&header(), &f).unwrap();
        valid += est.estimate(&obs, &cal).is_ok() as u32;
    }
    assert!(valid >= 150, "only {valid} of 200 frames gave a pose");
}

/// Benchmark: wall time of `Tracker::process` + pose per frame and of the
/// simulator's renderer, 640x480, over the 200 random scenes; prints two JSON lines.
#[test]
#[ignore = "benchmark: per-frame tracking and rendering time"]
fn bench_perception_frame_and_renderer() {
    let (mut tracker, est, cal) = square_tracker();
    let mut r = renderer();
    let scenes = scenes(200);
    let mut frames = Vec::new();
    let mut render_ms = Vec::new();
    let mut traced = 0u64;
    let mut max_traced = 0u64;
    for s in &scenes {
        let mut f = vec![0u8; r.frame_len()];
        let t = Instant::now();
        let info = r.render(s, &mut f).unwrap();
        render_ms.push(t.elapsed().as_secs_f64() * 1e3);
        traced += info.traced_pixels;
        max_traced = max_traced.max(info.traced_pixels);
        frames.push(f);
    }
    let mut track_ms = Vec::new();
    let mut valid = 0;
    for f in &frames {
        let t = Instant::now();
        let obs = tracker.process(&header(), f).unwrap();
        let pose = est.estimate(&obs, &cal);
        track_ms.push(t.elapsed().as_secs_f64() * 1e3);
        valid += pose.is_ok() as u32;
    }
    render_ms.remove(0); // the first frame renders the static background
    render_ms.sort_by(|a, b| a.partial_cmp(b).unwrap());
    track_ms.sort_by(|a, b| a.partial_cmp(b).unwrap());
    let (med, p99) = (percentile(&track_ms, 0.5), percentile(&track_ms, 0.99));
    println!(
        "{{\"bench\":\"perception_frame\",\"frames\":{},\"valid_poses\":{valid},\"median_ms\":{med:.4},\"p99_ms\":{p99:.4}}}",
        track_ms.len()
    );
    println!(
        "{{\"bench\":\"sim_camera_render\",\"median_ms\":{:.4},\"p99_ms\":{:.4},\"traced_pixels_mean\":{:.0},\"traced_pixels_max\":{max_traced}}}",
        percentile(&render_ms, 0.5),
        percentile(&render_ms, 0.99),
        traced as f64 / scenes.len() as f64
    );
}

#[test]
fn per_frame_path_does_not_allocate() {
    let cfg = perception_config();
    let (mut tracker, est, cal) = square_tracker();
    tracker.set_pusher_marker_geometry(Some(MarkerGeometry { radius: PUSHER_MARKER_RADIUS, height: PUSHER_LENGTH }));
    let blend = PusherBlend::new(&cfg.blend, cal.reference_height).unwrap();
    let mut vel = VelocityFilter::new(&VelocityConfig { window: 7, order: 2, max_gap_ms: 200 });
    let mut r = renderer();
    let scenes = scenes(20);
    let mut frame = vec![0u8; r.frame_len()];
    r.render(&scenes[0], &mut frame).unwrap(); // background
    let before = super::allocations();
    let mut poses = 0;
    for (k, s) in scenes.iter().enumerate() {
        r.render(s, &mut frame).unwrap();
        let obs = tracker.process(&header(), &frame).unwrap();
        if let Ok(p) = est.estimate(&obs, &cal) {
            poses += 1;
            let _ = vel.update(k as u64 * 33_000_000, p.pose).unwrap();
        }
        let _ = blend.estimate(&obs.pusher, &cal, [0.0, 0.0, 0.0], [0.0, 0.0, PUSHER_LENGTH]);
    }
    let n = super::allocations() - before;
    assert!(poses > 10);
    assert_eq!(n, 0, "{n} heap allocations in 20 frames of render + track + pose + blend + velocity");
}
