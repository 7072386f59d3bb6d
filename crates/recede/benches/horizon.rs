//! One constrained MPC step of `LinearMpc` against the horizon on its two
//! QP paths, `QpPath::Condensed` (built-in dual active set) and
//! `QpPath::Stagewise` (Riccati interior point), on the helicopter Q3
//! problem and the pendulum (issue 15).
//!
//! `cargo bench -p recede --bench horizon`
//!
//! - Helicopter: the hover linearisation of `recede-plants` (SPEC 8) with
//!   ZOH at 0.025 s (40 Hz), written out below (recede-plants depends on
//!   recede, so it cannot be a dev-dependency here); Q = diag(100, 0, 50, 0,
//!   0.1, 0), R = 0.25 I (6.1), |u| <= 1.25 N, l = m; the Q3 reference
//!   (pitch sinusoid 10 deg at 0.05 Hz, yaw ramp 3.4 deg/s) previewed over
//!   the horizon.
//! - Pendulum: the upright linearisation of Appendix A with ZOH at 0.1 s,
//!   Q = I4, R = 1, |x| <= 6 ft, l = m, from 30 deg; no pre-stabilisation.
//!
//! Each case records a closed loop on the linear model (120 steps) once and
//! then replays its states in order on both paths, interleaved step by step
//! (warm starts as in the loop). Besides criterion's per-step mean, the
//! bench prints the build time and the per-step median, p99 and maximum
//! over three replays (`horizon-stats` lines), in wall time and in the
//! thread's CPU time (the machine is shared: wall time includes the time
//! other processes hold the cores). The condensed path is run up to
//! l = 320 for the helicopter (its build is O(l^3): 3 s at 320, about a
//! minute at 640; `HORIZON_CONDENSED_MAX=640` raises it) and l = 80 for the
//! pendulum. `HORIZON_L=640` runs one horizon only.
//!
//! `HORIZON_COND_BLOCK=4` runs the stagewise path with partial condensing
//! in blocks of 4 stages (`RiccatiSettings::cond_block`; default 1, none).
//!
//! `HORIZON_DUMP=<path>` (for comparing with other QP solvers, e.g. HPIPM)
//! records helicopter Q3 at horizon `HORIZON_L` (default 640) as the bench
//! does, writes to `<path>` everything needed to rebuild the stagewise QP
//! of each step (see [`dump`] for the format), then times three replays of
//! the recording on the stagewise path (each `control` call, as above: a
//! `horizon-stats` line of wall time per step) and skips criterion:
//! `HORIZON_DUMP=/tmp/q3_640.txt HORIZON_L=640 target/release/deps/horizon-* --bench`.
#![allow(clippy::unwrap_used)] // bench code: a failed unwrap is a failed bench

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion};
use nalgebra::{DMatrix, DVector};
use recede::linear::{Constraints, LinearMpc, LinearMpcSettings, QpPath, Weights};
use recede::qp::stagewise::StageBounds;
use recede::{Controller, LinearModel};
use std::hint::black_box;
use std::time::{Duration, Instant};

/// `recede_plants::helicopter::Helicopter::new(Default::default())
/// .hover_model(0.025)` (column-major), printed from the crate.
#[rustfmt::skip]
const HELI_A: [f64; 36] = [
    0.9999842304900176, -0.0012610267444199197, 0.0, 0.0, 0.0, 0.0,
    0.024968329539664214, 0.9974621770011627, 0.0, 0.0, 0.0, 0.0,
    0.0, 0.0, 1.0, 0.0, 0.0, 0.0,
    0.0, 0.0, 0.024949562901113134, 0.9959677474099212, 0.0, 0.0,
    0.0, 0.0, 0.0001040176886246191, 0.008315116938315673, 0.9994988872171126, -0.039321113069315614,
    0.0, 0.0, 8.424172032883795e-7, 0.00010008640834260665, 0.023592667841730922, 0.8893997706223683,
];
#[rustfmt::skip]
const HELI_B: [f64; 12] = [
    0.00020815753176758365, 0.016645553026431455, 3.178018413272608e-8, 5.054503219735332e-6, 0.001804006018407296, 0.14155600705052707,
    0.00020815753176758365, 0.016645553026431455, -3.178018413272608e-8, -5.054503219735332e-6, -0.001804006018407296, -0.14155600705052707,
];
/// `recede_plants::pendulum::Pendulum::new(Default::default())
/// .linear_upright().zoh(0.1)` (column-major), printed from the crate.
#[rustfmt::skip]
const PEND_A: [f64; 16] = [
    1.0, 0.0, 0.0, 0.0,
    0.09567721186711833, 0.9146626850019258, 0.000814619731474187, 0.016164380314996583,
    -0.052363756339160746, -1.0390463666479808, 1.0401496037016025, 0.8054666531555656,
    -0.0017454266971482625, -0.05220211253601077, 0.10133092045784185, 1.040024297750582,
];
#[rustfmt::skip]
const PEND_B: [f64; 4] = [
    0.0043227881328816884, 0.08533731499807432, -0.000814619731474187, -0.016164380314996583,
];

