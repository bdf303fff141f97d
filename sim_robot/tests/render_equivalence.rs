//! The renderer's tile culling against the brute-force reference (every
//! pixel of the frame traced against every element), without sensor noise,
//! on arm scenes built as the simulator builds them; the renderer that
//! splits each frame over threads against the one that renders on the
//! calling thread; and `render` does not allocate.

mod common;

use sim_robot::camera::{Capsule, Renderer, SceneView, OCCLUDER_GREY};
use poke_testkit::{allocations, CountingAllocator};

#[global_allocator]
static ALLOCATOR: CountingAllocator = CountingAllocator;

/// (pixels that differ, largest difference in grey levels) between two RGB8 frames.
fn difference(a: &[u8], b: &[u8]) -> (usize, u8) {
    let (mut n, mut max) = (0, 0u8);
    for (pa, pb) in a.chunks_exact(3).zip(b.chunks_exact(3)) {
        let d = pa.iter().zip(pb).map(|(x, y)| x.abs_diff(*y)).max().unwrap_or(0);
        if d > 0 {
            n += 1;
            max = max.max(d);
        }
    }
    (n, max)
}

/// Threads of the renderer that splits its frames (more than this machine
/// may have: the split must not depend on how the threads are scheduled).
const THREADS: usize = 3;

/// Renders `scenes` (in sequence, so the background cache and restoring are
/// exercised) with `render`, on one thread and on [`THREADS`], and with
/// `render_reference`; returns the worst (differing pixels, grey levels) of
/// either against the reference and the fewest pixels the scene changes.
fn compare(scenes: &[SceneView]) -> ((usize, u8), usize) {
    let mut model = common::camera_model();
    model.noise_sigma = 0.0;
    let mut fast = Renderer::new(model.clone());
    let mut split = Renderer::with_threads(model.clone(), THREADS);
    let mut reference = Renderer::new(model);
    let mut a = vec![0u8; fast.frame_len()];
    let mut b = vec![0u8; fast.frame_len()];
    let mut c = vec![0u8; fast.frame_len()];
    let mut empty = vec![0u8; fast.frame_len()];
    reference.render_reference(&SceneView::default(), &mut empty).expect("renders");
    let mut worst = (0, 0);
    let mut least_shown = usize::MAX;
    for s in scenes {
        fast.render(s, &mut a).expect("renders");
        split.render(s, &mut c).expect("renders");
        reference.render_reference(s, &mut b).expect("renders");
        for d in [difference(&a, &b), difference(&c, &b)] {
            worst = (worst.0.max(d.0), worst.1.max(d.1));
        }
        least_shown = least_shown.min(difference(&b, &empty).0);
    }
    (worst, least_shown)
}

/// The arm scenes of `robot` (every 20th frame of its tour), culled and
/// brute-force, must be identical; each must change at least `min_shown` pixels.
fn check_robot(robot: &str, min_frames: usize, min_shown: usize) {
    let model = common::camera_model();
    let scenes: Vec<SceneView> =
        common::arm_scenes(&format!("{robot}.toml"), &model, 8).into_iter().step_by(20).collect();
    assert!(scenes.len() >= min_frames, "{} scenes", scenes.len());
    let ((n, max), shown) = compare(&scenes);
    println!("{{\"robot\":\"{robot}\",\"frames\":{},\"max_differing_pixels\":{n},\"max_grey_levels\":{max},\"min_pixels_showing_the_scene\":{shown}}}", scenes.len());
    // The scenes show the arm and the object (the comparison means something).
    assert!(shown >= min_shown, "a scene changes only {shown} pixels");
    assert_eq!((n, max), (0, 0), "culled frames differ from the reference");
}

#[test]
fn pa10_frames_equal_the_brute_force_reference() {
    check_robot("pa10", 15, 5000);
}

#[test]
fn hoap3_frames_equal_the_brute_force_reference() {
    check_robot("hoap3", 5, 1000);
}

