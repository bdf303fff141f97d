//! Closed-loop kinematic tests of the controller with the robot files.

use crate::kinematic_chain::JointVector;
use crate::test_support::*;
use nalgebra::Vector3;

fn env_f(name: &str) -> Option<f64> {
    std::env::var(name).ok().and_then(|s| s.parse().ok())
}

/// Prints a map of where each tool reaches pushing height with a vertical axis.
#[test]
#[ignore]
fn explore_reach_maps() {
    let name = std::env::var("ROBOT").unwrap_or("hoap3".into());
    let mut desc = robot(&name);
    let z = env_f("Z").unwrap_or(desc.control.pushing_height);
    if let Some(bz) = env_f("BASE_Z") {
        desc.base.xyz[2] = bz;
    }
    if let Some(bx) = env_f("BASE_X") {
        desc.base.xyz[0] = bx;
    }
    if let (Some(u), Some(h), Some(dd)) = (env_f("TOOL_U"), env_f("TOOL_H"), env_f("TOOL_D")) {
        let t = env_f("TOOL").unwrap_or(0.0) as usize;
        let d = dd.to_radians();
        let tool = &mut desc.tools[t];
        tool.tip.xyz = [u * d.sin() - h * d.cos(), env_f("TOOL_S").unwrap_or(0.0), u * d.cos() + h * d.sin()];
        tool.tip.rpy = [0.0, std::f64::consts::FRAC_PI_2 + d, 0.0];
        println!("tool {t}: xyz {:?} rpy_deg {:?}", tool.tip.xyz, tool.tip.rpy.map(f64::to_degrees));
    }
    let only = env_f("TOOL").map(|t| t as usize);
    for tool in 0..desc.tools.len() {
        if only.is_some_and(|t| t != tool) {
            continue;
        }
        let (_chain, mut ctl) = controller(&desc, tool);
        println!("tool {tool} ({}) at z = {z}: rows y, columns x; digits 100*sigma_pos, 10*sigma_axis", desc.tools[tool].name);
        let (x0, x1, y0, y1, st): (f64, f64, f64, f64, f64) = if name == "pa10" { (-0.3, 0.3, -0.3, 0.3, 0.05) } else { (-0.24, 0.16, -0.34, 0.14, 0.02) };
        let nx = ((x1 - x0) / st).round() as usize + 1;
        let ny = ((y1 - y0) / st).round() as usize + 1;
        let mut prev_row: Vec<Option<JointVector>> = vec![None; nx];
        let mut rng = Lcg::new(1);
        let mut good = 0;
        let mut header = "       ".to_string();
        for ix in 0..nx {
            header.push_str(&format!("{:+03.0}", (x0 + ix as f64 * st) * 100.0));
        }
        println!("{header}");
        for iy in 0..ny {
            let y = y1 - iy as f64 * st;
            let mut line = format!("{:+.2}  ", y);
            let mut left: Option<JointVector> = None;
            let mut row = vec![None; nx];
            for ix in 0..nx {
                let x = x0 + ix as f64 * st;
                let target = Vector3::new(x, y, z);
                let mut best: Option<(f64, f64, JointVector)> = None;
                let mut seeds = vec![ready_q(&desc)];
                seeds.extend(left);
                seeds.extend(prev_row[ix]);
                for _ in 0..4 {
                    seeds.push(random_q(&desc, &mut rng));
                }
                for seed in seeds {
                    let (q, ok) = solve_ik(&mut ctl, &seed, target, Vector3::z(), 1200);
                    if ok {
                        let d = ctl.diagnostics();
                        let score = d.position_sigma_min.min(d.axis_sigma_min * 0.1);
                        if best.map_or(true, |b| score > b.0.min(b.1 * 0.1)) {
                            best = Some((d.position_sigma_min, d.axis_sigma_min, q));
                        }
                    }
                }
                line.push_str(&match best {
                    None => " . ".to_string(),
                    Some((sp, sa, _)) => {
                        if sp >= 0.02 && sa >= 0.2 {
                            good += 1;
                        }
                        format!("{:1}{:1} ", ((sp * 100.0) as i64).min(9), ((sa * 10.0) as i64).min(9))
                    }
                });
                left = best.map(|b| b.2);
                row[ix] = left;
            }
            prev_row = row;
            println!("{line}");
        }
        println!("good cells (sigma_pos >= 2 cm, sigma_axis >= 0.2): {good} ({} cm^2)", good as f64 * st * st * 1e4);
    }
}
