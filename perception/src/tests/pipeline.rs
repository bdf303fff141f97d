//! End to end: render → track → calibrate with the pusher marker → object poses.

use super::scenes::*;
use super::sim_camera::{Capsule, DiscMarker, SceneView, OCCLUDER_GREY};
use crate::*;

/// Pusher-marker calibration samples, as the robot would collect them: the
/// pusher tip on a grid at two heights (tip on the table, tip raised 4 cm),
/// one rendered frame per point, the tracked centroid paired with the marker
/// centre from the (here: exact) kinematics.
pub fn collect_calibration_samples(tracker: &mut Tracker) -> (Vec<CalibrationSample>, usize) {
    let mut r = renderer();
    let mut frame = vec![0u8; r.frame_len()];
    let mut samples = Vec::new();
    let mut refused = 0;
    for &tip_z in &[0.0, 0.04] {
        for i in 0..9 {
            for j in 0..9 {
                let x = -0.17 + 0.44 * i as f64 / 8.0;
                let y = -0.22 + 0.44 * j as f64 / 8.0;
                let mut scene = SceneView::default();
                let marker = add_pusher(&mut scene, [x, y, tip_z]);
                r.render(&scene, &mut frame).unwrap();
                let obs = tracker.process(&header(), &frame).unwrap();
                if obs.pusher.is_valid() {
                    samples.push(CalibrationSample { image: obs.pusher.centroid, world: marker });
                } else {
                    refused += 1;
                }
            }
        }
    }
    (samples, refused)
}

pub struct PoseErrors {
    pub n: usize,
    pub refused: usize,
    pub rms_pos: f64,
    pub max_pos: f64,
    pub rms_heading: f64,
    pub max_heading: f64,
    pub mean_std_pos: f64,
    pub mean_std_heading: f64,
}

fn wrap(a: f64) -> f64 {
    (a + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI
}

/// Renders the square at `n` random poses and measures the pose errors.
pub fn measure_poses(tracker: &mut Tracker, cal: &Calibration, n: usize, map_height: Option<f64>) -> PoseErrors {
    let sq = square();
    let cfg = perception_config();
    let mut markers = sq.markers;
    if let Some(h) = map_height {
        markers.height = h;
    }
    let est = ObjectPoseEstimator::new(markers, cfg.pose).unwrap();
    tracker.set_calibration(Some(*cal));
    tracker.set_object_marker_geometry(Some(markers.geometry()));
    let mut r = renderer();
    let mut frame = vec![0u8; r.frame_len()];
    let mut rng = SplitMix64::new(12345);
    let (mut s_pos, mut m_pos, mut s_h, mut m_h, mut s_sp, mut s_sh) = (0.0, 0.0f64, 0.0, 0.0f64, 0.0, 0.0);
    let mut ok = 0;
    let mut refused = 0;
    for _ in 0..n {
        let pose = [rng.uniform(-0.14, 0.24), rng.uniform(-0.19, 0.19), rng.uniform(-std::f64::consts::PI, std::f64::consts::PI)];
        let mut scene = SceneView::default();
        add_square(&mut scene, &sq, pose);
        r.render(&scene, &mut frame).unwrap();
        let obs = tracker.process(&header(), &frame).unwrap();
        match est.estimate(&obs, cal) {
            Ok(p) => {
                let e = (p.pose[0] - pose[0]).hypot(p.pose[1] - pose[1]);
                let eh = wrap(p.pose[2] - pose[2]).abs();
                s_pos += e * e;
                m_pos = m_pos.max(e);
                s_h += eh * eh;
                m_h = m_h.max(eh);
                s_sp += p.std[0].hypot(p.std[1]);
                s_sh += p.std[2];
                ok += 1;
            }
            Err(e) => {
                eprintln!("pose {pose:?} refused: {e}");
                refused += 1;
            }
        }
    }
    let k = ok.max(1) as f64;
    PoseErrors {
        n: ok,
        refused,
        rms_pos: (s_pos / k).sqrt(),
        max_pos: m_pos,
        rms_heading: (s_h / k).sqrt(),
        max_heading: m_h,
        mean_std_pos: s_sp / k,
        mean_std_heading: s_sh / k,
    }
}

/// The default calibration from rendered pusher-marker frames, computed once.
pub fn shared_calibration() -> &'static CalibrationReport {
    static CAL: std::sync::OnceLock<CalibrationReport> = std::sync::OnceLock::new();
    CAL.get_or_init(|| {
        let mut tracker = Tracker::new(&perception_config()).unwrap();
        let (samples, _) = collect_calibration_samples(&mut tracker);
        Calibration::fit(&samples, &CalibrationOptions::new(640, 480)).unwrap()
    })
}

#[test]
fn single_plane_calibration_misplaces_markers_on_a_different_height() {
    // The paper's plain mapping, calibrated on the pusher-marker plane only
    // (tip on the table, marker at 4.5 cm), applied to object markers on the
    // object's top at 3 cm: the parallax puts the object centimetres off.
    let mut tracker = Tracker::new(&perception_config()).unwrap();
    let (samples, _) = collect_calibration_samples(&mut tracker);
    let low: Vec<CalibrationSample> = samples.into_iter().filter(|s| s.world[2] < 0.05).collect();
    let rep = Calibration::fit(&low, &CalibrationOptions::new(640, 480)).unwrap();
    let cal = rep.calibration;
    assert_eq!(cal.kind, CalibrationKind::Plane);
    assert!(cal.image_to_plane([320.0, 240.0], 0.03).is_err(), "a plane calibration must refuse other heights");
    // Map the object markers with the plane's own height (the naive use).
    let e = measure_poses(&mut tracker, &cal, 40, Some(cal.height_range[0]));
    eprintln!(
        "single plane at z = {:.3} m ({} points, rms {:.3} px / {:.3} mm) used for markers at z = 0.03: \
         pos rms {:.2} mm (max {:.2}), heading rms {:.3} deg",
        cal.height_range[0],
        cal.n_points,
        cal.residuals.rms_px,
        cal.residuals.rms_m * 1e3,
        e.rms_pos * 1e3,
        e.max_pos * 1e3,
        e.rms_heading.to_degrees()
    );
    assert!(cal.residuals.rms_m < 0.5e-3, "the plane fit itself is good on its own plane");
    assert!(e.rms_pos > 5e-3, "parallax of 1.5 cm height must show: {:.2} mm", e.rms_pos * 1e3);
}

