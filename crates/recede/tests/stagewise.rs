//! The stagewise (Riccati interior-point) solver against Clarabel on the
//! same QP written independently in sparse form (inputs and states as
//! variables, the dynamics as equality rows), and against the dense
//! condensed controller (`LinearMpc`) on the same MPC problems.
#![cfg(feature = "clarabel")]
#![allow(clippy::unwrap_used)] // test code: a failed unwrap is a failed test

use nalgebra::{DMatrix, DVector};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use recede::linear::{Constraints, LinearMpc, LinearMpcSettings, SoftPenalty, Weights};
use recede::qp::stagewise::{RiccatiSettings, StageBounds, StagewiseProblem, StagewiseSolver};
use recede::qp::{
    kkt_residuals, Backend, ClarabelSettings, ClarabelSolver, QpProblem, QpSolver, QpStatus,
};
use recede::{Controller, LinearModel};

/// Step data of one solve.
struct Step {
    x0: Vec<f64>,
    u_prev: Vec<f64>,
    r: Vec<f64>,
    affine: Vec<f64>,
    offset: Vec<f64>,
}

fn expand(v: &[f64], n: usize, stages: usize, fill: f64) -> Vec<f64> {
    if v.is_empty() {
        vec![fill; n * stages]
    } else if v.len() == n {
        (0..n * stages).map(|i| v[i % n]).collect()
    } else {
        v.to_vec()
    }
}

/// The sparse QP of `p` with `step`: variables `[u_0..u_{m-1}, x_1..x_{l-1}]`.
/// Written from the problem statement, not from the solver's stage layout.
fn sparse_qp(p: &StagewiseProblem, s: &Step) -> QpProblem {
    let (l, m) = (p.horizon, p.control_horizon);
    let (nx, nu, ny) = p.sizes();
    let n = m * nu + (l - 1) * nx;
    let ui = |k: usize| k.min(m - 1) * nu; // column of u_eff(k)
    let xi = |k: usize| m * nu + (k - 1) * nx; // column of x_k, k >= 1
    let mat = |v: &Vec<DMatrix<f64>>, k: usize| v[k.min(v.len() - 1)].clone();
    let w = &p.weights;
    let mut h = DMatrix::zeros(n, n);
    let mut f = DVector::zeros(n);
    // Output maps y_k = Y_k v + y0_k.
    let mut ymaps = Vec::new();
    for k in 0..l {
        let (c, d) = (mat(&p.c, k), mat(&p.d, k));
        let mut y = DMatrix::zeros(ny, n);
        let mut y0 = DVector::from_column_slice(&s.offset[k * ny..(k + 1) * ny]);
        y.view_mut((0, ui(k)), (ny, nu)).copy_from(&d);
        if k == 0 {
            y0 += &c * DVector::from_column_slice(&s.x0);
        } else {
            y.view_mut((0, xi(k)), (ny, nx)).copy_from(&c);
        }
        let q = if k + 1 == l {
            w.q_terminal.clone().unwrap_or(w.q.clone())
        } else {
            w.q.clone()
        };
        let rk = y0.clone() - DVector::from_column_slice(&s.r[k * ny..(k + 1) * ny]);
        h += y.transpose() * &q * &y;
        f += y.transpose() * &q * rk;
        ymaps.push((y, y0));
    }
    for k in 0..m {
        let mut r = w.r.clone();
        if w.scale_held_control && l > m && k + 1 == m {
            r *= (l - m + 1) as f64;
        }
        let mut v = h.view_mut((k * nu, k * nu), (nu, nu));
        v += &r;
        if let Some(sw) = &w.s {
            // du_k = u_k - u_{k-1}.
            let mut e = DMatrix::zeros(nu, n);
            e.view_mut((0, k * nu), (nu, nu)).fill_with_identity();
            if k > 0 {
                let mut v = e.view_mut((0, (k - 1) * nu), (nu, nu));
                v -= DMatrix::identity(nu, nu);
                h += e.transpose() * sw * &e;
            } else {
                h += e.transpose() * sw * &e;
                f -= e.transpose() * sw * DVector::from_column_slice(&s.u_prev);
            }
        }
    }
    let b = &p.bounds;
    let (u_lo, u_hi) = (
        expand(&b.u_min, nu, m, f64::NEG_INFINITY),
        expand(&b.u_max, nu, m, f64::INFINITY),
    );
    let (du_lo, du_hi) = (
        expand(&b.du_min, nu, m, f64::NEG_INFINITY),
        expand(&b.du_max, nu, m, f64::INFINITY),
    );
    let (y_lo, y_hi) = (
        expand(&b.y_min, ny, l, f64::NEG_INFINITY),
        expand(&b.y_max, ny, l, f64::INFINITY),
    );
    let mut rows: Vec<(DVector<f64>, f64, f64)> = Vec::new();
    // Dynamics.
    for k in 0..l - 1 {
        let (a, bm) = (mat(&p.a, k), mat(&p.b, k));
        let ck = DVector::from_column_slice(&s.affine[k * nx..(k + 1) * nx]);
        let mut rhs = ck;
        if k == 0 {
            rhs += &a * DVector::from_column_slice(&s.x0);
        }
        for i in 0..nx {
            let mut row = DVector::zeros(n);
            row[xi(k + 1) + i] = 1.0;
            for j in 0..nu {
                row[ui(k) + j] -= bm[(i, j)];
            }
            if k > 0 {
                for j in 0..nx {
                    row[xi(k) + j] -= a[(i, j)];
                }
            }
            rows.push((row, rhs[i], rhs[i]));
        }
    }
    for k in 0..m {
        for j in 0..nu {
            let (lo, hi) = (du_lo[k * nu + j], du_hi[k * nu + j]);
            if lo.is_finite() || hi.is_finite() {
                let mut row = DVector::zeros(n);
                row[k * nu + j] = 1.0;
                let (mut lo, mut hi) = (lo, hi);
                if k > 0 {
                    row[(k - 1) * nu + j] = -1.0;
                } else {
                    lo += s.u_prev[j];
                    hi += s.u_prev[j];
                }
                rows.push((row, lo, hi));
            }
        }
    }
    for (k, (y, y0)) in ymaps.iter().enumerate() {
        for j in 0..ny {
            let (lo, hi) = (y_lo[k * ny + j], y_hi[k * ny + j]);
            if (lo.is_finite() || hi.is_finite()) && y.row(j).iter().any(|&v| v != 0.0) {
                rows.push((y.row(j).transpose(), lo - y0[j], hi - y0[j]));
            }
        }
    }
    let mut a = DMatrix::zeros(rows.len(), n);
    let mut bl = DVector::zeros(rows.len());
    let mut bu = DVector::zeros(rows.len());
    for (i, (row, lo, hi)) in rows.into_iter().enumerate() {
        a.row_mut(i).copy_from(&row.transpose());
        bl[i] = lo;
        bu[i] = hi;
    }
    let mut lb = DVector::from_element(n, f64::NEG_INFINITY);
    let mut ub = DVector::from_element(n, f64::INFINITY);
    for i in 0..m * nu {
        lb[i] = u_lo[i];
        ub[i] = u_hi[i];
    }
    QpProblem {
        h: (&h + h.transpose()) * 0.5,
        f,
        a,
        bl,
        bu,
        lb,
        ub,
    }
}