#[test]
fn odd_occluders_equal_the_brute_force_reference() {
    // Unclipped capsules: one through the camera centre, one behind it,
    // one grazing the image border, one lying along a viewing ray.
    let model = common::camera_model();
    let c = [model.centre.x, model.centre.y, model.centre.z];
    let mut scene = common::arm_scenes("pa10.toml", &model, 1).pop().expect("a scene");
    scene.occluders.clear();
    let caps = [
        ([c[0] - 0.1, c[1], c[2]], [c[0] + 0.1, c[1] + 0.05, c[2] - 0.02], 0.01),
        ([c[0] - 0.3, c[1] - 0.2, c[2] + 0.1], [c[0] - 0.2, c[1] + 0.2, c[2] + 0.1], 0.02),
        ([0.3, -0.45, 0.0], [0.35, 0.45, 0.02], 0.015),
        ([c[0] + 0.2 * 0.32, c[1], c[2] - 0.2 * 0.4], [c[0] + 0.8 * 0.32, c[1], c[2] - 0.8 * 0.4], 0.01),
    ];
    for (a, b, radius) in caps {
        scene.occluders.push(Capsule { a, b, radius, rgb: OCCLUDER_GREY }).expect("capacity");
    }
    let mut moved = scene.clone();
    for o in moved.occluders.iter_mut() {
        o.a[1] += 0.03;
        o.b[1] += 0.03;
    }
    let ((n, max), _) = compare(&[scene, moved]);
    assert_eq!((n, max), (0, 0), "culled frames differ from the reference");
}

#[test]
fn render_does_not_allocate() {
    let model = common::camera_model();
    let scenes = common::arm_scenes("pa10.toml", &model, 2);
    for threads in [1, THREADS] {
        let mut r = Renderer::with_threads(model.clone(), threads);
        let mut out = vec![0u8; r.frame_len()];
        r.render(&scenes[0], &mut out).expect("renders");
        let before = allocations();
        for s in &scenes {
            r.render(s, &mut out).expect("renders");
        }
        assert_eq!(allocations() - before, 0, "render allocated on {threads} threads");
    }
}

/// The 64-bit FNV-1a hash `h` of some bytes, continued over `bytes`.
fn fnv1a(h: u64, bytes: &[u8]) -> u64 {
    bytes.iter().fold(h, |h, &b| (h ^ b as u64).wrapping_mul(0x0100_0000_01b3))
}

/// `scene` with its object turned by `turn` and moved by `shift` (x, y, m)
/// about the centroid of its vertices, markers with it.
fn moved_object(scene: &SceneView, shift: [f64; 2], turn: f64) -> SceneView {
    let mut s = scene.clone();
    let Some(o) = s.object.as_mut() else { return s };
    let n = o.vertices.len() as f64;
    let c = o.vertices.iter().fold([0.0, 0.0], |c, v| [c[0] + v[0] / n, c[1] + v[1] / n]);
    let (sin, cos) = turn.sin_cos();
    let place = |p: [f64; 2]| {
        let d = [p[0] - c[0], p[1] - c[1]];
        [c[0] + shift[0] + cos * d[0] - sin * d[1], c[1] + shift[1] + sin * d[0] + cos * d[1]]
    };
    for v in o.vertices.iter_mut() {
        *v = place(*v);
    }
    for m in s.object_markers.iter_mut() {
        let p = place([m.centre[0], m.centre[1]]);
        m.centre[0] = p[0];
        m.centre[1] = p[1];
    }
    s
}