#[test]
fn calibrated_pose_meets_1mm_and_half_degree_on_rendered_images() {
    let cfg = perception_config();
    let mut tracker = Tracker::new(&cfg).unwrap();
    let (samples, refused) = collect_calibration_samples(&mut tracker);
    eprintln!("calibration: {} samples, {} frames refused by the tracker", samples.len(), refused);
    assert!(samples.len() >= 100, "only {} calibration samples", samples.len());
    let mut results = Vec::new();
    for terms in [DistortionTerms::None, DistortionTerms::K1, DistortionTerms::K1K2, DistortionTerms::K1K2Centre, DistortionTerms::Full] {
        let mut opts = CalibrationOptions::new(640, 480);
        opts.distortion = terms;
        let rep = Calibration::fit(&samples, &opts).unwrap();
        let c = rep.calibration;
        let e = measure_poses(&mut tracker, &c, 100, None);
        eprintln!(
            "{terms:?} ({} LM iterations): DLT rms {:.3} px / {:.3} mm; refined rms {:.3} px (max {:.3}) / {:.3} mm (max {:.3}); rejected {}; \
             pose over {} (refused {}): pos rms {:.3} mm (max {:.3}), heading rms {:.3} deg (max {:.3}); predicted std {:.3} mm, {:.3} deg",
            rep.iterations,
            rep.dlt.rms_px,
            rep.dlt.rms_m * 1e3,
            c.residuals.rms_px,
            c.residuals.max_px,
            c.residuals.rms_m * 1e3,
            c.residuals.max_m * 1e3,
            c.n_rejected,
            e.n,
            e.refused,
            e.rms_pos * 1e3,
            e.max_pos * 1e3,
            e.rms_heading.to_degrees(),
            e.max_heading.to_degrees(),
            e.mean_std_pos * 1e3,
            e.mean_std_heading.to_degrees(),
        );
        results.push((terms, c, e));
    }
    let (_, cal, e) = results.iter().find(|(t, _, _)| *t == DistortionTerms::K1K2Centre).unwrap();
    assert_eq!(cal.kind, CalibrationKind::Camera);
    assert!(e.refused <= 2, "{} of 100 poses refused", e.refused);
    assert!(e.rms_pos <= 1e-3, "position rms {:.3} mm > 1 mm", e.rms_pos * 1e3);
    assert!(e.rms_heading <= 0.5f64.to_radians(), "heading rms {:.3} deg > 0.5", e.rms_heading.to_degrees());
}

/// The demonstrator's yellow stick marker, rendered beside the square, is
/// found and mapped to where the stick stands (through the calibration at the
/// configured marker height); without it the marker is not found.
#[test]
fn demonstrator_marker_is_tracked_and_mapped_to_the_table() {
    let cfg = perception_config();
    let d = cfg.demonstrator.expect("config/perception.toml has a [demonstrator] table");
    let cal = shared_calibration().calibration;
    let mut tracker = Tracker::new(&cfg).unwrap();
    tracker.set_calibration(Some(cal));
    let mut r = renderer();
    let mut frame = vec![0u8; r.frame_len()];
    let sq = square();
    let mut worst = 0.0f64;
    for (i, xy) in [[0.12, 0.0], [0.02, -0.07], [-0.05, 0.15], [0.2, 0.1]].iter().enumerate() {
        let mut scene = SceneView::default();
        add_square(&mut scene, &sq, [0.015, 0.0, 0.0]);
        scene.demonstrator_marker =
            Some(DiscMarker { centre: [xy[0], xy[1], d.marker_height], radius: d.marker_radius, rgb: [230, 200, 40] });
        let _ = scene.occluders.push(Capsule {
            a: [xy[0], xy[1], 0.001 + d.stick_radius],
            b: [xy[0], xy[1], d.marker_height - d.stick_radius],
            radius: d.stick_radius,
            rgb: OCCLUDER_GREY,
        });
        r.render(&scene, &mut frame).unwrap();
        let obs = tracker.process(&header(), &frame).unwrap();
        assert!(obs.demonstrator.is_valid(), "position {i}: {:?}", obs.demonstrator);
        assert!(obs.object_a.is_valid() && obs.object_b.is_valid(), "position {i}: the object markers were disturbed");
        let p = cal.image_to_plane(obs.demonstrator.centroid, d.marker_height).unwrap();
        worst = worst.max((p[0] - xy[0]).hypot(p[1] - xy[1]));
    }
    assert!(worst < 0.002, "demonstrator position error {worst} m");
    // Not configured: never reported.
    let mut plain = cfg.clone();
    plain.demonstrator = None;
    let obs = Tracker::new(&plain).unwrap().process(&header(), &frame).unwrap();
    assert_eq!(obs.demonstrator.status, MarkerStatus::NotFound);
}