/// The stagewise solver's multipliers in the order of [`sparse_qp`]:
/// bounds on `u` (n entries, zero on states), then rows.
fn sparse_multipliers(p: &StagewiseProblem, s: &StagewiseSolver, qp: &QpProblem) -> Vec<f64> {
    let (l, m) = (p.horizon, p.control_horizon);
    let (_, nu, ny) = p.sizes();
    let n = qp.n();
    let mut y = vec![0.0; n];
    let mut buf = vec![0.0; nu.max(ny)];
    for k in 0..m {
        s.input_multipliers(k, &mut buf[..nu]);
        y[k * nu..(k + 1) * nu].copy_from_slice(&buf[..nu]);
    }
    for k in 0..l - 1 {
        y.extend(s.dynamics_multipliers(k).iter().map(|v| -v));
    }
    let b = &p.bounds;
    let (du_lo, du_hi) = (
        expand(&b.du_min, nu, m, f64::NEG_INFINITY),
        expand(&b.du_max, nu, m, f64::INFINITY),
    );
    for k in 0..m {
        s.move_multipliers(k, &mut buf[..nu]);
        for j in 0..nu {
            if du_lo[k * nu + j].is_finite() || du_hi[k * nu + j].is_finite() {
                y.push(buf[j]);
            }
        }
    }
    let (y_lo, y_hi) = (
        expand(&b.y_min, ny, l, f64::NEG_INFINITY),
        expand(&b.y_max, ny, l, f64::INFINITY),
    );
    for k in 0..l {
        s.output_multipliers(k, &mut buf[..ny]);
        let d = &p.d[k.min(p.d.len() - 1)];
        for j in 0..ny {
            let bounded = y_lo[k * ny + j].is_finite() || y_hi[k * ny + j].is_finite();
            let moves = k > 0 || d.row(j).iter().any(|&v| v != 0.0);
            if bounded && moves {
                y.push(buf[j]);
            }
        }
    }
    assert_eq!(y.len(), n + qp.m(), "multiplier count");
    y
}