/// One benchmark case: model, weights, limits, reference, start.
#[derive(Clone)]
struct Case {
    name: &'static str,
    a: DMatrix<f64>,
    b: DMatrix<f64>,
    dt: f64,
    weights: Weights,
    bounds: StageBounds,
    x0: Vec<f64>,
    /// Reference preview `(t, l) -> l·ny`.
    reference: fn(f64, f64, usize) -> Vec<f64>,
}

fn q3(t: f64, dt: f64, l: usize) -> Vec<f64> {
    let mut r = vec![0.0; 6 * l];
    for k in 0..l {
        let tk = t + k as f64 * dt;
        r[6 * k] = 10f64.to_radians() * (std::f64::consts::TAU * 0.05 * tk).sin();
        r[6 * k + 2] = 3.4f64.to_radians() * tk;
    }
    r
}

fn zero4(_t: f64, _dt: f64, l: usize) -> Vec<f64> {
    vec![0.0; 4 * l]
}

fn helicopter() -> Case {
    let u = 1.25;
    Case {
        name: "helicopter_q3",
        a: DMatrix::from_column_slice(6, 6, &HELI_A),
        b: DMatrix::from_column_slice(6, 2, &HELI_B),
        dt: 0.025,
        weights: Weights::diagonal(&[100.0, 0.0, 50.0, 0.0, 0.1, 0.0], &[0.25, 0.25]),
        bounds: StageBounds {
            u_min: vec![-u, -u],
            u_max: vec![u, u],
            ..Default::default()
        },
        x0: vec![0.0; 6],
        reference: q3,
    }
}

fn pendulum() -> Case {
    let inf = f64::INFINITY;
    Case {
        name: "pendulum",
        a: DMatrix::from_column_slice(4, 4, &PEND_A),
        b: DMatrix::from_column_slice(4, 1, &PEND_B),
        dt: 0.1,
        weights: Weights::diagonal(&[1.0; 4], &[1.0]),
        bounds: StageBounds {
            y_min: vec![-6.0, -inf, -inf, -inf],
            y_max: vec![6.0, inf, inf, inf],
            ..Default::default()
        },
        x0: vec![0.0, 0.0, 30f64.to_radians(), 0.0],
        reference: zero4,
    }
}

/// A recorded closed loop: states, previous inputs, times, and the first
/// control and QP iterations of each step.
struct Recording {
    x: Vec<Vec<f64>>,
    u_prev: Vec<Vec<f64>>,
    t: Vec<f64>,
    u0: Vec<Vec<f64>>,
    iterations: Vec<usize>,
}

const STEPS: usize = 120;

/// `HORIZON_COND_BLOCK` (default 1: no partial condensing).
fn cond_block() -> usize {
    std::env::var("HORIZON_COND_BLOCK")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(1)
}

/// The controller of `case` at horizon `l = m` on `path`.
fn controller(case: &Case, l: usize, path: QpPath) -> LinearMpc {
    let nx = case.a.nrows();
    let model = LinearModel::discrete(
        case.a.clone(),
        case.b.clone(),
        DMatrix::identity(nx, nx),
        DMatrix::zeros(nx, case.b.ncols()),
        case.dt,
    )
    .unwrap();
    let b = &case.bounds;
    let mut s = LinearMpcSettings::new(l, case.weights.clone());
    s.constraints = Some(Constraints {
        u_min: b.u_min.clone(),
        u_max: b.u_max.clone(),
        y_min: b.y_min.clone(),
        y_max: b.y_max.clone(),
        ..Default::default()
    });
    s.qp_path = path;
    s.stagewise.cond_block = cond_block();
    let mpc = LinearMpc::new(model, s).unwrap();
    assert_eq!(mpc.qp_path(), path);
    mpc
}

