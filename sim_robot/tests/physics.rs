//! Table physics checks (library only, no IPC): pushes of the 9 cm square of
//! `objects/square.toml` by an upright 5 mm cylinder pusher.
//!
//! Run with `cargo test -p sim_robot --test physics -- --nocapture` to see
//! the measured numbers.
//!
//! The step-time benchmark is ignored in the default run; every benchmark of
//! the workspace runs with
//! `cargo test --release --workspace -- --ignored --nocapture`.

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
    /// Mean ω over contact steps 20..100 (ms after first contact).
    omega_early: f64,
    /// Mean pusher force along the push direction over the steady part, N.
    force: f64,
    /// Mean total support normal force over the same steps, N.
    support: f64,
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
    let mut supports = Vec::new();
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
            // Skip the impact transient of the first 20 ms.
            if (20..100).contains(&contact_steps) {
                early.push(w);
            }
            if k > n_move / 2 {
                let f = world.pusher_force(0);
                forces.push(f[0] * dir[0] + f[1] * dir[1]);
                supports.push(world.support_forces().iter().sum::<f64>());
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
        support: mean(&supports),
        settle_s: last_moving as f64 * dt,
        contact_steps,
        us_per_step,
    }
}

/// Friction wrench (fx, fy, moment) per unit support load and unit
/// friction coefficient of a uniform-pressure footprint sampled at `pts`,
/// for the planar twist (vx, vy, ω): Σ -u_i/|u_i| / n, u_i = v + ω × r_i.
fn friction_wrench(pts: &[[f64; 2]], vx: f64, vy: f64, w: f64) -> [f64; 3] {
    let (mut fx, mut fy, mut m) = (0.0, 0.0, 0.0);
    for p in pts {
        let (ux, uy) = (vx - w * p[1], vy + w * p[0]);
        let n = ux.hypot(uy);
        if n < 1e-15 {
            continue;
        }
        let (gx, gy) = (-ux / n, -uy / n);
        fx += gx;
        fy += gy;
        m += p[0] * gy - p[1] * gx;
    }
    let k = 1.0 / pts.len() as f64;
    [fx * k, fy * k, m * k]
}

fn bisect(f: impl Fn(f64) -> f64, mut lo: f64, mut hi: f64) -> f64 {
    let mut flo = f(lo);
    assert!(flo * f(hi) < 0.0, "test bug: no sign change in [{lo}, {hi}]");
    for _ in 0..80 {
        let mid = 0.5 * (lo + hi);
        let fm = f(mid);
        if (fm > 0.0) == (flo > 0.0) {
            lo = mid;
            flo = fm;
        } else {
            hi = mid;
        }
    }
    0.5 * (lo + hi)
}

/// Exact quasi-static prediction of ω for a point pusher moving at `vp`
/// along +x that touches the footprint at `c` on a face with normal -x:
/// Coulomb support friction with uniform pressure (exact limit surface,
/// sampled on `pts`), Coulomb friction `mu_p` at the contact. Tries the
/// sticking solution; if it needs more than `mu_p` tangential force, solves
/// the sliding one. Returns (ω, sliding?).
fn quasi_static_omega(pts: &[[f64; 2]], c: [f64; 2], vp: f64, mu_p: f64) -> (f64, bool) {
    // Sticking: the contact point moves with the pusher.
    let stick = |w: f64| {
        let (vx, vy) = (vp + w * c[1], -w * c[0]);
        let f = friction_wrench(pts, vx, vy, w);
        // Pusher force F = -f; moment balance m_f + c x F = 0.
        (f[2] + c[0] * -f[1] - c[1] * -f[0], f)
    };
    let w = bisect(|w| stick(w).0, -5.0, 5.0);
    let f = stick(w).1;
    let t = f[1] / f[0];
    if t.abs() <= mu_p {
        return (w, false);
    }
    // Sliding: F on the friction cone edge, F ∝ (1, t), t = ±mu_p.
    let t = mu_p * t.signum();
    let vy_for = |w: f64| {
        let vx = vp + w * c[1];
        bisect(|vy| { let f = friction_wrench(pts, vx, vy, w); f[1] - t * f[0] }, -1.0, 1.0)
    };
    let w = bisect(
        |w| {
            let f = friction_wrench(pts, vp + w * c[1], vy_for(w), w);
            f[2] - f[0] * (c[0] * t - c[1])
        },
        -3.0,
        3.0,
    );
    (w, true)
}

