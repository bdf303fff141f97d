//! Occlusions, missing markers and bad frames: never a silently wrong pose.

use super::pipeline::shared_calibration;
use super::scenes::*;
use super::sim_camera::{Capsule, DiscMarker, SceneView, OCCLUDER_GREY};
use crate::*;
use poke_contract::FrameHeader;

struct Rig {
    tracker: Tracker,
    est: ObjectPoseEstimator,
    cal: Calibration,
    r: super::sim_camera::Renderer,
    frame: Vec<u8>,
}

fn rig() -> Rig {
    let cfg = perception_config();
    let cal = shared_calibration().calibration;
    let sq = square();
    let mut tracker = Tracker::new(&cfg).unwrap();
    tracker.set_calibration(Some(cal));
    tracker.set_object_marker_geometry(Some(sq.markers.geometry()));
    let r = renderer();
    let frame = vec![0u8; r.frame_len()];
    Rig { tracker, est: ObjectPoseEstimator::new(sq.markers, cfg.pose).unwrap(), cal, r, frame }
}

impl Rig {
    fn run(&mut self, scene: &SceneView) -> (Observation, Result<ObjectPose, PoseError>) {
        self.r.render(scene, &mut self.frame).unwrap();
        let obs = self.tracker.process(&header(), &self.frame).unwrap();
        let pose = self.est.estimate(&obs, &self.cal);
        (obs, pose)
    }
}

/// A stick lying across the object top (1 mm above it).
fn stick_over_marker_a(scene: &mut SceneView, pose: [f64; 3], offset: f64) {
    let sq = square();
    // The stick runs along the object's y axis (across the a→b line), shifted
    // by `offset` along the object's x axis from marker A's centre.
    let c = to_world(pose, [sq.markers.a[0] + offset, sq.markers.a[1]]);
    let dir = [-(pose[2].sin()), pose[2].cos()];
    let z = sq.height + 0.004 + 0.001;
    let _ = scene.occluders.push(Capsule {
        a: [c[0] - 0.08 * dir[0], c[1] - 0.08 * dir[1], z],
        b: [c[0] + 0.08 * dir[0], c[1] + 0.08 * dir[1], z],
        radius: 0.004,
        rgb: OCCLUDER_GREY,
    });
}

#[test]
fn stick_across_a_marker_makes_it_invalid_and_the_pose_is_refused() {
    let mut rig = rig();
    let pose = [0.05, 0.02, 0.4];
    let mut scene = SceneView::default();
    add_square(&mut scene, &square(), pose);
    stick_over_marker_a(&mut scene, pose, 0.0);
    let disc = scene.object_markers[0];
    let visible = camera().visible_fraction(&scene, &disc);
    let (obs, res) = rig.run(&scene);
    eprintln!("stick across A: visible {visible:.2}, A = {:?} conf {:.2}", obs.object_a.status, obs.object_a.confidence);
    assert!(visible < 0.8);
    assert!(!obs.object_a.is_valid(), "{:?}", obs.object_a);
    assert!(obs.object_a.confidence < 0.6);
    assert!(obs.object_b.is_valid());
    assert!(matches!(res, Err(PoseError::Marker { which: Marker::A, .. })), "{res:?}");
}

#[test]
fn stick_clipping_a_marker_edge_is_flagged_occluded() {
    let mut rig = rig();
    let mut flagged = 0;
    let mut cases = 0;
    for (k, &offset) in [0.009, 0.010, 0.011, -0.009, -0.010, -0.011].iter().enumerate() {
        let pose = [0.0 + 0.03 * k as f64, -0.05, 0.3 * k as f64];
        let mut scene = SceneView::default();
        add_square(&mut scene, &square(), pose);
        stick_over_marker_a(&mut scene, pose, offset);
        let disc = scene.object_markers[0];
        let visible = camera().visible_fraction(&scene, &disc);
        let (obs, res) = rig.run(&scene);
        eprintln!(
            "offset {offset:+.3}: visible {visible:.2}, A = {:?} (area {} / expected {:.0}, conf {:.2}), pose ok: {}",
            obs.object_a.status,
            obs.object_a.area,
            obs.object_a.expected_area,
            obs.object_a.confidence,
            res.is_ok()
        );
        if visible < 1.0 {
            cases += 1;
            if !obs.object_a.is_valid() && res.is_err() {
                flagged += 1;
            }
        }
    }
    assert!(cases >= 3, "the test scenes must occlude partly");
    assert_eq!(flagged, cases, "every partly hidden marker must be flagged");
}

