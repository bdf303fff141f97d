//! Unit tests of the algorithms on synthetic data (no rendering).

use crate::config::{BlendConfig, SegmenterConfig, VelocityConfig};
use crate::*;
use nalgebra::{Matrix3, Matrix3x4, Vector3};
use poke_numeric::LmOptions;

/// A pinhole camera (3×4) looking down at the table from the robot's head.
fn synthetic_camera() -> Matrix3x4<f64> {
    let k = Matrix3::new(420.0, 0.0, 321.0, 0.0, 418.0, 243.0, 0.0, 0.0, 1.0);
    let c = Vector3::new(-0.3, 0.01, 0.4);
    let f = (Vector3::new(0.03, 0.0, 0.0) - c).normalize();
    let x = f.cross(&Vector3::z()).normalize();
    let y = f.cross(&x);
    let r = Matrix3::from_rows(&[x.transpose(), y.transpose(), f.transpose()]);
    let t = -r * c;
    k * Matrix3x4::from_columns(&[r.column(0).into(), r.column(1).into(), r.column(2).into(), t])
}

fn grid(n: usize, z: f64) -> Vec<[f64; 3]> {
    let mut v = Vec::new();
    for i in 0..n {
        for j in 0..n {
            v.push([-0.18 + 0.46 * i as f64 / (n - 1) as f64, -0.22 + 0.44 * j as f64 / (n - 1) as f64, z]);
        }
    }
    v
}

fn project(p: &Matrix3x4<f64>, w: [f64; 3]) -> [f64; 2] {
    let v = p * nalgebra::Vector4::new(w[0], w[1], w[2], 1.0);
    [v.x / v.z, v.y / v.z]
}