fn clarabel(p: &QpProblem) -> (QpStatus, Vec<f64>, f64) {
    let mut s = ClarabelSolver::new(
        p,
        ClarabelSettings {
            tol: 1e-10,
            max_iter: 500,
            verbose: false,
        },
    )
    .unwrap();
    let info = s.solve();
    (info.status, s.solution().to_vec(), info.objective)
}

fn uni(r: &mut ChaCha8Rng, a: f64) -> f64 {
    r.random_range(-a..a)
}

fn rand_mat(r: &mut ChaCha8Rng, rows: usize, cols: usize, a: f64) -> DMatrix<f64> {
    DMatrix::from_fn(rows, cols, |_, _| uni(r, a))
}

/// A random time-varying problem with limits around a feasible trajectory
/// (so the hard problem is feasible) and a reference that pulls against them.
fn random_problem(seed: u64) -> (StagewiseProblem, Step) {
    let mut r = ChaCha8Rng::seed_from_u64(seed);
    let nx = r.random_range(2..=5);
    let nu = r.random_range(1..=3);
    let ny = r.random_range(1..=4);
    let l = r.random_range(3..=25);
    let m = if seed % 3 == 0 {
        l
    } else {
        r.random_range(1..=l)
    };
    let varying = seed % 2 == 0;
    let na = if varying { l - 1 } else { 1 };
    let mut a = Vec::new();
    let mut b = Vec::new();
    for _ in 0..na {
        // Spectral radius around 1 (some unstable): 0.6 I + noise.
        let mut am = rand_mat(&mut r, nx, nx, 0.5);
        for i in 0..nx {
            am[(i, i)] += 0.6;
        }
        a.push(am);
        b.push(rand_mat(&mut r, nx, nu, 1.0));
    }
    let c = vec![rand_mat(&mut r, ny, nx, 1.0)];
    let d = if seed % 4 == 1 {
        vec![rand_mat(&mut r, ny, nu, 0.3)]
    } else {
        vec![DMatrix::zeros(ny, nu)]
    };
    let qd: Vec<f64> = (0..ny).map(|_| r.random_range(0.1..3.0)).collect();
    let rd: Vec<f64> = (0..nu).map(|_| r.random_range(0.01..1.0)).collect();
    let mut weights = Weights::diagonal(&qd, &rd);
    if seed % 5 != 0 {
        let sd: Vec<f64> = (0..nu).map(|_| r.random_range(0.0..1.0)).collect();
        weights = weights.with_move_penalty(&sd);
    }
    if seed % 7 == 2 {
        weights.q_terminal = Some(DMatrix::from_diagonal(&DVector::from_fn(ny, |_, _| {
            r.random_range(1.0..10.0)
        })));
    }
    weights.scale_held_control = seed % 6 == 4;
    let x0: Vec<f64> = (0..nx).map(|_| uni(&mut r, 1.0)).collect();
    let u_prev: Vec<f64> = (0..nu).map(|_| uni(&mut r, 0.5)).collect();
    let affine: Vec<f64> = (0..(l - 1) * nx).map(|_| uni(&mut r, 0.1)).collect();
    let offset: Vec<f64> = (0..l * ny).map(|_| uni(&mut r, 0.1)).collect();
    // A feasible trajectory.
    let uf: Vec<f64> = (0..m * nu).map(|_| uni(&mut r, 0.5)).collect();
    let mut x = DVector::from_column_slice(&x0);
    let mut yf = vec![0.0; l * ny];
    for k in 0..l {
        let ku = k.min(m - 1) * nu;
        let u = DVector::from_column_slice(&uf[ku..ku + nu]);
        let y = &c[0] * &x + &d[0] * &u;
        for j in 0..ny {
            yf[k * ny + j] = y[j] + offset[k * ny + j];
        }
        if k + 1 < l {
            let ka = k.min(na - 1);
            x = &a[ka] * &x
                + &b[ka] * &u
                + DVector::from_column_slice(&affine[k * nx..(k + 1) * nx]);
        }
    }
    let margin = 0.2;
    let mut bounds = StageBounds {
        u_min: uf.iter().map(|v| v - margin).collect(),
        u_max: uf.iter().map(|v| v + margin).collect(),
        ..Default::default()
    };
    if seed % 2 == 1 {
        // Move limits around the feasible moves.
        let mut lo = vec![0.0; m * nu];
        let mut hi = vec![0.0; m * nu];
        for k in 0..m {
            for j in 0..nu {
                let prev = if k == 0 {
                    u_prev[j]
                } else {
                    uf[(k - 1) * nu + j]
                };
                let mv = uf[k * nu + j] - prev;
                lo[k * nu + j] = mv - 0.3;
                hi[k * nu + j] = mv + 0.3;
            }
        }
        bounds.du_min = lo;
        bounds.du_max = hi;
    }
    // Output limits on output 0 only, some stages unbounded.
    let mut y_lo = vec![f64::NEG_INFINITY; l * ny];
    let mut y_hi = vec![f64::INFINITY; l * ny];
    for k in 0..l {
        if k % 3 != 1 {
            y_lo[k * ny] = yf[k * ny] - 0.5;
            y_hi[k * ny] = yf[k * ny] + 0.5;
        }
    }
    bounds.y_min = y_lo;
    bounds.y_max = y_hi;
    let rref: Vec<f64> = (0..l * ny).map(|_| uni(&mut r, 3.0)).collect();
    let p = StagewiseProblem {
        horizon: l,
        control_horizon: m,
        a,
        b,
        c,
        d,
        weights,
        bounds,
        soft_outputs: None,
    };
    let s = Step {
        x0,
        u_prev,
        r: rref,
        affine,
        offset,
    };
    (p, s)
}