#[test]
fn stick_near_but_clear_of_the_marker_leaves_it_valid() {
    let mut rig = rig();
    let pose = [0.08, 0.05, -0.7];
    let mut scene = SceneView::default();
    add_square(&mut scene, &square(), pose);
    // 2.5 cm beside marker A, i.e. ~1.2 cm clear of its edge.
    stick_over_marker_a(&mut scene, pose, -0.025);
    let (obs, res) = rig.run(&scene);
    assert!(obs.object_a.is_valid(), "{:?}", obs.object_a);
    let p = res.unwrap();
    let e = (p.pose[0] - pose[0]).hypot(p.pose[1] - pose[1]);
    assert!(e < 1e-3, "pose error {:.3} mm", e * 1e3);
}

#[test]
fn pusher_marker_over_an_object_marker_flags_both() {
    let mut rig = rig();
    let pose = [0.05, 0.0, 0.0];
    let mut scene = SceneView::default();
    add_square(&mut scene, &square(), pose);
    // Pusher marker hovering just above marker B, slightly offset.
    let b = to_world(pose, square().markers.b);
    let _ = scene.pusher_markers.push(DiscMarker { centre: [b[0] - 0.012, b[1], 0.05], radius: PUSHER_MARKER_RADIUS, rgb: GREEN });
    let visible = camera().visible_fraction(&scene, &scene.object_markers[1]);
    let (obs, res) = rig.run(&scene);
    eprintln!("pusher over B: visible {visible:.2}, B {:?} pusher {:?}", obs.object_b.status, obs.pusher.status);
    assert!(visible < 0.95, "the scene must hide part of B");
    assert!(!obs.object_b.is_valid(), "{:?}", obs.object_b);
    assert!(!obs.pusher.is_valid(), "{:?}", obs.pusher);
    assert!(res.is_err());
}

#[test]
fn frame_without_markers_gives_not_found_and_no_pose() {
    let mut rig = rig();
    let (obs, res) = rig.run(&SceneView::default());
    for m in [obs.object_a, obs.object_b, obs.pusher] {
        assert_eq!(m.status, MarkerStatus::NotFound);
        assert_eq!(m.confidence, 0.0);
    }
    assert_eq!(obs.object_markers_found(), 0);
    assert_eq!(res, Err(PoseError::Marker { which: Marker::A, status: MarkerStatus::NotFound }));
    // All-black and all-white frames too.
    for v in [0u8, 255] {
        let frame = vec![v; 640 * 480 * 3];
        let obs = rig.tracker.process(&header(), &frame).unwrap();
        assert_eq!(obs.object_a.status, MarkerStatus::NotFound);
        assert_eq!(obs.pusher.status, MarkerStatus::NotFound);
    }
}

#[test]
fn random_pixels_do_not_panic_and_give_no_valid_pose() {
    let mut rig = rig();
    let mut frame = vec![0u8; 640 * 480 * 3];
    let mut rng = SplitMix64::new(99);
    for p in frame.iter_mut() {
        *p = (rng.next_f64() * 256.0) as u8;
    }
    let obs = rig.tracker.process(&header(), &frame).unwrap();
    eprintln!("random frame: overflow {}, A {:?}, B {:?}", obs.overflow, obs.object_a.status, obs.object_b.status);
    assert!(rig.est.estimate(&obs, &rig.cal).is_err());
}