fn gauss(rng: &mut super::scenes::SplitMix64) -> f64 {
    let u1 = rng.next_f64().max(1e-12);
    let u2 = rng.next_f64();
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

#[test]
fn homography_fit_recovers_a_known_mapping_exactly_from_noise_free_points() {
    let p = synthetic_camera();
    let plane: Vec<[f64; 2]> = grid(6, 0.0).iter().map(|w| [w[0], w[1]]).collect();
    let image: Vec<[f64; 2]> = grid(6, 0.0).iter().map(|w| project(&p, *w)).collect();
    let h = Homography::fit_dlt(&image, &plane).unwrap();
    let r = h.refine(&image, &plane, &LmOptions::default()).unwrap();
    for hh in [h, r] {
        // Check on points that were not fitted.
        for w in grid(5, 0.0) {
            let q = hh.apply(project(&p, w)).unwrap();
            assert!((q[0] - w[0]).abs() < 1e-10 && (q[1] - w[1]).abs() < 1e-10, "{q:?} vs {w:?}");
        }
        let (rms_px, _, rms_m, _) = hh.errors(&image, &plane);
        assert!(rms_px < 1e-7 && rms_m < 1e-10, "{rms_px} px {rms_m} m");
    }
}

#[test]
fn homography_refinement_lowers_the_reprojection_error_of_noisy_points() {
    let p = synthetic_camera();
    let mut rng = super::scenes::SplitMix64::new(7);
    let pts = grid(11, 0.0);
    let plane: Vec<[f64; 2]> = pts.iter().map(|w| [w[0], w[1]]).collect();
    let image: Vec<[f64; 2]> = pts
        .iter()
        .map(|w| {
            let u = project(&p, *w);
            [u[0] + 0.5 * gauss(&mut rng), u[1] + 0.5 * gauss(&mut rng)]
        })
        .collect();
    let dlt = Homography::fit_dlt(&image, &plane).unwrap();
    let refined = dlt.refine(&image, &plane, &LmOptions::default()).unwrap();
    let (d_px, d_max, d_m, _) = dlt.errors(&image, &plane);
    let (r_px, r_max, r_m, _) = refined.errors(&image, &plane);
    // Against the truth, on a fresh grid.
    let truth_err = |h: &Homography| {
        let mut s = 0.0;
        let g = grid(7, 0.0);
        for w in &g {
            let q = h.apply(project(&p, *w)).unwrap();
            s += (q[0] - w[0]).powi(2) + (q[1] - w[1]).powi(2);
        }
        (s / g.len() as f64).sqrt()
    };
    eprintln!(
        "121 points, 0.5 px noise: normalized DLT rms {d_px:.4} px (max {d_max:.3}) / {:.4} mm, truth error {:.4} mm; \
         refined rms {r_px:.4} px (max {r_max:.3}) / {:.4} mm, truth error {:.4} mm",
        d_m * 1e3,
        truth_err(&dlt) * 1e3,
        r_m * 1e3,
        truth_err(&refined) * 1e3
    );
    assert!(r_px <= d_px + 1e-12, "refinement must not raise the reprojection error");
    // 0.5 px per axis → rms of the 2-D error ≈ 0.5·√2·√(1 − 8/242).
    assert!((r_px - 0.5 * 2f64.sqrt()).abs() < 0.12, "{r_px}");
}

#[test]
fn homography_refuses_collinear_points() {
    let image: Vec<[f64; 2]> = (0..10).map(|i| [i as f64 * 10.0, i as f64 * 5.0]).collect();
    let plane: Vec<[f64; 2]> = (0..10).map(|i| [i as f64 * 0.01, 0.0]).collect();
    assert!(matches!(Homography::fit_dlt(&image, &plane), Err(FitError::Degenerate { .. })));
    assert!(matches!(Homography::fit_dlt(&image[..3], &plane[..3]), Err(FitError::TooFewPoints { n: 3, min: 4 })));
    let mut bad = image.clone();
    bad[4][1] = f64::NAN;
    assert_eq!(Homography::fit_dlt(&bad, &plane), Err(FitError::NotFinite { index: 4 }));
}

fn synthetic_samples(dist: &LensDistortion, heights: &[f64]) -> Vec<CalibrationSample> {
    let p = synthetic_camera();
    let mut v = Vec::new();
    for &z in heights {
        for w in grid(9, z) {
            v.push(CalibrationSample { image: dist.distort(project(&p, w)), world: w });
        }
    }
    v
}

#[test]
fn camera_calibration_recovers_known_camera_and_distortion_exactly() {
    let mut dist = LensDistortion::identity(640, 480);
    dist.k1 = -0.08;
    dist.k2 = 0.01;
    dist.centre = [324.0, 236.5];
    let samples = synthetic_samples(&dist, &[0.02, 0.06]);
    // The default prior on the distortion centre pulls it towards the image
    // centre: on noiseless data that costs 3e-4 px. Exactness is checked
    // without it.
    let mut opts = CalibrationOptions::new(640, 480);
    let with_prior = Calibration::fit(&samples, &opts).unwrap().calibration;
    assert!(with_prior.residuals.rms_px < 1e-3 && with_prior.residuals.rms_m < 1e-6, "{:?}", with_prior.residuals);
    opts.centre_sigma_px = 1e12;
    let rep = Calibration::fit(&samples, &opts).unwrap();
    let c = rep.calibration;
    eprintln!("synthetic camera fit: dlt rms {:.3} px, refined {:.2e} px, {} iterations", rep.dlt.rms_px, c.residuals.rms_px, rep.iterations);
    // The synthetic camera is centred at (-0.3, 0.01, 0.4).
    let centre = c.camera_centre().unwrap();
    assert!((centre[0] + 0.3).abs() < 1e-6 && (centre[1] - 0.01).abs() < 1e-6 && (centre[2] - 0.4).abs() < 1e-6, "{centre:?}");
    // A marker 1 mm higher than where the ray is cut moves the mapped point
    // by the parallax: check against the calibration's own mapping.
    let (m, z) = ([0.05, -0.08], 0.045);
    let pixel = c.world_to_image([m[0], m[1], z + 0.001]).unwrap();
    let seen = c.image_to_plane(pixel, z).unwrap();
    let g = height_parallax(centre, m, z, 1.0);
    assert!((seen[0] - m[0] - 0.001 * g[0]).abs() < 1e-5 && (seen[1] - m[1] - 0.001 * g[1]).abs() < 1e-5, "{seen:?} {g:?}");
    assert_eq!(height_parallax(centre, m, 0.5, 1.0), [0.0; 2], "a camera below the marker");
    assert_eq!(c.kind, CalibrationKind::Camera);
    assert!(c.residuals.rms_px < 1e-6, "{}", c.residuals.rms_px);
    assert!((c.distortion.k1 + 0.08).abs() < 1e-5 && (c.distortion.k2 - 0.01).abs() < 1e-5, "{:?}", c.distortion);
    // Map at a height between and outside the calibrated ones.
    let p = synthetic_camera();
    for z in [0.0, 0.03, 0.05, 0.09] {
        for w in grid(4, z) {
            let q = c.image_to_plane(dist.distort(project(&p, w)), z).unwrap();
            assert!((q[0] - w[0]).hypot(q[1] - w[1]) < 1e-7, "z {z}: {q:?} vs {w:?}");
        }
    }
    assert!(matches!(c.image_to_plane([320.0, 240.0], 0.2), Err(MapError::Height { .. })));
}

#[test]
fn calibration_rejects_a_gross_outlier_and_reports_it() {
    let dist = LensDistortion::identity(640, 480);
    let mut samples = synthetic_samples(&dist, &[0.04]);
    let mut rng = super::scenes::SplitMix64::new(3);
    for s in samples.iter_mut() {
        s.image[0] += 0.1 * gauss(&mut rng);
        s.image[1] += 0.1 * gauss(&mut rng);
    }
    samples[17].image[0] += 6.0; // a partly hidden marker
    let mut opts = CalibrationOptions::new(640, 480);
    opts.distortion = DistortionTerms::None;
    let rep = Calibration::fit(&samples, &opts).unwrap();
    assert!(rep.rejected.contains(&17), "{:?}", rep.rejected);
    assert!(rep.rejected.len() <= 2, "{:?}", rep.rejected);
    assert_eq!(rep.calibration.kind, CalibrationKind::Plane);
    assert!(rep.calibration.residuals.rms_px < 0.2);
}

#[test]
fn calibration_refuses_bad_sample_sets() {
    let dist = LensDistortion::identity(640, 480);
    let opts = CalibrationOptions::new(640, 480);
    let s = synthetic_samples(&dist, &[0.04]);
    assert!(matches!(Calibration::fit(&s[..5], &opts), Err(CalibrationError::TooFewPoints { n: 5, .. })));
    let mut two = synthetic_samples(&dist, &[0.04, 0.043]);
    assert!(matches!(Calibration::fit(&two, &opts), Err(CalibrationError::HeightSpan { .. })));
    two[3].world[0] = f64::INFINITY;
    assert_eq!(Calibration::fit(&two, &opts).unwrap_err(), CalibrationError::NotFinite { index: 3 });
    let mut out = s.clone();
    out[2].image = [700.0, 10.0];
    let e = Calibration::fit(&out, &opts).unwrap_err();
    assert!(e.to_string().contains("sample[2].image"), "{e}");
}

#[test]
fn calibration_file_round_trips_and_bad_files_are_refused() {
    let mut dist = LensDistortion::identity(640, 480);
    dist.k1 = -0.05;
    let samples = synthetic_samples(&dist, &[0.03, 0.07]);
    let mut cal = Calibration::fit(&samples, &CalibrationOptions::new(640, 480)).unwrap().calibration;
    assert_eq!(Calibration::from_toml_str(&cal.to_toml_string()).unwrap(), cal);
    cal.arm = Some(0x0123_4567_89ab_cdef);
    let text = cal.to_toml_string();
    assert!(text.contains("arm = \"0123456789abcdef\""), "{text}");
    let back = Calibration::from_toml_str(&text).unwrap();
    assert_eq!(back, cal);
    // A file without `arm` (older ones) loads with None.
    let old: String = text.lines().filter(|l| !l.starts_with("arm = ")).map(|l| format!("{l}\n")).collect();
    assert_eq!(Calibration::from_toml_str(&old).unwrap().arm, None);
    let e = Calibration::from_toml_str(&text.replace("0123456789abcdef", "hoap3")).unwrap_err();
    assert_eq!(e.to_string(), "calibration file arm = \"hoap3\": must be 16 hex digits");
    let path = std::env::temp_dir().join(format!("poke_calibration_test_{}.toml", std::process::id()));
    cal.save(&path).unwrap();
    assert_eq!(Calibration::load(&path).unwrap(), cal);
    let _ = std::fs::remove_file(&path);
    let e = Calibration::from_toml_str(&text.replace("version = 1", "version = 2")).unwrap_err();
    assert_eq!(
        e,
        CalibrationLoadError::File(poke_description::ConfigError::Version { origin: "calibration file".into(), found: 2, expected: 1 })
    );
    let e = Calibration::from_toml_str(&text.replace("kind = \"camera\"", "kind = \"fisheye\"")).unwrap_err();
    assert!(matches!(e, CalibrationLoadError::Kind { .. }));
    let e = Calibration::from_toml_str(&text.replace("scale = 320.0", "scale = nan")).unwrap_err();
    assert!(e.to_string().contains("distortion.scale = NaN"), "{e}");
    let e = Calibration::from_toml_str(&text.replace("scale = 320.0", "scale = -1.0")).unwrap_err();
    assert!(e.to_string().contains("distortion.scale = -1"), "{e}");
    assert!(matches!(
        Calibration::from_toml_str("version = 1"),
        Err(CalibrationLoadError::File(poke_description::ConfigError::Parse { .. }))
    ));
    let e = Calibration::load("/nonexistent/calibration.toml").unwrap_err();
    assert!(e.to_string().starts_with("/nonexistent/calibration.toml: cannot read: "), "{e}");
}

fn seg_config() -> SegmenterConfig {
    SegmenterConfig { max_runs: 1000, max_blobs: 100, connectivity: 8 }
}

fn classes() -> Vec<ColourClass> {
    crate::config::PerceptionConfig::from_toml_str(super::scenes::PERCEPTION_TOML).unwrap().classes
}

#[test]
fn segmenter_finds_exact_area_centroid_and_moments_of_a_rectangle() {
    let (w, h) = (64, 48);
    let mut img: Vec<u8> = [150u8, 140, 120].repeat(w * h);
    // Red rectangle columns 10..=19, rows 5..=9.
    for y in 5..10 {
        for x in 10..20 {
            img[(y * w + x) * 3..][..3].copy_from_slice(&[200, 40, 40]);
        }
    }
    let mut s = Segmenter::new(&classes(), &seg_config(), w, h);
    s.segment(w, h, w * 3, &img).unwrap();
    let b: Vec<&Blob> = s.blobs().iter().filter(|b| b.label == s.label_of("object_a").unwrap()).collect();
    assert_eq!(b.len(), 1);
    let b = b[0];
    assert_eq!(b.area, 50);
    assert_eq!(b.centroid, [14.5, 7.0]);
    assert_eq!(b.bbox, [10, 5, 19, 9]);
    // Continuous rectangle 10 × 5: var = w²/12, h²/12.
    assert!((b.cov[0] - 100.0 / 12.0).abs() < 1e-12 && (b.cov[1] - 25.0 / 12.0).abs() < 1e-12 && b.cov[2].abs() < 1e-12);
    // Rectangle fill: area / (4π √det) = 50 / (4π · 50/12) = 3/π.
    assert!((b.fill - 3.0 / std::f64::consts::PI).abs() < 1e-12);
    assert!(!b.touches_border);
}

#[test]
fn diagonal_touch_after_runs_ending_together_is_connected() {
    // Regression: a two-pointer run merge that advanced past a run of the row
    // above when both ended at the same column missed the 8-connected
    // diagonal neighbour that starts exactly there.
    //   row 0: A A A B B      (A = blue, B = red)
    //   row 1: . . R . .      → R (red) touches the red B run diagonally
    let (w, h) = (5, 2);
    let mut img: Vec<u8> = [150u8, 140, 120].repeat(w * h);
    for x in 0..3 {
        img[x * 3..][..3].copy_from_slice(&[40, 70, 200]);
    }
    for x in 3..5 {
        img[x * 3..][..3].copy_from_slice(&[200, 40, 40]);
    }
    img[(w + 2) * 3..][..3].copy_from_slice(&[200, 40, 40]);
    let mut s = Segmenter::new(&classes(), &seg_config(), w, h);
    s.segment(w, h, w * 3, &img).unwrap();
    let red = s.label_of("object_a").unwrap();
    let reds: Vec<&Blob> = s.blobs().iter().filter(|b| b.label == red).collect();
    assert_eq!(reds.len(), 1, "{:?}", s.blobs());
    assert_eq!(reds[0].area, 3);
    // With 4-connectivity they are separate.
    let mut s4 = Segmenter::new(&classes(), &SegmenterConfig { connectivity: 4, ..seg_config() }, w, h);
    s4.segment(w, h, w * 3, &img).unwrap();
    assert_eq!(s4.blobs().iter().filter(|b| b.label == red).count(), 2);
}

#[test]
fn segmenter_merges_a_u_shape_and_reports_overflow() {
    let (w, h) = (20, 10);
    let mut img: Vec<u8> = [150u8, 140, 120].repeat(w * h);
    let mut set = |x: usize, y: usize| img[(y * w + x) * 3..][..3].copy_from_slice(&[40, 200, 60]);
    for y in 1..8 {
        set(2, y);
        set(8, y);
    }
    for x in 2..9 {
        set(x, 8);
    }
    let mut s = Segmenter::new(&classes(), &seg_config(), w, h);
    s.segment(w, h, w * 3, &img).unwrap();
    assert_eq!(s.blobs().len(), 1);
    assert_eq!(s.blobs()[0].area, 7 + 7 + 7);
    assert!(!s.overflowed());
    // A checkerboard needs more runs than 1000.
    let (w, h) = (64, 48);
    let mut img = vec![150u8; w * h * 3];
    for y in 0..h {
        for x in 0..w {
            if (x + y) % 2 == 0 {
                img[(y * w + x) * 3..][..3].copy_from_slice(&[200, 40, 40]);
            }
        }
    }
    let mut s = Segmenter::new(&classes(), &seg_config(), w, h);
    s.segment(w, h, w * 3, &img).unwrap();
    assert!(s.overflowed());
    assert!(matches!(s.segment(w + 1, h, w * 3, &img), Err(SegmentError::Size { .. })));
}

#[test]
fn colour_classes_follow_the_hsv_boxes() {
    let cfg = crate::config::PerceptionConfig::from_toml_str(super::scenes::PERCEPTION_TOML).unwrap();
    let s = Segmenter::new(&cfg.classes, &cfg.segmenter, 640, 480);
    let l = |n| s.label_of(n).unwrap();
    for gain in [0.85, 1.0, 1.15] {
        let g = |c: [u8; 3]| [(c[0] as f64 * gain) as u8, (c[1] as f64 * gain) as u8, (c[2] as f64 * gain) as u8];
        assert_eq!(s.classify(g(super::scenes::RED)), l("object_a"));
        assert_eq!(s.classify(g(super::scenes::BLUE)), l("object_b"));
        assert_eq!(s.classify(g(super::scenes::GREEN)), l("pusher"));
        assert_eq!(s.classify(g([200, 40, 200])), l("pusher_far"), "the Hoap-3 far stick's magenta");
        assert_eq!(s.classify(g([40, 190, 210])), l("table_mark"), "the table's cyan reference marks");
        assert_eq!(s.classify(g([128, 128, 132])), l("occluder"));
        assert_eq!(s.classify(g(super::scenes::OBJECT_TOP)), 0);
        assert_eq!(s.classify(g([150, 140, 120])), 0, "table");
    }
    assert_eq!(s.classify([35, 35, 40]), 0, "floor");
}

#[test]
fn perception_config_parses_and_names_bad_fields() {
    let text = super::scenes::PERCEPTION_TOML;
    let cfg = PerceptionConfig::from_toml_str(text).unwrap();
    assert_eq!(cfg.classes.len(), 6);
    let e = PerceptionConfig::from_toml_str(&text.replace("min_fill = 0.85", "min_fill = 1.5")).unwrap_err();
    assert_eq!(e.to_string(), "perception config tracker.min_fill = 1.5: must be in [0, 1)");
    let e = PerceptionConfig::from_toml_str(&text.replace("hue = [95.0, 160.0]", "hue = [95.0, 400.0]")).unwrap_err();
    assert!(e.to_string().contains("class[2].hue[1] = 400"), "{e}");
    let e = PerceptionConfig::from_toml_str(&text.replace("name = \"pusher\"", "name = \"pushr\"")).unwrap_err();
    assert_eq!(e, ConfigError::MissingClass { name: "pusher" });
    let e = PerceptionConfig::from_toml_str(&text.replace("window = 7", "window = 99")).unwrap_err();
    assert!(e.to_string().contains("velocity.window = 99"), "{e}");
    let e = PerceptionConfig::from_toml_str("version = 1").unwrap_err();
    assert!(matches!(&e, ConfigError::File(poke_description::ConfigError::Parse { origin, .. }) if origin == "perception config"), "{e}");
    let e = PerceptionConfig::from_toml_str(&text.replace("version = 1", "version = 3")).unwrap_err();
    assert_eq!(e.to_string(), "perception config: version = 3: this build reads version 1");
    // The optional [demonstrator] table.
    assert!(cfg.demonstrator.is_some_and(|d| d.stick_radius > 0.0));
    let e = PerceptionConfig::from_toml_str(&text.replace("marker_height = 0.06 ", "marker_height = -0.1 ")).unwrap_err();
    assert_eq!(e.to_string(), "perception config demonstrator.marker_height = -0.1: must be in [0, 0.5] m");
    let e = PerceptionConfig::from_toml_str(&text.replace("hue = [35.0, 70.0]", "hue = [35.0, 700.0]")).unwrap_err();
    assert!(e.to_string().contains("demonstrator.hue[1] = 700"), "{e}");
    let e = PerceptionConfig::from_toml_str(&text.replace("name = \"occluder\"", "name = \"demonstrator\"")).unwrap_err();
    assert_eq!(e, ConfigError::DuplicateClass { name: "demonstrator".into() });
    let i = text.find("[demonstrator]").unwrap();
    assert!(PerceptionConfig::from_toml_str(&text[..i]).unwrap().demonstrator.is_none());
}

#[test]
fn velocity_filter_estimates_a_constant_velocity_from_noisy_poses() {
    let mut f = VelocityFilter::new(&VelocityConfig { window: 7, order: 1, max_gap_ms: 200 });
    let mut rng = super::scenes::SplitMix64::new(5);
    let v = [0.05, -0.02, 0.8];
    let (mut se, mut n) = ([0.0; 3], 0.0);
    for k in 0..300u64 {
        let t = k as f64 / 30.0;
        let pose = [0.1 + v[0] * t + 0.0002 * gauss(&mut rng), v[1] * t + 0.0002 * gauss(&mut rng), (v[2] * t + 0.003 * gauss(&mut rng) + 3.0) % std::f64::consts::TAU - std::f64::consts::PI];
        let out = f.update(k * 33_333_333, pose).unwrap();
        if k >= 10 {
            let e = out.unwrap();
            for i in 0..3 {
                se[i] += (e[i] - v[i]).powi(2);
            }
            n += 1.0;
        }
    }
    let rms: Vec<f64> = se.iter().map(|s| (s / n).sqrt()).collect();
    eprintln!("velocity rms error: vx {:.4} m/s, vy {:.4} m/s, w {:.4} rad/s", rms[0], rms[1], rms[2]);
    // Theory for a 7-point line fit at 30 Hz: σ_v = σ_p / sqrt(Σ(t-t̄)²) ≈ σ_p / 0.1247 s,
    // evaluated at the newest sample (≈ 2× the centre's variance).
    assert!(rms[0] < 0.004 && rms[1] < 0.004, "{rms:?}");
    assert!(rms[2] < 0.06, "heading wraps must not spike ω: {rms:?}");
}

#[test]
fn heading_wrap_does_not_spike_omega() {
    let mut f = VelocityFilter::new(&VelocityConfig { window: 5, order: 2, max_gap_ms: 200 });
    let mut last = None;
    for k in 0..20u64 {
        let th = 3.0 + 0.05 * k as f64; // crosses +π at k ≈ 3
        let wrapped = (th + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI;
        last = f.update(k * 10_000_000, [0.0, 0.0, wrapped]).unwrap();
        if let Some(v) = last {
            assert!((v[2] - 5.0).abs() < 1e-6, "k {k}: ω = {}", v[2]);
        }
    }
    assert!(last.is_some());
    // A gap restarts the filter; bad input is refused.
    assert_eq!(f.update(19 * 10_000_000 + 500_000_000, [0.0; 3]).unwrap(), None);
    assert!(matches!(f.update(1, [0.0; 3]), Err(VelocityError::TimeNotIncreasing { .. })));
    assert!(matches!(f.update(2_000_000_000, [f64::NAN, 0.0, 0.0]), Err(VelocityError::NotFinite { index: 0, .. })));
}

#[test]
fn blend_weight_is_one_on_the_plane_zero_above_and_continuous() {
    let b = PusherBlend::new(&BlendConfig { full_vision_below: 0.002, zero_vision_above: 0.02 }, 0.045).unwrap();
    assert_eq!(b.weight(0.045), 1.0);
    assert_eq!(b.weight(0.040), 1.0, "below the plane (cannot happen: tip on the table) counts as on it");
    assert_eq!(b.weight(0.047), 1.0);
    assert_eq!(b.weight(0.065), 0.0);
    assert_eq!(b.weight(0.2), 0.0);
    assert_eq!(b.weight(f64::NAN), 0.0);
    assert!((b.weight(0.045 + 0.011) - 0.5).abs() < 1e-12, "smoothstep midpoint");
    // Continuous and monotone: no jump above 1 % per 0.1 mm.
    let mut prev = 1.0;
    for k in 0..300 {
        let w = b.weight(0.045 + k as f64 * 1e-4);
        assert!(w <= prev + 1e-15 && prev - w < 0.01, "step at {k}: {prev} -> {w}");
        prev = w;
    }
    let kin_tip = [0.1, 0.0, 0.0];
    let kin_marker = [0.1, 0.0, 0.045];
    let f = b.blend(kin_tip, kin_marker, Some([0.103, -0.001]));
    assert_eq!(f.vision_weight, 1.0);
    assert!((f.position[0] - 0.103).abs() < 1e-15 && (f.position[1] + 0.001).abs() < 1e-15 && f.position[2] == 0.0);
    let f = b.blend([0.1, 0.0, 0.03], [0.1, 0.0, 0.075], Some([0.103, -0.001]));
    assert_eq!((f.vision_weight, f.position), (0.0, [0.1, 0.0, 0.03]));
    assert!(PusherBlend::new(&BlendConfig { full_vision_below: 0.02, zero_vision_above: 0.01 }, 0.0).is_err());
}

#[test]
#[allow(clippy::needless_range_loop)]
fn pose_from_points_inverts_placement_and_std_matches_monte_carlo() {
    let cfg = crate::config::PerceptionConfig::from_toml_str(super::scenes::PERCEPTION_TOML).unwrap();
    let markers = ObjectMarkers { a: [-0.02, 0.01], b: [0.03, 0.01], radius: 0.009, height: 0.03 };
    let est = ObjectPoseEstimator::new(markers, cfg.pose).unwrap();
    let pose = [0.07, -0.04, 2.9];
    let w = |p: [f64; 2]| super::scenes::to_world(pose, p);
    let got = est.pose_from_points(w(markers.a), w(markers.b));
    for i in 0..3 {
        assert!((got[i] - pose[i]).abs() < 1e-12, "{got:?}");
    }
    // Uncertainty: a synthetic calibration, centroids with σ = centroid_sigma_px.
    let mut dist = LensDistortion::identity(640, 480);
    dist.k1 = -0.05;
    let mut cal = Calibration::fit(&synthetic_samples(&dist, &[0.02, 0.06]), &CalibrationOptions::new(640, 480)).unwrap().calibration;
    cal.residuals.rms_m = 0.0;
    let pa = cal.world_to_image([w(markers.a)[0], w(markers.a)[1], 0.03]).unwrap();
    let pb = cal.world_to_image([w(markers.b)[0], w(markers.b)[1], 0.03]).unwrap();
    let obs_at = |pa: [f64; 2], pb: [f64; 2]| {
        let m = |c| MarkerObservation { status: MarkerStatus::Ok, centroid: c, area: 100, expected_area: 100.0, fill: 1.0, confidence: 1.0, candidates: 1 };
        Observation { object_a: m(pa), object_b: m(pb), pusher: MarkerObservation::NOT_FOUND, demonstrator: MarkerObservation::NOT_FOUND, overflow: false }
    };
    let predicted = est.estimate(&obs_at(pa, pb), &cal).unwrap();
    assert!((predicted.pose[0] - pose[0]).abs() < 1e-7 && (predicted.pose[2] - pose[2]).abs() < 1e-6);
    let mut rng = super::scenes::SplitMix64::new(11);
    let s = cfg.pose.centroid_sigma_px;
    let mut var = [0.0; 3];
    let n = 4000;
    for _ in 0..n {
        let mut j = |p: [f64; 2]| [p[0] + s * gauss(&mut rng), p[1] + s * gauss(&mut rng)];
        let (a, b) = (j(pa), j(pb));
        let e = est.estimate(&obs_at(a, b), &cal).unwrap();
        for i in 0..3 {
            var[i] += (e.pose[i] - predicted.pose[i]).powi(2) / n as f64;
        }
    }
    for i in 0..3 {
        let mc = var[i].sqrt();
        assert!((mc / predicted.std[i] - 1.0).abs() < 0.08, "component {i}: Monte Carlo {mc:.3e} vs predicted {:.3e}", predicted.std[i]);
    }
    // A marker distance that does not fit the object is refused.
    let far = cal.world_to_image([w(markers.b)[0] + 0.01, w(markers.b)[1], 0.03]).unwrap();
    assert!(matches!(est.estimate(&obs_at(pa, far), &cal), Err(PoseError::Distance { .. })));
    assert!(ObjectPoseEstimator::new(ObjectMarkers { radius: -1.0, ..markers }, cfg.pose).is_err());
}

#[test]
fn a_small_calibration_region_does_not_send_the_distortion_centre_out_of_the_image() {
    // Regression: the samples of a Hoap-3 `poke calibrate` (its near stick's
    // 11 x 16 cm box, marker heights 4.5 and 6.0 cm, the arm's deliberate
    // kinematic error). Without a prior the fit put the distortion centre
    // about 1300 px from the image centre: 0.4 px residuals, but mapped back
    // to their planes the points were 0.3 m off, or could not be mapped.
    let samples: Vec<CalibrationSample> = include_str!("data/hoap3_calibration_samples.csv")
        .lines()
        .skip(1)
        .map(|l| {
            let v: Vec<f64> = l.split(',').map(|x| x.parse().unwrap()).collect();
            CalibrationSample { image: [v[0], v[1]], world: [v[2], v[3], v[4]] }
        })
        .collect();
    assert_eq!(samples.len(), 128);
    let mut opts = CalibrationOptions::new(640, 480);
    let with_prior = Calibration::fit(&samples, &opts).unwrap().calibration;
    opts.centre_sigma_px = 1e12;
    let without = Calibration::fit(&samples, &opts).unwrap().calibration;
    let off = |c: &Calibration| (c.distortion.centre[0] - 319.5).hypot(c.distortion.centre[1] - 239.5);
    eprintln!(
        "without prior: centre {:.0} px off, {:.3} px / {:.1} mm RMS; with: {:.0} px off, {:.3} px / {:.3} mm RMS",
        off(&without),
        without.residuals.rms_px,
        without.residuals.rms_m * 1e3,
        off(&with_prior),
        with_prior.residuals.rms_px,
        with_prior.residuals.rms_m * 1e3
    );
    assert!(without.residuals.rms_m > 0.05, "the data no longer show the degenerate fit");
    assert!(with_prior.residuals.rms_m < 1e-3, "{} m RMS", with_prior.residuals.rms_m);
    let c = with_prior.distortion.centre;
    assert!((0.0..640.0).contains(&c[0]) && (0.0..480.0).contains(&c[1]), "centre {c:?} outside the image");
    opts.centre_sigma_px = 0.0;
    assert!(matches!(Calibration::fit(&samples, &opts), Err(CalibrationError::CentreSigma { .. })));
}