/// A varied sequence of scenes: the PA-10's and Hoap-3's arm tours (every
/// 5th frame), some frames with the object moved and turned, a concave
/// hexagon instead of the square, the demonstrator's stick and marker, a
/// second pusher marker, the markers without their object, table marks (a
/// different table: the background is rendered again) and odd capsules.
fn varied_scenes(model: &sim_robot::camera::CameraModel) -> Vec<SceneView> {
    use sim_robot::camera::{DiscMarker, TableMarks};
    let mut scenes: Vec<SceneView> = common::arm_scenes("pa10.toml", model, 8).into_iter().step_by(5).collect();
    scenes.extend(common::arm_scenes("hoap3.toml", model, 4).into_iter().step_by(5));
    let marks = TableMarks {
        n: 3,
        xy: [[-0.2, -0.2], [0.25, 0.1], [0.0, 0.3], [0.0; 2], [0.0; 2], [0.0; 2], [0.0; 2], [0.0; 2]],
        radius: 0.012,
        rgb: [30, 30, 30],
    };
    let c = [model.centre.x, model.centre.y, model.centre.z];
    let n = scenes.len();
    for (k, s) in scenes.iter_mut().enumerate() {
        let f = k as f64 / n as f64;
        if k % 3 == 1 {
            *s = moved_object(s, [0.25 * f - 0.12, 0.1 * (6.0 * f).sin()], 7.0 * f);
        }
        if k % 5 == 2 {
            if let Some(o) = s.object.as_mut() {
                let centre = o.vertices[0];
                o.vertices.clear();
                for i in 0..6 {
                    let (a, r) = (i as f64 * std::f64::consts::TAU / 6.0, if i % 2 == 0 { 0.06 } else { 0.03 });
                    o.vertices.push([centre[0] + r * a.cos(), centre[1] + r * a.sin()]).expect("capacity");
                }
            }
        }
        if k % 4 == 3 {
            let (x, y) = (0.15 - 0.3 * f, -0.1 + 0.2 * f);
            s.demonstrator_marker = Some(DiscMarker { centre: [x, y, 0.12], radius: 0.01, rgb: [220, 200, 40] });
            let _ = s.occluders.push(Capsule { a: [x, y, 0.01], b: [x, y, 0.115], radius: 0.005, rgb: OCCLUDER_GREY });
        }
        if k % 6 == 4 {
            let p = s.pusher_markers[0].centre;
            let _ = s.pusher_markers.push(DiscMarker { centre: [p[0] + 0.04, p[1] - 0.03, p[2]], radius: 0.008, rgb: [200, 40, 200] });
        }
        if k % 9 == 5 {
            s.object = None;
        }
        if (n / 3..n / 2).contains(&k) {
            s.table.marks = marks;
        }
        if k % 11 == 7 {
            let a = [c[0] + 0.2 * 0.32, c[1] + 0.1 * f, c[2] - 0.2 * 0.4];
            let _ = s.occluders.push(Capsule { a, b: [0.1, -0.3 + 0.5 * f, 0.05], radius: 0.01, rgb: OCCLUDER_GREY });
        }
    }
    scenes
}

/// The hash of every frame (combined) of [`varied_scenes`] as rendered, with
/// sensor noise, by `Renderer::render` at commit a064ecf (before the
/// renderer's per-ray work was reduced): any later change to the renderer
/// must keep every byte.
const RECORDED_FRAMES_HASH: u64 = 0x335f_1692_9557_5e7a;

#[test]
fn frames_are_byte_identical_to_the_recorded_renderer_and_the_reference() {
    let model = common::camera_model();
    assert!(model.noise_sigma > 0.0, "the comparison includes the sensor noise");
    let scenes = varied_scenes(&model);
    let mut fast = Renderer::new(model.clone());
    let mut split = Renderer::with_threads(model.clone(), THREADS);
    let mut reference = Renderer::new(model);
    let mut a = vec![0u8; fast.frame_len()];
    let mut b = vec![0u8; fast.frame_len()];
    let mut c = vec![0u8; fast.frame_len()];
    let mut hash = 0xcbf2_9ce4_8422_2325; // FNV-1a's offset basis
    for (k, s) in scenes.iter().enumerate() {
        fast.render(s, &mut a).expect("renders");
        split.render(s, &mut c).expect("renders");
        reference.render_reference(s, &mut b).expect("renders");
        assert!(a == b, "frame {k}: render and render_reference differ by {:?}", difference(&a, &b));
        assert!(c == a, "frame {k}: render on {THREADS} threads and on one differ by {:?}", difference(&c, &a));
        hash = fnv1a(hash, &a);
    }
    println!("{{\"frames\":{},\"frames_hash\":\"{hash:#018x}\"}}", scenes.len());
    assert_eq!(hash, RECORDED_FRAMES_HASH, "the frames differ from those recorded");
}
