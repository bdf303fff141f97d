//! Tests of the simulated camera (also compiled into perception's tests,
//! which include this module to render images: keep them fast).

use super::*;

const CONFIG: &str = include_str!("../../../config/camera.toml");

fn model() -> CameraModel {
    CameraModel::from_toml_str(CONFIG).expect("config/camera.toml is valid")
}

#[test]
fn camera_config_sees_the_whole_working_region() {
    let m = model();
    assert_eq!((m.width, m.height), (640, 480));
    for &x in &[-0.2, 0.05, 0.3] {
        for &y in &[-0.25, 0.0, 0.25] {
            for &z in &[0.0, 0.06] {
                let px = m.project([x, y, z]);
                assert!(px.is_some(), "({x}, {y}, {z}) is not in view");
                let px = px.unwrap();
                // At least 5 px from the border.
                assert!(px[0] > 5.0 && px[0] < 634.0 && px[1] > 5.0 && px[1] < 474.0, "{px:?}");
            }
        }
    }
    // The camera looks down: a point above the camera is not in view.
    assert!(m.project([0.0, 0.0, 1.0]).is_none());
}

#[test]
fn pixel_ray_inverts_project_through_the_distortion() {
    let m = model();
    for &p in &[[-0.15, 0.2, 0.0], [0.25, -0.2, 0.03], [0.0, 0.0, 0.05]] {
        let px = m.project(p).unwrap();
        let ray = m.pixel_ray(px).unwrap();
        let hit = ray.intersect_plane_z(p[2]).unwrap();
        let err = ((hit.x - p[0]).powi(2) + (hit.y - p[1]).powi(2)).sqrt();
        assert!(err < 1e-9, "round trip error {err} m at {p:?}");
    }
    // Distortion is significant in the corners (so calibration must model it).
    let d = m.distortion;
    let (xd, yd) = d.distort(0.7, 0.5);
    let shift_px = ((xd - 0.7) * m.fx).hypot((yd - 0.5) * m.fy);
    assert!(shift_px > 10.0, "corner distortion only {shift_px} px");
}

#[test]
fn bad_camera_config_names_field_and_value() {
    let bad = CONFIG.replace("fx = 415.0", "fx = -3.0");
    let e = CameraModel::from_toml_str(&bad).unwrap_err();
    assert!(matches!(e, CameraConfigError::Value { field: "intrinsics.fx", .. }), "{e:?}");
    assert!(e.to_string().contains("intrinsics.fx = -3"), "{e}");
    let bad = CONFIG.replace("blur = \"gauss3\"", "blur = \"soft\"");
    assert!(matches!(CameraModel::from_toml_str(&bad), Err(CameraConfigError::Blur { .. })));
    let bad = CONFIG.replace("version = 1", "version = 9");
    assert!(matches!(CameraModel::from_toml_str(&bad), Err(CameraConfigError::File(poke_description::ConfigError::Version { found: 9, .. }))));
}

#[test]
fn render_refuses_a_short_buffer_and_a_bad_scene() {
    let mut r = Renderer::new(model());
    let scene = SceneView::default();
    let mut small = vec![0u8; 100];
    let e = r.render(&scene, &mut small).unwrap_err();
    assert_eq!(e, RenderError::OutputBuffer { len: 100, required: 640 * 480 * 3 });
    let mut out = vec![0u8; r.frame_len()];
    let mut bad = SceneView::default();
    let _ = bad.occluders.push(Capsule { a: [0.0; 3], b: [0.1, 0.0, 0.1], radius: -1.0, rgb: OCCLUDER_GREY });
    match r.render(&bad, &mut out) {
        Err(RenderError::Scene(e)) => assert_eq!(e.field, "occluders.radius"),
        other => panic!("{other:?}"),
    }
}

