//! Timing of the per-frame path and the no-allocation checks.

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
    let mut rng = Lcg(2024);
    (0..n)
        .map(|_| {
            let pose = [rng.range(-0.12, 0.22), rng.range(-0.17, 0.17), rng.range(-3.1, 3.1)];
            let mut s = SceneView::default();
            add_square(&mut s, &sq, pose);
            let a = rng.range(0.0, std::f64::consts::TAU);
            add_pusher(&mut s, [pose[0] + 0.08 * a.cos(), pose[1] + 0.08 * a.sin(), 0.0]);
            s
        })
        .collect()
}

#[test]
fn bench_perception_frame_and_renderer() {
    let cfg = perception_config();
    let cal = shared_calibration().calibration;
    let sq = square();
    let mut tracker = Tracker::new(&cfg).unwrap();
    tracker.set_calibration(Some(cal));
    tracker.set_object_marker_geometry(Some(sq.markers.geometry()));
    let est = ObjectPoseEstimator::new(sq.markers, cfg.pose).unwrap();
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
    eprintln!(
        "Tracker::process + pose, 640x480, {} frames ({valid} valid poses): median {med:.3} ms, p99 {p99:.3} ms",
        track_ms.len()
    );
    eprintln!(
        "Renderer::render, 640x480: median {:.3} ms, p99 {:.3} ms, {:.0} traced px per frame (max {max_traced})",
        percentile(&render_ms, 0.5),
        percentile(&render_ms, 0.99),
        traced as f64 / scenes.len() as f64
    );
    println!("{{\"bench\":\"perception_frame\", \"median_ms\":{med:.4}, \"p99_ms\":{p99:.4}}}");
    println!(
        "{{\"bench\":\"sim_camera_render\", \"median_ms\":{:.4}, \"p99_ms\":{:.4}}}",
        percentile(&render_ms, 0.5),
        percentile(&render_ms, 0.99)
    );
    assert!(valid >= 150, "only {valid} of 200 frames gave a pose");
}

#[test]
fn per_frame_path_does_not_allocate() {
    let cfg = perception_config();
    let cal = shared_calibration().calibration;
    let sq = square();
    let mut tracker = Tracker::new(&cfg).unwrap();
    tracker.set_calibration(Some(cal));
    tracker.set_object_marker_geometry(Some(sq.markers.geometry()));
    tracker.set_pusher_marker_geometry(Some(MarkerGeometry { radius: PUSHER_MARKER_RADIUS, height: PUSHER_LENGTH }));
    let est = ObjectPoseEstimator::new(sq.markers, cfg.pose).unwrap();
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