fn load(solver: &mut StagewiseSolver, s: &Step) {
    solver.set_initial(&s.x0, &s.u_prev).unwrap();
    solver.set_reference(&s.r).unwrap();
    solver.set_affine(&s.affine).unwrap();
    solver.set_output_offset(&s.offset).unwrap();
}

fn tight() -> RiccatiSettings {
    RiccatiSettings {
        tol: 1e-10,
        ..Default::default()
    }
}

fn max_diff(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max)
}

#[test]
fn random_problems_match_clarabel_on_the_sparse_qp() {
    let mut active_total = 0;
    for seed in 0..60u64 {
        let (p, s) = random_problem(seed);
        let m = p.control_horizon;
        let (nx, nu, _) = p.sizes();
        let qp = sparse_qp(&p, &s);
        let (st, x_ref, obj_ref) = clarabel(&qp);
        assert_eq!(st, QpStatus::Solved, "seed {seed}: clarabel");
        let mut solver = StagewiseSolver::new(&p, tight()).unwrap();
        load(&mut solver, &s);
        let info = solver.solve();
        assert_eq!(info.status, QpStatus::Solved, "seed {seed}: {info:?}");
        // 1e-7: both solvers at 1e-10..1e-11 tolerances; the QPs have
        // condition numbers up to ~1e4 (unstable A over 25 steps), so the
        // primal agrees to about tol * cond.
        let du = max_diff(solver.inputs(), &x_ref[..m * nu]);
        assert!(du < 1e-7, "seed {seed}: inputs differ by {du}");
        let dx = max_diff(&solver.states()[nx..], &x_ref[m * nu..]);
        let scale = 1.0 + x_ref.iter().fold(0.0f64, |a, v| a.max(v.abs()));
        assert!(dx < 1e-7 * scale, "seed {seed}: states differ by {dx}");
        // The objectives differ by the constant terms of the sparse QP only
        // when both are the same QP; compare the QP objective directly.
        let v: Vec<f64> = solver
            .inputs()
            .iter()
            .chain(&solver.states()[nx..])
            .copied()
            .collect();
        let vv = DVector::from_column_slice(&v);
        let obj = 0.5 * vv.dot(&(&qp.h * &vv)) + qp.f.dot(&vv);
        assert!(
            (obj - obj_ref).abs() < 1e-7 * (1.0 + obj_ref.abs()),
            "seed {seed}: objective {obj} vs {obj_ref}"
        );
        // KKT residuals of the stagewise primal-dual pair on the sparse QP,
        // multipliers mapped in the sparse QP's row order (dynamics rows
        // `x_{k+1} - A x_k - B u_k = .` carry -pi_k). 1e-8: the solver's
        // tolerance 1e-10 on its own (scaled) residuals, plus the mapping.
        let y = sparse_multipliers(&p, &solver, &qp);
        let kkt = kkt_residuals(&qp, &v, &y);
        assert!(kkt.max() < 1e-8, "seed {seed}: {kkt:?}");
        // Count active limits, so the test is known to exercise them.
        let ax = &qp.a * &vv;
        active_total += (0..qp.a.nrows())
            .filter(|&i| {
                qp.bl[i] != qp.bu[i]
                    && ((ax[i] - qp.bl[i]).abs() < 1e-7 || (ax[i] - qp.bu[i]).abs() < 1e-7)
            })
            .count();
        active_total += (0..m * nu)
            .filter(|&i| (vv[i] - qp.lb[i]).abs() < 1e-7 || (vv[i] - qp.ub[i]).abs() < 1e-7)
            .count();
    }
    assert!(active_total > 100, "only {active_total} active limits");
}

/// A double integrator (position and velocity measured), 0.1 s.
fn double_integrator() -> (DMatrix<f64>, DMatrix<f64>, DMatrix<f64>, DMatrix<f64>) {
    (
        nalgebra::dmatrix![1.0, 0.1; 0.0, 1.0],
        nalgebra::dmatrix![0.005; 0.1],
        DMatrix::identity(2, 2),
        DMatrix::zeros(2, 1),
    )
}

