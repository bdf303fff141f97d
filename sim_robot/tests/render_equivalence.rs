//! The renderer's tile culling against the brute-force reference (every
//! pixel of the frame traced against every element), without sensor noise,
//! on arm scenes built as the simulator builds them; and `render` does not
//! allocate.

mod common;

use sim_robot::camera::{Capsule, Renderer, SceneView, OCCLUDER_GREY};
use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

struct Counting;

thread_local! {
    static ALLOCATIONS: Cell<u64> = const { Cell::new(0) };
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        let _ = ALLOCATIONS.try_with(|c| c.set(c.get() + 1));
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static ALLOCATOR: Counting = Counting;

fn allocations() -> u64 {
    ALLOCATIONS.with(|c| c.get())
}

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

/// Renders `scenes` (in sequence, so the background cache and restoring are
/// exercised) with `render` and with `render_reference`; returns the worst
/// (differing pixels, grey levels) and the fewest pixels the scene changes.
fn compare(scenes: &[SceneView]) -> ((usize, u8), usize) {
    let mut model = common::camera_model();
    model.noise_sigma = 0.0;
    let mut fast = Renderer::new(model.clone());
    let mut reference = Renderer::new(model);
    let mut a = vec![0u8; fast.frame_len()];
    let mut b = vec![0u8; fast.frame_len()];
    let mut empty = vec![0u8; fast.frame_len()];
    reference.render_reference(&SceneView::default(), &mut empty).expect("renders");
    let mut worst = (0, 0);
    let mut least_shown = usize::MAX;
    for s in scenes {
        fast.render(s, &mut a).expect("renders");
        reference.render_reference(s, &mut b).expect("renders");
        let d = difference(&a, &b);
        worst = (worst.0.max(d.0), worst.1.max(d.1));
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
    let mut r = Renderer::new(model);
    let mut out = vec![0u8; r.frame_len()];
    r.render(&scenes[0], &mut out).expect("renders");
    let before = allocations();
    for s in &scenes {
        r.render(s, &mut out).expect("renders");
    }
    assert_eq!(allocations() - before, 0, "render allocated");
}