/// A closed loop on the linear model driven by the stagewise controller.
fn record(case: &Case, l: usize) -> Recording {
    let mut c = controller(case, l, QpPath::Stagewise);
    let nu = case.b.ncols();
    let mut x = DVector::from_column_slice(&case.x0);
    let mut u_prev = vec![0.0; nu];
    let mut rec = Recording {
        x: vec![],
        u_prev: vec![],
        t: vec![],
        u0: vec![],
        iterations: vec![],
    };
    for k in 0..STEPS {
        let t = k as f64 * case.dt;
        rec.x.push(x.as_slice().to_vec());
        rec.u_prev.push(u_prev.clone());
        rec.t.push(t);
        let out = c
            .control(t, x.as_slice(), &(case.reference)(t, case.dt, l), &[])
            .unwrap();
        assert!(
            out.stats.status.is_solved(),
            "{} l = {l}: {:?}",
            case.name,
            out.stats
        );
        u_prev.copy_from_slice(&out.u[..nu]);
        rec.u0.push(u_prev.clone());
        rec.iterations.push(out.stats.iterations);
        x = &case.a * &x + &case.b * DVector::from_column_slice(&u_prev);
    }
    rec
}

/// Replays step `k` of the recording (the previous control as recorded, the
/// warm start from the controller's previous step); returns the QP
/// iterations.
fn step(c: &mut LinearMpc, rec: &Recording, refs: &[Vec<f64>], k: usize) -> usize {
    c.set_previous_control(&rec.u_prev[k]).unwrap();
    let out = c.control(rec.t[k], &rec.x[k], &refs[k], &[]).unwrap();
    out.stats.iterations
}

/// CPU time of this thread (s) from `/proc/thread-self/schedstat` (time
/// on the CPU, ns): unlike wall time it does not count the time other
/// processes hold the 2 shared cores. `None` where the file is missing.
/// On this machine it advances in scheduler ticks (4 ms), so only its mean
/// over many steps is reported.
fn cpu_time() -> Option<f64> {
    let s = std::fs::read_to_string("/proc/thread-self/schedstat").ok()?;
    let ns: f64 = s.split_whitespace().next()?.parse().ok()?;
    Some(ns * 1e-9)
}

/// Times `f` in wall and CPU time.
fn timed<T>(wall: &mut Vec<f64>, cpu: &mut Vec<f64>, f: impl FnOnce() -> T) -> T {
    let c0 = cpu_time();
    let t0 = Instant::now();
    let out = f();
    wall.push(t0.elapsed().as_secs_f64());
    if let (Some(a), Some(b)) = (c0, cpu_time()) {
        cpu.push(b - a);
    }
    out
}

fn cpu_mean(name: &str, cpu: &[f64]) {
    if !cpu.is_empty() {
        let mean = cpu.iter().sum::<f64>() / cpu.len() as f64;
        println!("horizon-stats {name} cpu: mean {:.3} ms", mean * 1e3);
    }
}

fn stats(name: &str, times: &mut [f64], iters: Option<&[usize]>) {
    times.sort_by(|a, b| a.total_cmp(b));
    let n = times.len();
    let q = |p: f64| times[((n as f64 - 1.0) * p).round() as usize] * 1e3;
    let it = iters.map_or(String::new(), |v| {
        let mean = v.iter().sum::<usize>() as f64 / v.len() as f64;
        let max = v.iter().copied().max().unwrap_or(0);
        format!(" iterations mean {mean:.1} max {max}")
    });
    println!(
        "horizon-stats {name}: median {:.3} ms p99 {:.3} ms max {:.3} ms{it}",
        q(0.5),
        q(0.99),
        q(1.0)
    );
}