/// A uniform n × n sampling of the square of half-side `s`.
fn square_grid(s: f64, n: usize) -> Vec<[f64; 2]> {
    let h = 2.0 * s / n as f64;
    let mut v = Vec::with_capacity(n * n);
    for i in 0..n {
        for j in 0..n {
            v.push([-s + (i as f64 + 0.5) * h, -s + (j as f64 + 0.5) * h]);
        }
    }
    v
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
        "centre push: dx = {:.2} mm, lateral drift dy = {:.4} mm, |dheading| = {:.4} deg, contact {} ms, settle {:.0} ms",
        dx * 1e3, dy * 1e3, dh.abs().to_degrees(), r.contact_steps, r.settle_s * 1e3
    );
    // The pusher travels 3 cm after contact (minus the contact penetration).
    assert!((dx - 0.03).abs() < 0.0015, "dx = {dx}");
    assert!(dy.abs() < 2e-4, "lateral drift {dy}");
    assert!(dh.abs() < 0.2f64.to_radians(), "dheading {dh}");
}

#[test]
fn regression_steady_push_friction_ratio_is_mu_support_not_0_386() {
    // Steady translation: pushing force / support normal load = mu_support.
    // Pins the combine rules (the object's coefficient passes through) and
    // the support friction direction: rapier's own coupled tangent solve
    // skewed the friction at off-centre points and gave 0.386 for 0.4.
    let d = object("square");
    let mut w = TableWorld::new(&params(), &d, &[PUSHER], [0.0, 0.0, 0.0]).unwrap();
    let r = push(&mut w, [-0.06, 0.0], [1.0, 0.0], 0.03, 0.05);
    let mg = d.mass() * params().gravity;
    let ratio = r.force / r.support;
    println!(
        "steady push: force {:.4} N, support load {:.4} N (m g = {:.4} N), ratio {:.4} (mu_support {})",
        r.force, r.support, mg, ratio, d.mu_support()
    );
    assert!((ratio - d.mu_support()).abs() < 0.01 * d.mu_support(), "ratio {ratio}");
    // The pusher contact's vertical friction may carry (or add) up to
    // mu_pusher x the push force: rapier resolves that statically
    // indeterminate share arbitrarily. It does not change the motion.
    assert!((r.support - mg).abs() <= d.mu_pusher() * r.force * 1.05 + 0.01 * mg, "support {}", r.support);
}

