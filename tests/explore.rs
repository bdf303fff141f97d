//! System tests of `poke explore`: the real process set in lockstep, the
//! robot-driven calibration, pokes, the data set and its continuation.
//! (The geometry and the measurement are unit-tested in the learner crate:
//! `poke_planning::poke_geometry` and `learner::measure`.)

mod common;

use common::*;
use learner::{quality, PokeDataset, PokeRecord};
use std::f64::consts::PI;
use std::path::Path;
use std::process::Command;
use std::time::Instant;

fn explore(domain: &poke_contract::Domain, out: &Path, pokes: usize) -> (String, f64) {
    let t = Instant::now();
    let o = Command::new(bin("poke"))
        .args(["explore", "--pokes", &pokes.to_string(), "--robot", "pa10", "--object", "square"])
        .args(["--calibration-grid", "5", "--out", &out.display().to_string(), "--domain", domain.name()])
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&o.stdout).into_owned();
    assert!(
        o.status.success(),
        "poke explore --pokes {pokes} failed ({}):\n{stdout}\n{}",
        o.status,
        String::from_utf8_lossy(&o.stderr)
    );
    (stdout, t.elapsed().as_secs_f64())
}

fn speed(r: &PokeRecord) -> f64 {
    r.vx.hypot(r.vy)
}

#[test]
fn explore_records_12_pokes_then_continues_the_file_to_15() {
    let domain = unique_domain("explore");
    let out = log_dir(&domain).join("explore");
    let _ = std::fs::remove_dir_all(&out);
    let (stdout, wall) = explore(&domain, &out, 12);
    println!("{stdout}");
    let csv = out.join("pokes_square.csv");
    let text = std::fs::read_to_string(&csv).unwrap();
    assert!(text.starts_with(PokeDataset::HEADER), "no header in {}", csv.display());
    let records = PokeDataset::load(&csv).unwrap();
    assert_eq!(records.len(), 12, "{text}");
    assert_eq!(text.lines().count(), 13);
    // It calibrated first and saved the calibration next to the data.
    assert!(out.join("calibration_pa10.toml").is_file());
    let valid: Vec<&PokeRecord> = records.iter().filter(|r| r.is_valid()).collect();
    println!("{} of 12 pokes valid, {wall:.0} s wall (with the calibration)", valid.len());
    assert!(valid.len() >= 9, "only {} of 12 pokes valid", valid.len());
    // Pokes into the object move it; pokes pointing away leave it still.
    let inward: Vec<&&PokeRecord> = valid.iter().filter(|r| r.alpha.abs() < 60f64.to_radians()).collect();
    let away: Vec<&&PokeRecord> = valid.iter().filter(|r| r.alpha.abs() > 120f64.to_radians()).collect();
    for r in &inward {
        println!("inward: alpha {:6.1} deg, speed ratio {:.3}, omega {:.2} rad/m", r.alpha.to_degrees(), speed(r), r.omega);
    }
    for r in &away {
        println!("away:   alpha {:6.1} deg, speed ratio {:.4}, omega {:.3} rad/m", r.alpha.to_degrees(), speed(r), r.omega);
    }
    assert!(inward.len() >= 2, "only {} valid pokes with |alpha| < 60 deg to judge", inward.len());
    let moved = inward.iter().filter(|r| speed(r) > 0.2).count();
    assert!(2 * moved > inward.len(), "only {moved} of {} pokes with |alpha| < 60 deg moved the object (> 0.2)", inward.len());
    assert!(!away.is_empty(), "no valid poke with |alpha| > 120 deg");
    for r in &away {
        assert!(speed(r) < 0.02 && r.omega.abs() < 0.2, "a poke pointing away moved the object: {r:?}");
    }
    // Commanded parameters in range, push lengths per direction, no NO_CONTACT from physics.
    for r in &records {
        assert!((0.0..2.0 * PI).contains(&r.phi) && r.alpha > -PI && r.alpha <= PI);
        assert_eq!(r.flags & quality::NO_CONTACT, 0);
        assert!((r.speed - 0.05).abs() < 1e-12);
        let expected = if r.alpha.cos() > 0.0 { 0.03 } else { 0.05 };
        assert!((r.push_length - expected).abs() < 1e-12, "push_length {} for alpha {}", r.push_length, r.alpha);
        assert!(r.t_end_ns > r.t_start_ns || r.flags & quality::ABORTED != 0);
    }

    // A second run with the same directory continues the file to 15.
    let (stdout, _) = explore(&domain, &out, 15);
    println!("{stdout}");
    assert!(stdout.contains("12 pokes in"), "{stdout}");
    let again = PokeDataset::load(&csv).unwrap();
    assert_eq!(again.len(), 15);
    let text2 = std::fs::read_to_string(&csv).unwrap();
    assert!(text2.starts_with(&text), "the first 12 rows changed");
    assert_eq!(text2.lines().count(), 16);
    assert!(!stdout.contains("calibrating the camera first"), "the saved calibration was not reused:\n{stdout}");
    assert!(leftovers(&domain).is_empty(), "leftovers: {:?}", leftovers(&domain));
}

#[test]
fn explore_without_pokes_is_a_usage_error() {
    let o = Command::new(bin("poke")).args(["explore", "--robot", "pa10"]).output().unwrap();
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("required arguments were not provided") && err.contains("--pokes <N>"), "{err}");
    let o = Command::new(bin("poke")).args(["explore", "--pokes", "0"]).output().unwrap();
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("invalid value '0' for '--pokes <N>'") && err.contains("1..=1000000"), "{err}");
}
