//! Table physics checks (library only, no IPC): pushes of the 9 cm square of
//! `objects/square.toml` by an upright 5 mm cylinder pusher.
//!
//! Run with `cargo test -p sim_robot --test physics -- --nocapture` to see
//! the measured numbers.

use poke_description::object::ObjectDescription;
use sim_robot::world::{PusherGeometry, SimConfig, TableParams, TableWorld};
use std::time::Instant;

const PUSHER: PusherGeometry = PusherGeometry { radius: 0.005, length: 0.06 };
/// Tip height of the pusher above the table, m (the cylinder side touches the object).
const TIP_Z: f64 = 0.005;
const UP: [f64; 3] = [0.0, 0.0, 1.0];

fn repo(path: &str) -> String {
    format!("{}/../{path}", env!("CARGO_MANIFEST_DIR"))
}

fn params() -> TableParams {
    SimConfig::load(repo("config/sim.toml")).unwrap_or_else(|e| panic!("{e}")).table
}

fn object(name: &str) -> ObjectDescription {
    ObjectDescription::load(repo(&format!("objects/{name}.toml"))).unwrap_or_else(|e| panic!("{e}"))
}

fn wrap(a: f64) -> f64 {
    let mut a = a % core::f64::consts::TAU;
    if a > core::f64::consts::PI {
        a -= core::f64::consts::TAU;
    } else if a < -core::f64::consts::PI {
        a += core::f64::consts::TAU;
    }
    a
}

/// Result of one straight push.
#[derive(Debug)]
struct Push {
    start: [f64; 3],
    end: [f64; 3],
    /// Largest |ω| while pushing (rad/s) with its sign.
    omega_peak: f64,
    /// Mean ω over the first 100 ms of contact.
    omega_early: f64,
    /// Mean pusher force along the push direction over the steady part, N.
    force: f64,
    /// Time from the pusher stopping until the object stays at rest, s.
    settle_s: f64,
    /// Steps with contact.
    contact_steps: usize,
    /// Microseconds per step.
    us_per_step: f64,
}

/// Pushes the object from `from` in direction `dir` (unit, xy) at `speed`
/// for `travel` metres, then holds the pusher still for 400 ms.
fn push(world: &mut TableWorld, from: [f64; 2], dir: [f64; 2], speed: f64, travel: f64) -> Push {
    let mut poses = vec![TableWorld::parked_pusher(0); world.n_pushers()];
    poses[0] = ([from[0], from[1], TIP_Z], UP);
    world.set_pushers(&poses).unwrap();
    // Let the pusher settle in place and the object rest.
    for _ in 0..50 {
        world.step();
    }
    let start = world.object_pose();
    let dt = world.params().dt;
    let n_move = (travel / (speed * dt)).round() as usize;
    let mut omega_peak: f64 = 0.0;
    let mut early = Vec::new();
    let mut forces = Vec::new();
    let mut contact_steps = 0;
    let t0 = Instant::now();
    for k in 1..=n_move {
        let s = speed * dt * k as f64;
        poses[0].0 = [from[0] + dir[0] * s, from[1] + dir[1] * s, TIP_Z];
        world.set_pushers(&poses).unwrap();
        world.step();
        let w = world.object_velocity()[2];
        if w.abs() > omega_peak.abs() {
            omega_peak = w;
        }
        if world.in_contact() {
            contact_steps += 1;
            if contact_steps <= 100 {
                early.push(w);
            }
            if k > n_move / 2 {
                let f = world.pusher_force(0);
                forces.push(f[0] * dir[0] + f[1] * dir[1]);
            }
        }
    }
    // Pusher stops; the object must come to rest.
    let mut last_moving = 0usize;
    for k in 1..=400 {
        world.step();
        let v = world.object_velocity();
        if v[0].hypot(v[1]) > 1e-3 || v[2].abs() > 0.02 {
            last_moving = k;
        }
    }
    let us_per_step = t0.elapsed().as_secs_f64() * 1e6 / (n_move + 400) as f64;
    let mean = |v: &[f64]| if v.is_empty() { 0.0 } else { v.iter().sum::<f64>() / v.len() as f64 };
    Push {
        start,
        end: world.object_pose(),
        omega_peak,
        omega_early: mean(&early),
        force: mean(&forces),
        settle_s: last_moving as f64 * dt,
        contact_steps,
        us_per_step,
    }
}

/// Quasi-static prediction (ellipsoidal limit surface, sticking contact) of
/// the initial ω for a push at speed `v` along +x on the face x = -s at
/// offset `d`: ω = -d v / (c² + s² + d²), with c = (1/A)∫|r| dA.
fn quasi_static_omega(s: f64, d: f64, v: f64, c: f64) -> f64 {
    -d * v / (c * c + s * s + d * d)
}

/// c = (1/A)∫|r| dA for a square of half-side s (numerical midpoint rule).
fn square_c(s: f64) -> f64 {
    let n = 400;
    let h = 2.0 * s / n as f64;
    let mut sum = 0.0;
    for i in 0..n {
        for j in 0..n {
            let x = -s + (i as f64 + 0.5) * h;
            let y = -s + (j as f64 + 0.5) * h;
            sum += x.hypot(y);
        }
    }
    sum / (n * n) as f64
}