fn bench_case(c: &mut Criterion, case: &Case, horizons: &[usize], condensed_max: usize) {
    let mut group = c.benchmark_group(case.name);
    group
        .sample_size(10)
        .warm_up_time(Duration::from_millis(500))
        .measurement_time(Duration::from_secs(2));
    for &l in horizons {
        let rec = record(case, l);
        let refs: Vec<Vec<f64>> = rec
            .t
            .iter()
            .map(|&t| (case.reference)(t, case.dt, l))
            .collect();
        let mut paths = vec![QpPath::Stagewise];
        if l <= condensed_max {
            paths.push(QpPath::Condensed);
        }
        let mut built = Vec::new();
        for &path in &paths {
            let t0 = Instant::now();
            let mpc = controller(case, l, path);
            println!(
                "horizon-stats {}/{path:?}/{l}: build {:.3} s",
                case.name,
                t0.elapsed().as_secs_f64()
            );
            built.push((path, mpc, Vec::new(), Vec::new(), Vec::new()));
        }
        // The paths interleaved step by step over three replays, so that
        // the load of the shared machine falls on both alike.
        for _ in 0..3 {
            for k in 0..STEPS {
                for (_, mpc, times, cpu, iters) in built.iter_mut() {
                    let it = timed(times, cpu, || step(mpc, &rec, &refs, k));
                    iters.push(it);
                }
            }
        }
        for (path, mpc, times, cpu, iters) in built.iter_mut() {
            stats(
                &format!("{}/{path:?}/{l} wall", case.name),
                times,
                Some(iters),
            );
            cpu_mean(&format!("{}/{path:?}/{l}", case.name), cpu);
            let mut k = 0;
            let id = format!("{path:?}").to_lowercase();
            group.bench_with_input(BenchmarkId::new(id, l), &l, |b, _| {
                b.iter(|| {
                    let it = step(mpc, &rec, &refs, k);
                    k = (k + 1) % STEPS;
                    black_box(it)
                })
            });
        }
    }
    group.finish();
}

/// One replay of the recording on the stagewise path, for instruction
/// counts: `HORIZON_PROFILE=640 valgrind --tool=callgrind
/// --toggle-collect='*replay_once*' target/release/deps/horizon-* --bench`
/// (the recording and the build are outside the counted function).
#[inline(never)]
fn replay_once(mpc: &mut LinearMpc, rec: &Recording, refs: &[Vec<f64>]) -> usize {
    (0..STEPS).map(|k| step(mpc, rec, refs, k)).sum()
}

/// `HORIZON_PROFILE=l`: records and replays helicopter Q3 at horizon `l`
/// once on the stagewise path (after one unmeasured warm replay), prints
/// the iterations, and skips criterion.
fn profile(l: usize) {
    let case = helicopter();
    let rec = record(&case, l);
    let refs: Vec<Vec<f64>> = rec
        .t
        .iter()
        .map(|&t| (case.reference)(t, case.dt, l))
        .collect();
    let mut mpc = controller(&case, l, QpPath::Stagewise);
    let _ = black_box(replay_once(&mut mpc, &rec, &refs));
    let t0 = Instant::now();
    let it = black_box(replay_once(&mut mpc, &rec, &refs));
    println!(
        "horizon-profile helicopter_q3/Stagewise/{l}: {STEPS} steps, {it} IPM iterations, {:.3} ms per step (wall)",
        t0.elapsed().as_secs_f64() * 1e3 / STEPS as f64
    );
}

/// Writes `values` after `key` on one line (shortest round-trip decimals).
fn dump_line(out: &mut String, key: &str, values: &[f64]) {
    use std::fmt::Write;
    out.push_str(key);
    for v in values {
        write!(out, " {v:e}").unwrap();
    }
    out.push('\n');
}