#[test]
fn off_centre_push_turns_away_from_the_contact_side() {
    let d = object("square");
    let grid = square_grid(0.045, 40);
    for offset in [0.02, -0.02, 0.01, 0.03] {
        let mut w = TableWorld::new(&params(), &d, &[PUSHER], [0.0, 0.0, 0.0]).unwrap();
        let r = push(&mut w, [-0.06, offset], [1.0, 0.0], 0.05, 0.03);
        let dh = wrap(r.end[2] - r.start[2]);
        let (predicted, sliding) = quasi_static_omega(&grid, [-0.045, offset], 0.05, d.mu_pusher());
        println!(
            "offset {:+.0} mm: dheading = {:+.2} deg, omega (contact 20..100 ms) = {:+.3} rad/s, quasi-static {:+.3} rad/s ({}), peak {:+.3}",
            offset * 1e3, dh.to_degrees(), r.omega_early, predicted,
            if sliding { "sliding" } else { "sticking" }, r.omega_peak
        );
        // Contact above the centre line (y > 0) pushed along +x: the
        // contact side moves ahead, the object turns clockwise (dheading < 0).
        assert_eq!(dh.signum(), -offset.signum(), "offset {offset}: dheading {dh}");
        assert!(dh.abs() > 2f64.to_radians(), "offset {offset}: turned only {} deg", dh.to_degrees());
        // The rate agrees with the exact quasi-static model of the same
        // object (uniform pressure, Coulomb friction at both contacts).
        assert!(
            (r.omega_early - predicted).abs() < 0.15 * predicted.abs(),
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
fn support_load_is_the_weight_spread_over_the_grid() {
    let d = object("square");
    let p = params();
    let mut w = TableWorld::new(&p, &d, &[], [0.0, 0.0, 0.0]).unwrap();
    for _ in 0..300 {
        w.step();
    }
    let f = w.support_forces();
    let total: f64 = f.iter().sum();
    println!("{} support points, total load {:.5} N (m g = {:.5} N), z = {:.6} m", f.len(), total, d.mass() * p.gravity, w.object_z());
    assert_eq!(f.len(), 25);
    assert_eq!(w.support_points(), d.support_points(p.support_points, p.support_radius).as_slice());
    assert!((total - d.mass() * p.gravity).abs() < 1e-3 * d.mass() * p.gravity);
    assert!(f.iter().all(|&x| (x - total / 25.0).abs() < 1e-12));
    assert!((w.object_z() - 0.5 * d.height()).abs() < 1e-5);
}

/// Benchmark: wall time of one physics step while an off-centre push turns
/// the square (25 support points, two pushers); prints one JSON line.
#[test]
#[ignore = "benchmark: physics step time; cargo test --release --workspace -- --ignored --nocapture"]
fn benchmark_step_time() {
    let d = object("square");
    let p = params();
    let mut w = TableWorld::new(&p, &d, &[PUSHER, PUSHER], [0.0, 0.0, 0.0]).unwrap();
    let r = push(&mut w, [-0.06, 0.02], [1.0, 0.0], 0.05, 0.04);
    println!(
        "{{\"bench\":\"physics_step\",\"us_per_step\":{:.2},\"support_points\":{},\"pushers\":2,\"contact_steps\":{}}}",
        r.us_per_step,
        w.n_support_points(),
        r.contact_steps
    );
}

fn with_support(name: &str, support: &str) -> ObjectDescription {
    let text = std::fs::read_to_string(repo(&format!("objects/{name}.toml"))).unwrap();
    let text = text.replace("support = \"uniform\"", &format!("support = \"{support}\""));
    ObjectDescription::from_toml_str(&text, name).unwrap()
}

#[test]
fn rim_and_corner_support_turn_as_their_quasi_static_models() {
    // Load on the boundary resists turning more than uniform pressure: the
    // same off-centre push turns the object less.
    let p = params();
    let mut omegas = Vec::new();
    for support in ["uniform", "rim", "corners"] {
        let d = with_support("square", support);
        // Independent, finer sampling of the same pressure distribution.
        let fine = match support {
            "uniform" => square_grid(0.045, 40),
            _ => d.support_points(400, p.support_radius),
        };
        let fine = if support == "corners" { d.support_points(4, p.support_radius) } else { fine };
        let (predicted, sliding) = quasi_static_omega(&fine, [-0.045, 0.02], 0.05, d.mu_pusher());
        let mut w = TableWorld::new(&p, &d, &[PUSHER], [0.0, 0.0, 0.0]).unwrap();
        let r = push(&mut w, [-0.06, 0.02], [1.0, 0.0], 0.05, 0.03);
        println!(
            "{support:8} ({} points): omega {:+.3} rad/s, quasi-static {:+.3} ({}), dheading {:+.2} deg",
            w.n_support_points(), r.omega_early, predicted, if sliding { "sliding" } else { "sticking" },
            wrap(r.end[2] - r.start[2]).to_degrees()
        );
        assert!((r.omega_early - predicted).abs() < 0.15 * predicted.abs(), "{support}: {} vs {}", r.omega_early, predicted);
        omegas.push(r.omega_early.abs());
    }
    assert!(omegas[0] > omegas[1] && omegas[0] > omegas[2], "{omegas:?}");
}

#[test]
fn triangle_pushed_through_its_centroid_does_not_turn() {
    // The triangle's file frame has its origin at a corner: a wrong centroid
    // would put the push line off the centre of mass and turn it.
    let d = object("triangle");
    let bottom = d.vertices()[0][1]; // the edge y = const below the centroid
    let mut w = TableWorld::new(&params(), &d, &[PUSHER], [0.0, 0.0, 0.0]).unwrap();
    let r = push(&mut w, [0.0, bottom - 0.015], [0.0, 1.0], 0.05, 0.04);
    let dh = wrap(r.end[2] - r.start[2]);
    let dx = r.end[0] - r.start[0];
    let dy = r.end[1] - r.start[1];
    println!("triangle: dy {:.2} mm, drift dx {:.4} mm, dheading {:.4} deg", dy * 1e3, dx * 1e3, dh.to_degrees());
    assert!((dy - 0.03).abs() < 0.0015 && dx.abs() < 2e-4 && dh.abs() < 0.2f64.to_radians());
}

#[test]
fn regression_in_contact_true_while_pushing_despite_stale_manifold_distance() {
    // rapier keeps the manifold points' `dist` from the first contact while
    // it recycles them; `in_contact` once read that and stayed false.
    let d = object("square");
    let mut w = TableWorld::new(&params(), &d, &[PUSHER], [0.0, 0.0, 0.0]).unwrap();
    // 1 cm gap to the face (minus the pusher radius) at 5 cm/s: contact after
    // 200 ms of the 800 ms push.
    let r = push(&mut w, [-0.06, 0.0], [1.0, 0.0], 0.05, 0.04);
    println!("contact steps {}", r.contact_steps);
    assert!((r.contact_steps as i64 - 600).abs() <= 5, "{}", r.contact_steps);
    // After the pusher stops the object slides on a little and separates.
    assert!(!w.in_contact());
}

#[test]
fn a_pusher_jumping_from_its_parking_place_is_teleported() {
    let d = object("square");
    let mut w = TableWorld::new(&params(), &d, &[PUSHER], [0.0, 0.0, 0.0]).unwrap();
    w.set_pushers(&[([-0.06, 0.0, TIP_Z], UP)]).unwrap();
    w.step();
    assert_eq!(w.pusher_teleports(), 1);
    // Not into contact and not flung: the object stays put.
    for _ in 0..100 {
        w.step();
    }
    let p = w.object_pose();
    assert!(p[0].abs() < 1e-6 && p[1].abs() < 1e-6 && !w.in_contact(), "{p:?}");
    assert_eq!(w.pusher_tip(0), [-0.06, 0.0, TIP_Z]);
}

#[test]
fn every_object_file_rests_on_the_table() {
    let p = params();
    for name in ["square", "rectangle", "triangle", "small_square"] {
        let d = object(name);
        let mut w = TableWorld::new(&p, &d, &[PUSHER], [0.05, -0.05, 1.0]).unwrap();
        for _ in 0..200 {
            w.step();
        }
        let pose = w.object_pose();
        let total: f64 = w.support_forces().iter().sum();
        assert!((pose[0] - 0.05).abs() < 1e-6 && (pose[1] + 0.05).abs() < 1e-6 && (pose[2] - 1.0).abs() < 1e-6, "{name}: {pose:?}");
        assert!((w.object_z() - 0.5 * d.height()).abs() < 2e-5, "{name}: z {}", w.object_z());
        assert!((total - d.mass() * p.gravity).abs() < 1e-3 * d.mass() * p.gravity, "{name}: load {total}");
    }
}

#[test]
fn turning_per_push_distance_does_not_depend_on_speed() {
    // Quasi-static pushing: the turn per metre pushed depends on where and
    // how the object is pushed, not on the speed (the paper's premise).
    // Holds from 2 mm/s (below mu g dt = 3.9 mm/s, where a naive splitting
    // sticks every step) up to 5 cm/s; printed beyond, where inertia starts
    // to matter (physically).
    let d = object("square");
    let grid = square_grid(0.045, 40);
    for v in [0.002, 0.005, 0.02, 0.05, 0.1, 0.3] {
        let (qs, _) = quasi_static_omega(&grid, [-0.045, 0.02], v, d.mu_pusher());
        let mut w = TableWorld::new(&params(), &d, &[PUSHER], [0.0, 0.0, 0.0]).unwrap();
        // 0.5 mm gap, 10 mm push: 9.5 mm in contact.
        let r = push(&mut w, [-0.0505, 0.02], [1.0, 0.0], v, 0.01);
        let rate = wrap(r.end[2] - r.start[2]) / 0.0095;
        println!("v {:5.3} m/s: dheading per push distance {:+.3} rad/m, quasi-static {:+.3} rad/m ({:+.1} %)", v, rate, qs / v, 100.0 * (rate / (qs / v) - 1.0));
        if v <= 0.05 {
            assert!((rate - qs / v).abs() < 0.05 * (qs / v).abs(), "v {v}: {rate} vs {}", qs / v);
        }
    }
}

/// A pusher that descends onto the object's top face (the perceived object
/// was off by more than the clearance) pressed it through the 2 cm table,
/// and the camera then failed to render an object below the table.
#[test]
fn regression_pusher_descending_onto_the_object_does_not_press_it_through_the_table() {
    let d = object("square");
    let mut w = TableWorld::new(&params(), &d, &[PUSHER], [0.0, 0.0, 0.0]).unwrap();
    let rest = w.object_z();
    let top = d.height();
    let mut poses = vec![TableWorld::parked_pusher(0); w.n_pushers()];
    // From 2 cm above the top face down to 2.5 cm into the object at 5 cm/s,
    // 2 cm inside the edge, then hold for 0.5 s.
    let n = 900;
    for k in 0..n + 500 {
        let z = top + 0.02 - 0.045 * (k.min(n) as f64 / n as f64);
        poses[0] = ([0.025, 0.0, z], UP);
        w.set_pushers(&poses).unwrap();
        w.step();
    }
    let z = w.object_z();
    println!("object centre z: rest {rest:.4} m, after the press {z:.4} m; floor guards {}", w.floor_guards());
    assert!(z > rest - 0.002, "object pressed into the table: z {z} m, rest {rest} m");
    assert!(w.object_pose().iter().all(|v| v.is_finite()));
}