/// An unstable 3-state, 2-input plant with a direct feed-through on output 1.
fn unstable_plant() -> (DMatrix<f64>, DMatrix<f64>, DMatrix<f64>, DMatrix<f64>) {
    (
        nalgebra::dmatrix![1.1, 0.2, 0.0; 0.0, 0.95, 0.1; 0.05, 0.0, 1.02],
        nalgebra::dmatrix![0.0, 0.1; 0.1, 0.0; 0.05, 0.05],
        nalgebra::dmatrix![1.0, 0.0, 0.0; 0.0, 0.0, 1.0],
        nalgebra::dmatrix![0.0, 0.0; 0.2, 0.0],
    )
}

/// `LinearMpc` (the condensed path) and the stagewise solver on the same
/// problem over a closed-loop run: the plans agree to 1e-7.
#[allow(clippy::too_many_arguments)]
fn compare_with_dense(
    plant: (DMatrix<f64>, DMatrix<f64>, DMatrix<f64>, DMatrix<f64>),
    l: usize,
    m: usize,
    weights: Weights,
    c: Constraints,
    x0: &[f64],
    reference: &[f64],
    backend: Backend,
    tol_first: f64,
) -> (usize, usize) {
    let (a, b, cm, d) = plant;
    let model = LinearModel::discrete(a.clone(), b.clone(), cm.clone(), d.clone(), 0.1).unwrap();
    let mut settings = LinearMpcSettings::new(l, weights.clone());
    settings.control_horizon = m;
    settings.constraints = Some(Constraints {
        backend,
        ..c.clone()
    });
    let mut dense = LinearMpc::new(model, settings).unwrap();
    let mut p = StagewiseProblem::lti(a.clone(), b.clone(), cm, d, l, weights);
    p.control_horizon = m;
    p.bounds = StageBounds {
        u_min: c.u_min.clone(),
        u_max: c.u_max.clone(),
        du_min: c.du_min.clone(),
        du_max: c.du_max.clone(),
        y_min: c.y_min.clone(),
        y_max: c.y_max.clone(),
    };
    p.soft_outputs = c.soft_outputs;
    let mut sw = StagewiseSolver::new(&p, tight()).unwrap();
    let nu = b.ncols();
    let mut x = DVector::from_column_slice(x0);
    let mut u_prev = vec![0.0; nu];
    let (mut relaxed, mut active) = (0, 0);
    for step in 0..20 {
        let out = dense.control(0.0, x.as_slice(), reference, &[]).unwrap();
        let plan = out.plan.to_vec();
        let dense_status = out.stats.status;
        let dense_relaxed = out.stats.relaxed;
        sw.set_initial(x.as_slice(), &u_prev).unwrap();
        sw.set_reference(reference).unwrap();
        sw.shift_warm_start(1);
        let info = sw.solve();
        assert_eq!(info.status, QpStatus::Solved, "step {step}: {info:?}");
        assert_eq!(dense_status, QpStatus::Solved, "step {step}: dense");
        assert_eq!(info.softened, dense_relaxed > 0 || info.softened);
        let scale = 1.0 + plan.iter().fold(0.0f64, |s, v| s.max(v.abs()));
        // The applied control to 1e-7 (relative to the plan's size): two
        // different solvers at 1e-10. The rest of the plan to 1e-6: a limit
        // that is only just active (multiplier ~ 0) is approached by an
        // interior-point method as sqrt(mu), not mu, and such limits occur
        // in the plan's middle (seen: 3.6e-7 at u = 1 with the soft penalty).
        let d0 = max_diff(&plan[..nu], &sw.inputs()[..nu]);
        assert!(d0 < tol_first * scale, "step {step}: first controls differ by {d0}: {info:?} dense relaxed {dense_relaxed} x {x:?} {plan:?} vs {:?}", sw.inputs());
        let dd = max_diff(&plan, sw.inputs());
        assert!(
            dd < 1e-6 * scale,
            "step {step}: plans differ by {dd}: {plan:?} vs {:?}",
            sw.inputs()
        );
        relaxed += info.relaxed;
        active += plan
            .iter()
            .enumerate()
            .filter(|(i, v)| {
                let j = i % nu;
                c.u_max.get(j).is_some_and(|h| (*v - h).abs() < 1e-7)
                    || c.u_min.get(j).is_some_and(|h| (*v - h).abs() < 1e-7)
            })
            .count();
        let u = DVector::from_column_slice(&plan[..nu]);
        x = &a * &x + &b * &u;
        u_prev.copy_from_slice(&plan[..nu]);
        dense.set_previous_control(&u_prev).unwrap();
    }
    (relaxed, active)
}