/// `HORIZON_DUMP=path`: records helicopter Q3 at horizon `l`, writes the
/// recording to `path` and times three replays on the stagewise path.
///
/// The file is plain text, one keyword and its numbers per line, matrices
/// column-major: `nx`, `nu`, `ny`, `l` (= m), `steps`, `dt`, `A` (nx·nx),
/// `B` (nx·nu), `C` (ny·nx, identity), `D` (ny·nu, zero), `Q` (ny·ny),
/// `R` (nu·nu), `u_min`, `u_max` (nu each, held over the horizon), then
/// per step `step k`, `x0` (nx), `u_prev` (nu), `ref` (l·ny, the reference
/// preview `r_0..r_{l-1}` as passed to `control`), `u0` (nu, recede's first
/// control) and `iterations` (recede's IPM iterations in the recorded loop).
/// The QP of a step, as recede solves it (no move penalty, no terminal
/// weight, no state limits): over `u_0..u_{l-1}`, `x_1..x_{l-1}` with
/// `x_{k+1} = A x_k + B u_k` from the given `x_0`, minimise
/// `1/2 sum_{k<l} [(x_k - r_k)' Q (x_k - r_k) + u_k' R u_k]` subject to
/// `u_min <= u_k <= u_max`. Without a move penalty or move limits `u_prev`
/// does not enter the QP; `u_{l-1}` enters only its own cost (so it is
/// zero) and `r_0` only a constant.
fn dump(path: &str, l: usize) {
    let case = helicopter();
    let rec = record(&case, l);
    let refs: Vec<Vec<f64>> = rec
        .t
        .iter()
        .map(|&t| (case.reference)(t, case.dt, l))
        .collect();
    use std::fmt::Write;
    let (nx, nu) = (case.a.nrows(), case.b.ncols());
    let mut out = String::new();
    writeln!(
        out,
        "# recede horizon bench: helicopter_q3, Stagewise\nnx {nx}\nnu {nu}\nny {nx}\nl {l}\nsteps {STEPS}"
    )
    .unwrap();
    dump_line(&mut out, "dt", &[case.dt]);
    dump_line(&mut out, "A", case.a.as_slice());
    dump_line(&mut out, "B", case.b.as_slice());
    dump_line(&mut out, "C", DMatrix::<f64>::identity(nx, nx).as_slice());
    dump_line(&mut out, "D", DMatrix::<f64>::zeros(nx, nu).as_slice());
    dump_line(&mut out, "Q", case.weights.q.as_slice());
    dump_line(&mut out, "R", case.weights.r.as_slice());
    dump_line(&mut out, "u_min", &case.bounds.u_min);
    dump_line(&mut out, "u_max", &case.bounds.u_max);
    for (k, r) in refs.iter().enumerate() {
        writeln!(out, "step {k}").unwrap();
        dump_line(&mut out, "x0", &rec.x[k]);
        dump_line(&mut out, "u_prev", &rec.u_prev[k]);
        dump_line(&mut out, "ref", r);
        dump_line(&mut out, "u0", &rec.u0[k]);
        writeln!(out, "iterations {}", rec.iterations[k]).unwrap();
    }
    std::fs::write(path, out).unwrap();
    println!("horizon-dump helicopter_q3/Stagewise/{l}: {STEPS} steps written to {path}");
    let mut mpc = controller(&case, l, QpPath::Stagewise);
    let (mut times, mut cpu, mut iters) = (Vec::new(), Vec::new(), Vec::new());
    for _ in 0..3 {
        for k in 0..STEPS {
            let it = timed(&mut times, &mut cpu, || step(&mut mpc, &rec, &refs, k));
            iters.push(it);
        }
    }
    stats(
        &format!("helicopter_q3/Stagewise/{l} wall"),
        &mut times,
        Some(&iters),
    );
    cpu_mean(&format!("helicopter_q3/Stagewise/{l}"), &cpu);
}

fn horizons(c: &mut Criterion) {
    if let Ok(path) = std::env::var("HORIZON_DUMP") {
        let l = std::env::var("HORIZON_L")
            .ok()
            .and_then(|v| v.parse().ok())
            .unwrap_or(640);
        dump(&path, l);
        return;
    }
    if let Some(l) = std::env::var("HORIZON_PROFILE")
        .ok()
        .and_then(|v| v.parse().ok())
    {
        profile(l);
        return;
    }
    // HORIZON_L=640 limits the run to one horizon (for profiling).
    let only: Option<usize> = std::env::var("HORIZON_L").ok().and_then(|v| v.parse().ok());
    let hs: Vec<usize> = [40, 80, 160, 320, 640, 1280]
        .into_iter()
        .filter(|l| only.map_or(true, |o| o == *l))
        .collect();
    // The condensed build is O(l^3) (3 s at 320, about a minute at 640):
    // HORIZON_CONDENSED_MAX=640 includes it there.
    let condensed_max: usize = std::env::var("HORIZON_CONDENSED_MAX")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(320);
    bench_case(c, &helicopter(), &hs, condensed_max);
    // The plain condensed pendulum QP is rank-deficient from l = 160 (see
    // ARCHITECTURE.md, conditioning); the condensed path runs to l = 80.
    bench_case(c, &pendulum(), &hs, 80);
}

criterion_group!(benches, horizons);
criterion_main!(benches);