#[test]
fn push_through_centre_translates_without_turning() {
    let d = object("square");
    let mut w = TableWorld::new(&params(), &d, &[PUSHER], [0.0, 0.0, 0.0]).unwrap();
    // Start 1 cm before contact (face at x = -0.045, pusher radius 5 mm), push 4 cm.
    let r = push(&mut w, [-0.06, 0.0], [1.0, 0.0], 0.05, 0.04);
    let dx = r.end[0] - r.start[0];
    let dy = r.end[1] - r.start[1];
    let dh = wrap(r.end[2] - r.start[2]);
    println!(
        "centre push: dx = {:.2} mm, lateral drift dy = {:.4} mm, |dheading| = {:.4} deg, contact {} ms, settle {:.0} ms, {:.1} us/step",
        dx * 1e3, dy * 1e3, dh.abs().to_degrees(), r.contact_steps, r.settle_s * 1e3, r.us_per_step
    );
    // The pusher travels 3 cm after contact (minus the contact penetration).
    assert!((dx - 0.03).abs() < 0.0015, "dx = {dx}");
    assert!(dy.abs() < 2e-4, "lateral drift {dy}");
    assert!(dh.abs() < 0.2f64.to_radians(), "dheading {dh}");
}

#[test]
fn steady_push_force_equals_support_friction() {
    // Quasi-static translation: pushing force = mu_support m g (independent
    // of rapier's combine rule defaults: a pass-through of the object's own mu).
    let d = object("square");
    let mut w = TableWorld::new(&params(), &d, &[PUSHER], [0.0, 0.0, 0.0]).unwrap();
    let r = push(&mut w, [-0.06, 0.0], [1.0, 0.0], 0.03, 0.05);
    let expect = d.mu_support() * d.mass() * params().gravity;
    println!("steady push force {:.4} N, mu_support m g = {:.4} N", r.force, expect);
    assert!((r.force - expect).abs() < 0.05 * expect, "force {} vs {}", r.force, expect);
}

#[test]
fn off_centre_push_turns_away_from_the_contact_side() {
    let d = object("square");
    let c = square_c(0.045);
    for offset in [0.02, -0.02, 0.01] {
        let mut w = TableWorld::new(&params(), &d, &[PUSHER], [0.0, 0.0, 0.0]).unwrap();
        let r = push(&mut w, [-0.06, offset], [1.0, 0.0], 0.05, 0.03);
        let dh = wrap(r.end[2] - r.start[2]);
        let predicted = quasi_static_omega(0.045, offset, 0.05, c);
        println!(
            "offset {:+.0} mm: dheading = {:+.2} deg, early omega = {:+.3} rad/s (quasi-static ellipsoid {:+.3}), peak {:+.3}, settle {:.0} ms",
            offset * 1e3, dh.to_degrees(), r.omega_early, predicted, r.omega_peak, r.settle_s * 1e3
        );
        // Contact above the centre line (y > 0) pushed along +x: the
        // contact side moves ahead, the object turns clockwise (dheading < 0).
        assert_eq!(dh.signum(), -offset.signum(), "offset {offset}: dheading {dh}");
        assert!(dh.abs() > 2f64.to_radians(), "offset {offset}: turned only {} deg", dh.to_degrees());
        assert!(r.omega_early.signum() == -offset.signum());
        // Within 35 % of the ellipsoidal quasi-static model (itself ~10-20 %
        // off the exact limit surface).
        assert!(
            (r.omega_early - predicted).abs() < 0.35 * predicted.abs(),
            "omega {} vs quasi-static {}",
            r.omega_early,
            predicted
        );
    }
}

#[test]
fn push_directed_away_does_not_move_the_object() {
    let d = object("square");
    // Start touching the left face (0.2 mm gap) and move away: straight back,
    // and at 120 deg from the inward normal (still away).
    for dir in [[-1.0, 0.0], [-0.5, 0.866_025_4]] {
        let mut w = TableWorld::new(&params(), &d, &[PUSHER], [0.0, 0.0, 0.0]).unwrap();
        let r = push(&mut w, [-0.0502, 0.01], dir, 0.05, 0.03);
        let moved = (r.end[0] - r.start[0]).hypot(r.end[1] - r.start[1]);
        let dh = wrap(r.end[2] - r.start[2]);
        println!("away push {dir:?}: moved {:.4} mm, dheading {:.5} deg", moved * 1e3, dh.to_degrees());
        assert!(moved < 1e-5, "moved {moved}");
        assert!(dh.abs() < 1e-4);
    }
}