#[test]
fn the_condensed_controller_and_the_stagewise_solver_agree() {
    let inf = f64::INFINITY;
    // The built-in dual active-set solver: exact at its solution (Clarabel
    // through `LinearMpc` runs at its default tolerance 1e-8, too loose for
    // a 1e-7 comparison of plans; it is the reference on the sparse QP above).
    {
        let backend = Backend::Builtin;
        // Input and output limits, l = m.
        let c = Constraints {
            u_min: vec![-0.5],
            u_max: vec![0.5],
            y_min: vec![-0.1, -inf],
            y_max: vec![1.5, 0.6],
            ..Default::default()
        };
        let (_, active) = compare_with_dense(
            double_integrator(),
            30,
            30,
            Weights::diagonal(&[1.0, 0.5], &[0.2]),
            c,
            &[1.0, 0.0],
            &[0.0, 0.0],
            backend,
            1e-7,
        );
        assert!(active > 0, "the input limit should bind");
        // Move blocking m < l, move penalty and limits, terminal weight,
        // held-control scaling, on an unstable plant with feed-through.
        let mut w = Weights::diagonal(&[2.0, 1.0], &[0.1, 0.3]).with_move_penalty(&[0.5, 0.2]);
        w.q_terminal = Some(DMatrix::from_diagonal(&DVector::from_vec(vec![5.0, 3.0])));
        w.scale_held_control = true;
        let c = Constraints {
            u_min: vec![-1.0, -0.8],
            u_max: vec![1.0, 0.8],
            du_min: vec![-0.3, -inf],
            du_max: vec![0.3, 0.25],
            y_min: vec![-inf, -0.4],
            y_max: vec![2.0, inf],
            ..Default::default()
        };
        compare_with_dense(
            unstable_plant(),
            40,
            12,
            w,
            c,
            &[0.5, -0.3, 0.2],
            &[1.0, 0.5],
            backend,
            1e-7,
        );
    }
}

#[test]
fn infeasible_hard_limits_are_a_status_and_soft_limits_match_the_dense_solver() {
    // From x = [2, 0] the position cannot be back below 1 one step later
    // with |u| <= 1: the hard problem is infeasible.
    let (a, b, c, d) = double_integrator();
    let mut p = StagewiseProblem::lti(a, b, c, d, 20, Weights::diagonal(&[1.0, 0.1], &[0.1]));
    p.bounds = StageBounds {
        u_min: vec![-1.0],
        u_max: vec![1.0],
        y_min: vec![-1.0, f64::NEG_INFINITY],
        y_max: vec![1.0, f64::INFINITY],
        ..Default::default()
    };
    let mut hard = StagewiseSolver::new(&p, tight()).unwrap();
    hard.set_initial(&[2.0, 0.0], &[0.0]).unwrap();
    hard.set_reference(&[0.0, 0.0]).unwrap();
    let info = hard.solve();
    assert_eq!(info.status, QpStatus::Infeasible, "{info:?}");
    // Soft: the same problem as the dense soft fallback, to 1e-7.
    let inf = f64::INFINITY;
    for penalty in [
        SoftPenalty::default(),
        SoftPenalty {
            l1: 2.0,
            quadratic: 10.0,
        },
    ] {
        {
            let backend = Backend::Builtin;
            let cons = Constraints {
                u_min: vec![-1.0],
                u_max: vec![1.0],
                y_min: vec![-1.0, -inf],
                y_max: vec![1.0, inf],
                soft_outputs: Some(penalty),
                ..Default::default()
            };
            let (relaxed, _) = compare_with_dense(
                double_integrator(),
                20,
                20,
                Weights::diagonal(&[1.0, 0.1], &[0.1]),
                cons,
                &[2.0, 0.0],
                &[0.0, 0.0],
                backend,
                // 1e-6: in step 19 the first control sits on its limit with
                // a multiplier of ~0 (a degenerate active limit), which the
                // interior point approaches as sqrt(mu): 7e-7 from the limit.
                1e-6,
            );
            assert!(relaxed > 0, "the position limit should be relaxed");
        }
    }
}

/// `recede_plants::pendulum::Pendulum::new(Default::default())
/// .linear_upright().zoh(0.1)` (column-major; recede-plants depends on
/// recede, so the values are written out). Open-loop unstable (upright).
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