#[test]
fn bad_frames_get_typed_errors_naming_the_field() {
    let mut rig = rig();
    let frame = vec![0u8; 640 * 480 * 3];
    let h = header();
    let cases: [(FrameHeader, usize, FrameError, &str); 6] = [
        (FrameHeader { format: 7, ..h }, frame.len(), FrameError::Format { value: 7 }, "frame.format = 7"),
        (FrameHeader { width: 320, ..h }, frame.len(), FrameError::Width { value: 320, expected: 640 }, "frame.width = 320"),
        (FrameHeader { height: 481, ..h }, frame.len(), FrameError::Height { value: 481, expected: 480 }, "frame.height = 481"),
        (FrameHeader { stride: 1000, ..h }, frame.len(), FrameError::Stride { value: 1000, min: 1920 }, "frame.stride = 1000"),
        (h, frame.len() - 1, FrameError::Truncated { len: frame.len() - 1, required: frame.len() }, "truncated"),
        (h, 0, FrameError::Truncated { len: 0, required: frame.len() }, "frame pixels = 0"),
    ];
    for (hdr, len, want, text) in cases {
        let e = rig.tracker.process(&hdr, &frame[..len]).unwrap_err();
        assert_eq!(e, want);
        assert!(e.to_string().contains(text), "{e}");
    }
    // A padded stride is fine.
    let padded = vec![0u8; 2000 * 480];
    assert!(rig.tracker.process(&FrameHeader { stride: 2000, ..h }, &padded).is_ok());
}

#[test]
fn grey_fringe_of_a_blue_marker_on_a_yellow_top_is_not_an_occluder() {
    // Regression: blue and the yellowish object top are near-complementary,
    // so the blurred 1-px ring around a blue marker passes through grey and
    // was classified "occluder": every blue marker came out `Occluded` in a
    // scene without any occluder. Occluder blobs below
    // `occluder_min_area_px` are now ignored.
    let mut rig = rig();
    let mut rng = SplitMix64::new(77);
    for _ in 0..10 {
        let pose = [rng.uniform(-0.1, 0.2), rng.uniform(-0.15, 0.15), rng.uniform(-3.0, 3.0)];
        let mut scene = SceneView::default();
        add_square(&mut scene, &square(), pose);
        let (obs, res) = rig.run(&scene);
        assert_ne!(obs.object_b.status, MarkerStatus::Occluded, "pose {pose:?}");
        assert!(res.is_ok(), "pose {pose:?}: {res:?}");
    }
}

#[test]
fn two_tools_on_the_hand_the_active_tools_colour_is_tracked() {
    // Two sticks 10 cm apart (the Hoap-3's near and far tools), green and
    // magenta markers at the same height: the tracker must report the
    // marker of the class it was told to track, and never the other one.
    let mut rig = rig();
    let mut scene = SceneView::default();
    let near = [0.0, -0.05, 0.045];
    let far = [0.10, -0.05, 0.045];
    let _ = scene.pusher_markers.push(DiscMarker { centre: near, radius: PUSHER_MARKER_RADIUS, rgb: GREEN });
    let _ = scene.pusher_markers.push(DiscMarker { centre: far, radius: PUSHER_MARKER_RADIUS, rgb: [200, 40, 200] });
    rig.tracker.set_pusher_marker_geometry(Some(MarkerGeometry { radius: PUSHER_MARKER_RADIUS, height: 0.045 }));
    for (class, want) in [("pusher", near), ("pusher_far", far), ("pusher", near)] {
        let label = rig.tracker.class_label(class).unwrap();
        rig.tracker.set_pusher_label(label);
        let (obs, _) = rig.run(&scene);
        assert!(obs.pusher.is_valid(), "{class}: {:?}", obs.pusher);
        assert_eq!(obs.pusher.candidates, 1, "{class}: the other tool's marker is not a candidate");
        let xy = rig.cal.image_to_plane(obs.pusher.centroid, 0.045).unwrap();
        let e = (xy[0] - want[0]).hypot(xy[1] - want[1]);
        assert!(e < 1e-3, "{class}: tracked marker {:.1} mm from the active tool's", e * 1e3);
    }
}