#[test]
fn motion_settles_within_200_ms_after_the_pusher_stops() {
    let d = object("square");
    let p = params();
    for (offset, speed) in [(0.0, 0.05), (0.02, 0.05), (0.02, 0.1), (0.03, 0.1)] {
        let mut w = TableWorld::new(&p, &d, &[PUSHER], [0.0, 0.0, 0.0]).unwrap();
        let r = push(&mut w, [-0.06, offset], [1.0, 0.0], speed, 0.03);
        println!("offset {:+.0} mm speed {speed} m/s: settle {:.0} ms", offset * 1e3, r.settle_s * 1e3);
        assert!(r.settle_s < 0.2, "settle {} s", r.settle_s);
    }
}

#[test]
fn a_parked_second_pusher_does_not_disturb() {
    let d = object("square");
    let mut one = TableWorld::new(&params(), &d, &[PUSHER], [0.0, 0.0, 0.0]).unwrap();
    let mut two = TableWorld::new(&params(), &d, &[PUSHER, PusherGeometry { radius: 0.004, length: 0.1 }], [0.0, 0.0, 0.0]).unwrap();
    let a = push(&mut one, [-0.06, 0.015], [1.0, 0.0], 0.05, 0.03);
    let b = push(&mut two, [-0.06, 0.015], [1.0, 0.0], 0.05, 0.03);
    println!("one pusher end {:?}, two pushers end {:?}", a.end, b.end);
    for i in 0..3 {
        assert!((a.end[i] - b.end[i]).abs() < 1e-6, "{:?} vs {:?}", a.end, b.end);
    }
    assert!(!two.pusher_in_contact(1));
}

#[test]
fn heading_and_frames_follow_a_rotated_object() {
    // Square rotated by 30 deg: a push along its local +x normal through the
    // centre translates it along the rotated direction without turning.
    let d = object("square");
    let h: f64 = 30f64.to_radians();
    let mut w = TableWorld::new(&params(), &d, &[PUSHER], [0.05, 0.02, h]).unwrap();
    let dir = [h.cos(), h.sin()];
    let from = [0.05 - 0.06 * dir[0], 0.02 - 0.06 * dir[1]];
    let r = push(&mut w, from, dir, 0.05, 0.04);
    let along = (r.end[0] - r.start[0]) * dir[0] + (r.end[1] - r.start[1]) * dir[1];
    let across = -(r.end[0] - r.start[0]) * dir[1] + (r.end[1] - r.start[1]) * dir[0];
    let dh = wrap(r.end[2] - r.start[2]);
    println!("rotated push: along {:.2} mm, across {:.4} mm, dheading {:.4} deg", along * 1e3, across * 1e3, dh.to_degrees());
    assert!((r.start[2] - h).abs() < 1e-4);
    assert!((along - 0.03).abs() < 0.0015 && across.abs() < 2e-4 && dh.abs() < 0.2f64.to_radians());
    // The world polygon follows the pose.
    let poly = w.object_polygon_world();
    let expect = d.polygon_world(w.object_pose());
    assert_eq!(poly, expect);
}

#[test]
fn uniform_support_spreads_the_weight() {
    let d = object("square");
    let mut w = TableWorld::new(&params(), &d, &[], [0.0, 0.0, 0.0]).unwrap();
    for _ in 0..300 {
        w.step();
    }
    let f = w.support_forces();
    let n = f.len() as f64;
    let mean = f.iter().sum::<f64>() / n;
    let max = f.iter().cloned().fold(f64::MIN, f64::max);
    let min = f.iter().cloned().fold(f64::MAX, f64::min);
    println!("{} support points: mean {:.4} N, min {:.4} N, max {:.4} N, z = {:.5} m", f.len(), mean, min, max, w.object_z());
    assert!((mean * n - d.mass() * 9.81).abs() < 0.02 * d.mass() * 9.81);
    assert!(min > 0.5 * mean && max < 1.5 * mean, "uneven support: min {min} max {max} mean {mean}");
}

#[test]
fn benchmark_step_time() {
    let d = object("square");
    let mut w = TableWorld::new(&params(), &d, &[PUSHER, PUSHER], [0.0, 0.0, 0.0]).unwrap();
    let r = push(&mut w, [-0.06, 0.02], [1.0, 0.0], 0.05, 0.04);
    println!("benchmark: {:.1} us per step (25 support points, 2 pushers, in contact {} ms)", r.us_per_step, r.contact_steps);
}

#[test]
fn zz_debug() {
    let d = object("square");
    for (freq, damp, iters, n) in [(30.0, 10.0, 8, 1000), (300.0, 1.0, 8, 300), (300.0, 1.0, 8, 3000), (300.0, 1.0, 32, 300)] {
        let mut p = params();
        p.contact_frequency_hz = freq; p.contact_damping_ratio = damp; p.solver_iterations = iters;
        let mut w = TableWorld::new(&p, &d, &[], [0.0, 0.0, 0.0]).unwrap();
        for _ in 0..n { w.step(); }
        let f = w.support_forces();
        let pts = d.support_points(p.support_points, p.support_radius);
        println!("f {freq} d {damp} it {iters} n {n}:");
        for row in 0..5 { let mut s = String::new(); for col in 0..5 { s += &format!("{:.4} ", f[col*5 + (4-row)]); } println!("   {s}   ({:.3},{:.3})", pts[4-row][0], pts[4-row][1]); }
    }
}
