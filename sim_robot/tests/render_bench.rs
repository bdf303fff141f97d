//! Benchmark of the camera renderer on realistic arm scenes (PA-10 and
//! Hoap-3 touring their tool boxes). Prints one JSON line per robot; asserts
//! no timing (only that frames were rendered and traced).
//!
//! Ignored in the default run (the renderer's correctness is checked by
//! `render_equivalence.rs` on the same scenes); every benchmark of the
//! workspace runs with `cargo test --release --workspace -- --ignored --nocapture`.

mod common;

use sim_robot::camera::{RenderStats, Renderer};

fn percentile(sorted: &[f64], p: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let i = ((sorted.len() - 1) as f64 * p).round() as usize;
    sorted[i.min(sorted.len() - 1)]
}

/// Benchmarks `robot`'s scenes on one thread and on every core.
fn bench(robot: &str) {
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    for threads in [1, cores] {
        bench_on(robot, threads);
    }
}

fn bench_on(robot: &str, threads: usize) {
    let model = common::camera_model();
    let scenes = common::arm_scenes(&format!("{robot}.toml"), &model, 8);
    assert!(!scenes.is_empty());
    let mut r = Renderer::with_threads(model, threads);
    let mut out = vec![0u8; r.frame_len()];
    // Warm-up: the first frame renders the static background.
    r.render(&scenes[0], &mut out).expect("renders");
    let mut ms = Vec::new();
    let mut traced = Vec::new();
    // Per frame: cull, trace, blur, emit (noise and quantization), ms.
    let mut parts: [Vec<f64>; 4] = Default::default();
    let mut sum = RenderStats::default();
    for s in &scenes {
        let t0 = std::time::Instant::now();
        let info = r.render(s, &mut out).expect("renders");
        ms.push(t0.elapsed().as_secs_f64() * 1e3);
        traced.push(info.traced_pixels as f64);
        let st = r.last_stats();
        for (v, ns) in parts.iter_mut().zip([st.cull_ns, st.trace_ns, st.blur_ns, st.emit_ns]) {
            v.push(ns as f64 / 1e6);
        }
        sum.rays += st.rays;
        sum.centre_rays += st.centre_rays;
        sum.element_tests += st.element_tests;
        sum.traced_pixels += st.traced_pixels;
        sum.trace_ns += st.trace_ns;
        sum.cull_ns += st.cull_ns;
        sum.blur_ns += st.blur_ns;
        sum.emit_ns += st.emit_ns;
    }
    let n = scenes.len() as f64;
    ms.sort_by(f64::total_cmp);
    traced.sort_by(f64::total_cmp);
    parts.iter_mut().for_each(|v| v.sort_by(f64::total_cmp));
    let [cull_med, trace_med, blur_med, emit_med] = parts.each_ref().map(|v| percentile(v, 0.5));
    let rays_per_px = sum.rays as f64 / (sum.traced_pixels.max(1) as f64);
    let tests_per_ray = sum.element_tests as f64 / (sum.rays.max(1) as f64);
    println!(
        "{{\"bench\":\"camera_render\",\"robot\":\"{robot}\",\"threads\":{threads},\"frames\":{},\"median_ms\":{:.2},\"p99_ms\":{:.2},\"mean_ms\":{:.2},\"traced_pixels_median\":{:.0},\"rays_per_traced_pixel\":{:.3},\"centre_rays_per_frame\":{:.0},\"element_tests_per_ray\":{:.2},\"cull_ms\":{:.2},\"trace_ms\":{:.2},\"blur_ms\":{:.2},\"emit_ms\":{:.2},\"cull_median_ms\":{:.2},\"trace_median_ms\":{:.2},\"blur_median_ms\":{:.2},\"emit_median_ms\":{:.2}}}",
        scenes.len(),
        percentile(&ms, 0.5),
        percentile(&ms, 0.99),
        ms.iter().sum::<f64>() / n,
        percentile(&traced, 0.5),
        rays_per_px,
        sum.centre_rays as f64 / n,
        tests_per_ray,
        sum.cull_ns as f64 / n / 1e6,
        sum.trace_ns as f64 / n / 1e6,
        sum.blur_ns as f64 / n / 1e6,
        sum.emit_ns as f64 / n / 1e6,
        cull_med,
        trace_med,
        blur_med,
        emit_med,
    );
    assert!(traced[traced.len() - 1] > 0.0, "the arm is never in view");
}

#[test]
#[ignore = "benchmark: camera render time, PA-10 scenes"]
fn render_bench_pa10() {
    bench("pa10");
}

#[test]
#[ignore = "benchmark: camera render time, Hoap-3 scenes"]
fn render_bench_hoap3() {
    bench("hoap3");
}