#[test]
fn the_unstable_pendulum_solves_at_l_320_without_prestabilisation() {
    // The plain condensed QP is rank-deficient in double precision from
    // l = 160 (ARCHITECTURE.md); the stagewise one is not condensed at all.
    // |x| <= 6 ft, from 30 deg; checked against Clarabel on the sparse QP
    // (1596 variables) for the first step, then a closed loop of 30 steps.
    let inf = f64::INFINITY;
    let l = 320;
    let a = DMatrix::from_column_slice(4, 4, &PEND_A);
    let b = DMatrix::from_column_slice(4, 1, &PEND_B);
    let mut p = StagewiseProblem::lti(
        a.clone(),
        b.clone(),
        DMatrix::identity(4, 4),
        DMatrix::zeros(4, 1),
        l,
        Weights::diagonal(&[1.0; 4], &[1.0]),
    );
    p.bounds = StageBounds {
        y_min: vec![-6.0, -inf, -inf, -inf],
        y_max: vec![6.0, inf, inf, inf],
        ..Default::default()
    };
    let x0 = vec![0.0, 0.0, 30f64.to_radians(), 0.0];
    let step = Step {
        x0: x0.clone(),
        u_prev: vec![0.0],
        r: vec![0.0; 4 * l],
        affine: vec![0.0; 4 * (l - 1)],
        offset: vec![0.0; 4 * l],
    };
    let mut s = StagewiseSolver::new(&p, tight()).unwrap();
    load(&mut s, &step);
    let info = s.solve();
    assert_eq!(info.status, QpStatus::Solved, "{info:?}");
    let (st, x_ref, _) = clarabel(&sparse_qp(&p, &step));
    assert_eq!(st, QpStatus::Solved);
    let scale = 1.0 + x_ref[..l].iter().fold(0.0f64, |m, v| m.max(v.abs()));
    let d = max_diff(s.inputs(), &x_ref[..l]);
    // 1e-7 relative: Clarabel at 1e-10 on a QP whose states grow like
    // 1.2^k in the open loop (the sparse form is well posed regardless).
    assert!(d < 1e-7 * scale, "inputs differ by {d}");
    // The limit binds: the cart has to move to catch the pendulum.
    let xmax = s
        .states()
        .iter()
        .step_by(4)
        .fold(0.0f64, |m, v| m.max(v.abs()));
    assert!(xmax > 6.0 - 1e-6, "position limit not reached: {xmax}");
    let mut x = DVector::from_column_slice(&x0);
    let mut u_prev = [0.0];
    for k in 0..30 {
        let u0 = s.inputs()[0];
        x = &a * &x + &b * DVector::from_element(1, u0);
        u_prev[0] = u0;
        s.set_initial(x.as_slice(), &u_prev).unwrap();
        s.shift_warm_start(1);
        let info = s.solve();
        assert_eq!(info.status, QpStatus::Solved, "step {k}: {info:?}");
        assert!(s.states().iter().step_by(4).all(|v| v.abs() <= 6.0 + 1e-6));
    }
    assert!(
        x[2].abs() < 30f64.to_radians(),
        "the pendulum is caught: {x:?}"
    );
}

/// The cold start scaled to the row width and the small soft slack start
/// (issue 15) change the path of the interior point, not its solution: on
/// the random problems, hard and with soft output limits, every start
/// reaches the same solution.
#[test]
fn the_scaled_start_reaches_the_plain_starts_solution() {
    // The soft start 0.1 alone, and with the start scaled to the row width.
    let soft01 = RiccatiSettings {
        tol: 1e-10,
        soft_init: Some(0.1),
        ..Default::default()
    };
    let scaled = RiccatiSettings {
        tol: 1e-10,
        init_range: Some(0.1),
        soft_init: Some(0.1),
        ..Default::default()
    };
    let plain = RiccatiSettings {
        tol: 1e-10,
        init_range: None,
        soft_init: None,
        ..Default::default()
    };
    let mut its = [0usize; 3];
    for seed in 0..60u64 {
        let (mut p, s) = random_problem(seed);
        for (soft, new) in [
            (false, soft01),
            (true, soft01),
            (false, scaled),
            (true, scaled),
        ] {
            p.soft_outputs = soft.then(SoftPenalty::default);
            let mut a = StagewiseSolver::new(&p, new).unwrap();
            let mut b = StagewiseSolver::new(&p, plain).unwrap();
            load(&mut a, &s);
            load(&mut b, &s);
            let (ia, ib) = (a.solve(), b.solve());
            assert_eq!(
                ia.status, ib.status,
                "seed {seed} soft {soft}: {ia:?} {ib:?}"
            );
            if !ia.status.is_solved() {
                continue;
            }
            its[if new == scaled { 1 } else { 0 }] += ia.iterations;
            its[2] += ib.iterations;
            // 1e-7 as against Clarabel: both at 1e-10 on QPs of condition
            // up to ~1e4.
            let scale = 1.0 + b.inputs().iter().fold(0.0f64, |m, v| m.max(v.abs()));
            let du = max_diff(a.inputs(), b.inputs());
            assert!(
                du < 1e-7 * scale,
                "seed {seed} soft {soft}: inputs differ by {du}"
            );
            let dx = max_diff(a.states(), b.states());
            let xs = 1.0 + b.states().iter().fold(0.0f64, |m, v| m.max(v.abs()));
            assert!(
                dx < 1e-7 * xs,
                "seed {seed} soft {soft}: states differ by {dx}"
            );
            let dobj = (ia.objective - ib.objective).abs();
            assert!(
                dobj < 1e-8 * (1.0 + ib.objective.abs()),
                "seed {seed} soft {soft}: objective {} vs {}",
                ia.objective,
                ib.objective
            );
        }
    }
    eprintln!(
        "iterations: soft start 0.1 {}, scaled start {}, plain start {} (twice)",
        its[0], its[1], its[2]
    );
}