#[test]
fn rendered_disc_lands_where_the_model_projects_it() {
    let m = model();
    let mut r = Renderer::new(m.clone());
    let mut scene = SceneView::default();
    let centre = [0.1, 0.05, 0.02];
    let _ = scene.pusher_markers.push(DiscMarker { centre, radius: 0.01, rgb: [40, 200, 60] });
    let mut out = vec![0u8; r.frame_len()];
    let info = r.render(&scene, &mut out).unwrap();
    assert_eq!((info.width, info.height, info.stride), (640, 480, 1920));
    assert!(info.traced_pixels < 640 * 480 / 10, "only the marker's region is traced");
    // Centroid of clearly green pixels.
    let (mut n, mut su, mut sv) = (0.0, 0.0, 0.0);
    for v in 0..480 {
        for u in 0..640 {
            let p = &out[(v * 640 + u) * 3..][..3];
            if p[1] as i32 - p[0] as i32 > 60 && p[1] as i32 - p[2] as i32 > 60 {
                n += 1.0;
                su += u as f64;
                sv += v as f64;
            }
        }
    }
    let want = m.project(centre).unwrap();
    let (cu, cv) = (su / n, sv / n);
    assert!(n > 100.0, "disc has {n} px");
    assert!((cu - want[0]).hypot(cv - want[1]) < 0.5, "centroid ({cu}, {cv}) vs projection {want:?}");
}

#[test]
fn same_seed_renders_the_same_frames() {
    let mut a = Renderer::new(model());
    let mut b = Renderer::new(model());
    let scene = SceneView::default();
    let mut fa = vec![0u8; a.frame_len()];
    let mut fb = vec![0u8; b.frame_len()];
    a.render(&scene, &mut fa).unwrap();
    b.render(&scene, &mut fb).unwrap();
    assert!(fa == fb);
    // The noise changes from frame to frame.
    a.render(&scene, &mut fa).unwrap();
    assert!(fa != fb);
}

#[test]
fn occluder_hides_the_marker_behind_it() {
    let m = model();
    let mut scene = SceneView::default();
    let disc = DiscMarker { centre: [0.1, 0.0, 0.03], radius: 0.01, rgb: [200, 40, 40] };
    let _ = scene.pusher_markers.push(disc);
    assert_eq!(m.visible_fraction(&scene, &disc), 1.0);
    // A thick bar between the camera and the disc.
    let mid = (m.centre + nalgebra::Vector3::from(disc.centre)) / 2.0;
    let _ = scene.occluders.push(Capsule {
        a: [mid.x, mid.y - 0.05, mid.z],
        b: [mid.x, mid.y + 0.05, mid.z],
        radius: 0.02,
        rgb: OCCLUDER_GREY,
    });
    assert_eq!(m.visible_fraction(&scene, &disc), 0.0);
}

#[test]
fn sensor_noise_has_sigma_and_changes_from_frame_to_frame() {
    // A static scene rendered twice: the difference of the two frames is the
    // difference of two independent noise draws (each quantized to 8 bits),
    // of standard deviation sqrt(2 (sigma² + 1/12)).
    let m = model();
    let sigma = m.noise_sigma;
    assert!(sigma > 1.0, "the config has noise");
    let mut r = Renderer::new(m);
    let scene = SceneView::default();
    let mut a = vec![0u8; r.frame_len()];
    let mut b = vec![0u8; r.frame_len()];
    r.render(&scene, &mut a).unwrap();
    r.render(&scene, &mut b).unwrap();
    assert!(a != b, "successive frames are identical");
    let d: Vec<f64> = a
        .iter()
        .zip(&b)
        .filter(|(x, y)| (10..246).contains(*x) && (10..246).contains(*y))
        .map(|(x, y)| *x as f64 - *y as f64)
        .collect();
    assert!(d.len() > a.len() * 9 / 10, "the frame is not saturated");
    let n = d.len() as f64;
    let mean = d.iter().sum::<f64>() / n;
    let var = d.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n;
    let want = (2.0 * (sigma * sigma + 1.0 / 12.0)).sqrt();
    assert!(mean.abs() < 0.02, "mean frame difference {mean}");
    assert!((var.sqrt() - want).abs() < 0.02 * want, "frame difference std {} vs {want}", var.sqrt());
    // Gaussian shape: kurtosis 3; and no correlation between neighbouring
    // channels, pixels or rows within a frame.
    let kurtosis = d.iter().map(|x| (x - mean).powi(4)).sum::<f64>() / n / (var * var);
    assert!((kurtosis - 3.0).abs() < 0.1, "kurtosis {kurtosis}");
    for lag in [1, 3, 640 * 3] {
        let c = d.iter().zip(&d[lag..]).map(|(x, y)| (x - mean) * (y - mean)).sum::<f64>() / (n - lag as f64) / var;
        assert!(c.abs() < 0.01, "correlation {c} at lag {lag}");
    }
}