#[test]
fn start_settings_are_validated() {
    for bad in [
        RiccatiSettings {
            init_range: Some(0.0),
            ..Default::default()
        },
        RiccatiSettings {
            init_range: Some(f64::NAN),
            ..Default::default()
        },
        RiccatiSettings {
            init_range: Some(f64::INFINITY),
            ..Default::default()
        },
        RiccatiSettings {
            soft_init: Some(0.0),
            ..Default::default()
        },
        RiccatiSettings {
            soft_init: Some(f64::INFINITY),
            ..Default::default()
        },
        RiccatiSettings {
            cond_block: 0,
            ..Default::default()
        },
        RiccatiSettings {
            cond_block: recede::qp::stagewise::MAX_COND_BLOCK + 1,
            ..Default::default()
        },
    ] {
        assert!(bad.validate().is_err(), "{bad:?}");
    }
    let some = RiccatiSettings {
        init_range: Some(0.1),
        ..Default::default()
    };
    assert!(some.validate().is_ok());
}

/// Partial condensing (`cond_block`, issue 15) solves the same problem:
/// on the random problems, hard and with soft output limits, blocks of 2,
/// 3, 4 and 7 stages (dividing the horizon evenly or not) give the plain
/// solve's status, inputs, states and objective (both at tol 1e-10, each
/// within 1e-7 relative of the solution as against Clarabel on QPs of
/// condition up to ~1e4, so 2e-7 between them), and the
/// multipliers expanded from the block problem satisfy the KKT conditions
/// of the independently written sparse QP.
#[test]
fn partial_condensing_gives_the_plain_solution() {
    let plain = RiccatiSettings {
        tol: 1e-10,
        ..Default::default()
    };
    let mut its = [0usize; 2];
    let rel = |a: &[f64], b: &[f64]| {
        let scale = 1.0 + b.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        max_diff(a, b) / scale
    };
    for seed in 0..60u64 {
        let (mut p, s) = random_problem(seed);
        let (nx, _, _) = p.sizes();
        for soft in [false, true] {
            p.soft_outputs = soft.then(SoftPenalty::default);
            let mut b = StagewiseSolver::new(&p, plain).unwrap();
            load(&mut b, &s);
            let ib = b.solve();
            for block in [2usize, 3, 4, 7] {
                let blocked = RiccatiSettings {
                    cond_block: block,
                    ..plain
                };
                let mut a = StagewiseSolver::new(&p, blocked).unwrap();
                load(&mut a, &s);
                let ia = a.solve();
                let what = format!("seed {seed} soft {soft} block {block}");
                assert_eq!(ia.status, ib.status, "{what}: {ia:?} {ib:?}");
                if !ia.status.is_solved() {
                    continue;
                }
                its[0] += ia.iterations;
                its[1] += ib.iterations;
                let du = rel(a.inputs(), b.inputs());
                assert!(du < 2e-7, "{what}: inputs differ by {du}");
                let dx = rel(a.states(), b.states());
                assert!(dx < 2e-7, "{what}: states differ by {dx}");
                let dobj = (ia.objective - ib.objective).abs();
                assert!(
                    dobj < 1e-8 * (1.0 + ib.objective.abs()),
                    "{what}: objective {} vs {}",
                    ia.objective,
                    ib.objective
                );
                if !soft {
                    // The multipliers, expanded from the block problem:
                    // the KKT residuals of the primal-dual pair on the
                    // sparse QP, as for the plain solve against Clarabel
                    // (1e-8; multipliers of degenerate rows are not
                    // unique, so they are not compared entry by entry).
                    let qp = sparse_qp(&p, &s);
                    let v: Vec<f64> = a
                        .inputs()
                        .iter()
                        .chain(&a.states()[nx..])
                        .copied()
                        .collect();
                    let y = sparse_multipliers(&p, &a, &qp);
                    let kkt = kkt_residuals(&qp, &v, &y);
                    assert!(kkt.max() < 1e-8, "{what}: {kkt:?}");
                }
            }
        }
    }
    eprintln!(
        "iterations: blocked {} against plain {} (4 block sizes)",
        its[0], its[1]
    );
}
