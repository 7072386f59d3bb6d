//! Kalman filters against independent computations:
//!
//! - the steady-state gains `P`, `M`, `L`, `Z` equal scipy's
//!   `solve_discrete_are` (cross-checked in the script against
//!   python-control's `dlqe`) for a plant, the plant with an integrating
//!   input disturbance and with output disturbances, to 1e-9
//!   (script: `tests/reference/kalman_dlqe.py`);
//! - the time-varying filter converges to the steady-state gain;
//! - the EKF on a linear model equals the linear Kalman filter of the
//!   integrator's discrete map;
//! - with a disturbance model the estimate of a constant disturbance is exact
//!   in steady state;
//! - bad covariances are typed errors.
#![allow(clippy::unwrap_used)] // test code: a failed unwrap is a failed test

use nalgebra::{dmatrix, DMatrix};
use recede::estimate::{
    DisturbanceModel, EkfSettings, Estimator, ExtendedKalman, KalmanFilter, KalmanGain, Noise,
    TimeVaryingKalman,
};
use recede::integrate::IntegratorKind;
use recede::{Dynamics, LinearModel, MpcError};

// Values printed by tests/reference/kalman_dlqe.py (numpy 2, scipy 1.17.1,
// python-control 0.10.2).
// PLANT
const PLANT_P: &[&[f64]] = &[
    &[
        0.019595412146171512,
        0.014481205645758354,
        0.010788200073991543,
    ],
    &[
        0.014481205645758354,
        0.08355773937471878,
        0.02182715254694924,
    ],
    &[
        0.010788200073991543,
        0.02182715254694924,
        0.015790013652958776,
    ],
];
const PLANT_M: &[&[f64]] = &[
    &[0.6289713502274561, 0.07669146575604377],
    &[0.26700605304478736, 0.5144626626350425],
    &[0.20563542042334498, 0.3677089056711691],
];
const PLANT_L: &[&[f64]] = &[
    &[0.7311485175592296, 0.13734070791027328],
    &[0.24277072492350965, 0.521675846782605],
    &[0.1850718783810105, 0.3309380151040522],
];
const PLANT_Z: &[&[f64]] = &[
    &[
        0.006443096433786651,
        0.0036989858557179606,
        0.002791772015575789,
    ],
    &[
        0.003698985855717961,
        0.0684619147948702,
        0.010823265358790428,
    ],
    &[
        0.002791772015575788,
        0.010823265358790427,
        0.007765448954270073,
    ],
];
// INPUT
const INPUT_P: &[&[f64]] = &[
    &[
        0.01978568101667558,
        0.015082163841965705,
        0.010343035472920243,
        -0.0016020394176246462,
    ],
    &[
        0.015082163841965705,
        0.08556716265303674,
        0.020562528791741648,
        -0.004320974852280994,
    ],
    &[
        0.010343035472920243,
        0.020562528791741648,
        0.017014624998632617,
        0.004735293519380835,
    ],
    &[
        -0.0016020394176246462,
        -0.004320974852280994,
        0.004735293519380835,
        0.0201177686821958,
    ],
];
const INPUT_M: &[&[f64]] = &[
    &[0.636417138092432, 0.06720900622288824],
    &[0.32042827123282186, 0.44867322778501545],
    &[0.18189811871538078, 0.3990166067444104],
    &[-0.12392372656236958, 0.16925440883186219],
];
const INPUT_L: &[&[f64]] = &[
    &[0.7448300217868061, 0.12014140974813638],
    &[0.28457962630997874, 0.47124349720065445],
    &[0.15131593418760575, 0.3760403869531556],
    &[-0.12392372656236958, 0.16925440883186219],
];
const INPUT_Z: &[&[f64]] = &[
    &[
        0.006498589393370095,
        0.004101629167898248,
        0.002617014400642628,
        -0.0009007284479599713,
    ],
    &[
        0.004101629167898246,
        0.07150855480229246,
        0.009614321098165951,
        -0.005932235559094757,
    ],
    &[
        0.002617014400642629,
        0.009614321098165953,
        0.00834412837231897,
        0.0031372407235125046,
    ],
    &[
        -0.0009007284479599711,
        -0.005932235559094757,
        0.0031372407235125046,
        0.019117768682195797,
    ],
];
// OUTPUT
const OUTPUT_P: &[&[f64]] = &[
    &[
        0.7871358544281593,
        -0.8441171555932218,
        -0.011315255357538516,
        -0.7601151226728935,
        0.02528318378217988,
    ],
    &[
        -0.8441171555932218,
        1.094208297642036,
        0.056448213107956884,
        0.857200753958507,
        -0.04421796782095114,
    ],
    &[
        -0.011315255357538516,
        0.056448213107956884,
        0.01966258391268174,
        0.02329359366203068,
        -0.005815444949429999,
    ],
    &[
        -0.7601151226728935,
        0.857200753958507,
        0.02329359366203068,
        0.7549309543121853,
        -0.027510505447784616,
    ],
    &[
        0.02528318378217988,
        -0.04421796782095114,
        -0.005815444949429999,
        -0.027510505447784616,
        0.010354602529193834,
    ],
];
const OUTPUT_M: &[&[f64]] = &[
    &[0.8054311421854404, 0.11731513787207282],
    &[0.3307311967654896, 0.21736448269932124],
    &[0.27406430817247934, 0.27683328882440167],
    &[-0.13786700590706535, -0.06765003501904415],
    &[-0.1280794931366318, 0.1574578008050223],
];
const OUTPUT_L: &[&[f64]] = &[
    &[0.9351559989242423, 0.1531294026866537],
    &[0.30132951063519103, 0.22831383055319168],
    &[0.24665787735523143, 0.2491499599419615],
    &[-0.13786700590706535, -0.06765003501904415],
    &[-0.1280794931366318, 0.1574578008050223],
];
const OUTPUT_Z: &[&[f64]] = &[
    &[
        0.763733866138905,
        -0.8560898860805234,
        -0.02258746107621688,
        -0.7554449244413065,
        0.02654462611802922,
    ],
    &[
        -0.8560898860805233,
        1.0872227225565902,
        0.04947672674763746,
        0.8598319270135768,
        -0.04446797470012005,
    ],
    &[
        -0.022587461076216897,
        0.04947672674763748,
        0.01254639989219969,
        0.02588177073559048,
        -0.006461605499366698,
    ],
    &[
        -0.7554449244413066,
        0.859831927013577,
        0.025881770735590486,
        0.7539309543121979,
        -0.0275105054477855,
    ],
    &[
        0.02654462611802922,
        -0.04446797470012006,
        -0.006461605499366697,
        -0.027510505447785504,
        0.00935460252919388,
    ],
];

fn mat(rows: &[&[f64]]) -> DMatrix<f64> {
    DMatrix::from_fn(rows.len(), rows[0].len(), |i, j| rows[i][j])
}

/// The model of the reference script (one unstable mode, 1.082).
fn plant() -> (LinearModel, Noise) {
    let model = LinearModel::discrete(
        dmatrix![1.12, 0.1, 0.0; -0.05, 0.95, 0.1; 0.0, 0.0, 0.9],
        dmatrix![0.0; 0.05; 0.1],
        dmatrix![1.0, 0.0, 0.0; 0.0, 0.0, 1.0],
        DMatrix::zeros(2, 1),
        0.1,
    )
    .unwrap();
    let noise = Noise::new(
        dmatrix![1.0, 0.2; 0.2, 0.5],
        dmatrix![0.01, 0.002; 0.002, 0.02],
    )
    .with_input(dmatrix![0.1, 0.0; 0.0, 0.2; 0.05, 0.1]);
    (model, noise)
}

fn assert_close(what: &str, got: &DMatrix<f64>, want: &DMatrix<f64>, tol: f64) {
    assert_eq!(got.shape(), want.shape(), "{what}");
    let err = (got - want).amax();
    eprintln!("{what}: max |recede - scipy| = {err:.2e}");
    assert!(err <= tol, "{what}: {err:e} > {tol:e}\n{got}\n{want}");
}

/// Both sides solve the same DARE with backward-stable methods (recede:
/// doubling + Newton; scipy: the generalised Schur method), residuals near
/// 1e-15, on problems of moderate conditioning: they agree to round-off
/// times the condition; the issue asks for 1e-9.
const GAIN_TOL: f64 = 1e-9;

#[test]
fn steady_state_gain_equals_scipy_and_python_control() {
    let (model, noise) = plant();
    let qd = dmatrix![1e-3];
    let input = DisturbanceModel::Input.augment(&model).unwrap();
    let output = DisturbanceModel::Output.augment(&model).unwrap();
    let cases = [
        (
            "plant",
            model.clone(),
            noise.clone(),
            [PLANT_P, PLANT_M, PLANT_L, PLANT_Z],
        ),
        (
            "input disturbance",
            input.model.clone(),
            input.noise(&noise, &qd).unwrap(),
            [INPUT_P, INPUT_M, INPUT_L, INPUT_Z],
        ),
        (
            "output disturbances",
            output.model.clone(),
            output
                .noise(&noise, &(DMatrix::identity(2, 2) * 1e-3))
                .unwrap(),
            [OUTPUT_P, OUTPUT_M, OUTPUT_L, OUTPUT_Z],
        ),
    ];
    for (name, m, n, [p, gm, l, z]) in cases {
        let k = KalmanGain::new(&m, &n).unwrap();
        eprintln!("{name}: DARE residual {:.1e}", k.residual);
        assert_close(&format!("{name} P"), &k.p, &mat(p), GAIN_TOL);
        assert_close(&format!("{name} M"), &k.m, &mat(gm), GAIN_TOL);
        assert_close(&format!("{name} L"), &k.l, &mat(l), GAIN_TOL);
        assert_close(&format!("{name} Z"), &k.z, &mat(z), GAIN_TOL);
    }
}

#[test]
fn time_varying_gain_converges_to_the_steady_state_gain() {
    let (model, noise) = plant();
    let ss = KalmanGain::new(&model, &noise).unwrap();
    let mut tv = TimeVaryingKalman::new(model, &noise, DMatrix::identity(3, 3) * 10.0).unwrap();
    let mut first = f64::NAN;
    for k in 0..400 {
        tv.update(&[0.0, 0.0], &[0.0], &[]).unwrap();
        if k == 0 {
            first = (tv.gain() - &ss.m).amax();
        }
        tv.predict(&[0.0], &[]).unwrap();
    }
    let gap = (tv.gain() - &ss.m).amax();
    let p_gap = (tv.covariance() - &ss.p).amax();
    eprintln!("TV-KF gain gap: step 0 {first:.2e}, step 400 {gap:.2e}; P gap {p_gap:.2e}");
    assert!(first > 1e-2, "the test must start away from the limit");
    // The Riccati recursion converges geometrically (rate: the squared
    // spectral radius of A - L C, about 0.9 here); after 400 steps only
    // round-off is left.
    assert!(gap < 1e-12 && p_gap < 1e-12, "{gap:e} {p_gap:e}");
}

/// `xdot = Ac x + Bc u`, `y = C x`, as a nonlinear model.
struct Linear {
    a: DMatrix<f64>,
    b: DMatrix<f64>,
    c: DMatrix<f64>,
}

impl Dynamics for Linear {
    fn nx(&self) -> usize {
        self.a.nrows()
    }
    fn nu(&self) -> usize {
        self.b.ncols()
    }
    fn ny(&self) -> usize {
        self.c.nrows()
    }
    fn rhs(&self, _t: f64, x: &[f64], u: &[f64], _v: &[f64], dx: &mut [f64]) {
        for (i, d) in dx.iter_mut().enumerate() {
            *d = (0..x.len()).map(|j| self.a[(i, j)] * x[j]).sum::<f64>()
                + (0..u.len()).map(|j| self.b[(i, j)] * u[j]).sum::<f64>();
        }
    }
    fn output(&self, _t: f64, x: &[f64], _u: &[f64], _v: &[f64], y: &mut [f64]) {
        for (i, yi) in y.iter_mut().enumerate() {
            *yi = (0..x.len()).map(|j| self.c[(i, j)] * x[j]).sum();
        }
    }
}

/// The exact one-sample map of `n` steps of Euler or RK4 on a linear model
/// (analytic: the truncated exponential series), `x+ = T x + S u`.
fn integrator_map(
    kind: IntegratorKind,
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    dt: f64,
    n: usize,
) -> (DMatrix<f64>, DMatrix<f64>) {
    let nx = a.nrows();
    let h = dt / n as f64;
    let i = DMatrix::<f64>::identity(nx, nx);
    let ha = a * h;
    let (t, s) = match kind {
        IntegratorKind::Euler => (&i + &ha, b * h),
        _ => {
            let ha2 = &ha * &ha;
            let ha3 = &ha2 * &ha;
            let t = &i + &ha + &ha2 / 2.0 + &ha3 / 6.0 + &ha3 * &ha / 24.0;
            let s = (&i + &ha / 2.0 + &ha2 / 6.0 + &ha3 / 24.0) * b * h;
            (t, s)
        }
    };
    let (mut tn, mut sn) = (i.clone(), DMatrix::zeros(nx, b.ncols()));
    for _ in 0..n {
        sn = &t * sn + &s;
        tn = &t * tn;
    }
    (tn, sn)
}

#[test]
fn ekf_on_a_linear_model_equals_the_kalman_filter() {
    // A lightly damped oscillator with a slow pole; position measured.
    let a = dmatrix![0.0, 1.0, 0.0; -4.0, -0.4, 1.0; 0.0, 0.0, -0.5];
    let b = dmatrix![0.0; 0.0; 1.0];
    let c = dmatrix![1.0, 0.0, 0.0];
    let dt = 0.1;
    let noise = Noise::diagonal(&[1e-3, 1e-3, 1e-2], &[1e-2]);
    let p0 = DMatrix::identity(3, 3);
    for (kind, substeps) in [
        (IntegratorKind::Rk4, 1),
        (IntegratorKind::Rk4, 3),
        (IntegratorKind::Euler, 2),
    ] {
        let (t, s) = integrator_map(kind, &a, &b, dt, substeps);
        let model = LinearModel::discrete(t, s, c.clone(), DMatrix::zeros(1, 1), dt).unwrap();
        let mut kf = TimeVaryingKalman::new(model, &noise, p0.clone()).unwrap();
        let settings = EkfSettings {
            integrator: kind,
            substeps,
            ..EkfSettings::new(dt)
        };
        let lin = Linear {
            a: a.clone(),
            b: b.clone(),
            c: c.clone(),
        };
        let mut ekf = ExtendedKalman::new(lin, settings, &noise, p0.clone()).unwrap();
        let x0 = [0.5, -0.2, 0.1];
        kf.set_state(&x0).unwrap();
        ekf.set_state(&x0).unwrap();
        let mut worst = 0.0f64;
        for k in 0..100 {
            let u = [(0.3 * k as f64).sin()];
            let y = [(0.2 * k as f64).cos()];
            kf.update(&y, &u, &[]).unwrap();
            ekf.update(&y, &u, &[]).unwrap();
            kf.predict(&u, &[]).unwrap();
            ekf.predict(&u, &[]).unwrap();
            let dx = kf
                .state()
                .iter()
                .zip(ekf.state())
                .map(|(p, q)| (p - q).abs())
                .fold(0.0, f64::max);
            worst = worst
                .max(dx)
                .max((kf.covariance() - ekf.covariance()).amax());
        }
        eprintln!("{kind} x{substeps}: max |EKF - KF| over 100 steps = {worst:.2e}");
        // Central differences of a linear map are exact up to round-off
        // (eps / step ~ 4e-11 per Jacobian entry); the filters are stable,
        // so these errors do not grow.
        assert!(worst < 1e-9, "{kind} x{substeps}: {worst:e}");
    }
}

#[test]
fn constant_input_disturbance_is_estimated_exactly() {
    let (model, noise) = plant();
    let aug = DisturbanceModel::Input.augment(&model).unwrap();
    let n = aug.noise(&noise, &dmatrix![1e-3]).unwrap();
    let mut kf = KalmanFilter::new(aug.model.clone(), &n).unwrap();
    // The true plant: x+ = A x + B (u + d) with d = 0.3, no noise, under a
    // stabilising feedback on the estimate.
    let d = 0.3;
    let mut x = nalgebra::DVector::from_vec(vec![0.2, 0.0, -0.1]);
    let k = dmatrix![2.0, 1.0, 0.5];
    for _ in 0..600 {
        let y = &model.c * &x;
        kf.update(y.as_slice(), &[0.0], &[]).unwrap();
        let xh = nalgebra::DVector::from_column_slice(aug.plant_state(kf.state()));
        let u = -(&k * &xh)[0];
        x = &model.a * &x + &model.b * (u + d);
        kf.predict(&[u], &[]).unwrap();
    }
    let est = aug.disturbance(kf.state())[0];
    eprintln!("input disturbance estimate {est} (true {d})");
    // Detectable augmented model, exact plant: the estimation error decays
    // geometrically to round-off.
    assert!((est - d).abs() < 1e-10, "{est}");
}

#[test]
fn bad_covariances_are_typed_errors_in_every_filter() {
    let (model, noise) = plant();
    let p0 = DMatrix::identity(3, 3);
    let asym = Noise {
        process: dmatrix![1.0, 0.2; 0.0, 0.5],
        ..noise.clone()
    };
    let indefinite = Noise {
        measurement: dmatrix![0.01, 0.1; 0.1, 0.02],
        ..noise.clone()
    };
    let wrong_size = Noise {
        measurement: dmatrix![0.01],
        ..noise.clone()
    };
    let nan = Noise {
        process: dmatrix![1.0, f64::NAN; f64::NAN, 0.5],
        ..noise.clone()
    };
    let lin = || Linear {
        a: model.a.clone() - DMatrix::identity(3, 3),
        b: model.b.clone(),
        c: model.c.clone(),
    };
    for (name, n, check) in [
        ("asymmetric Qn", asym, "Qn"),
        ("indefinite Rn", indefinite, "Rn"),
        ("wrong-size Rn", wrong_size, "Rn"),
        ("NaN in Qn", nan, "Qn"),
    ] {
        let errors = [
            KalmanFilter::new(model.clone(), &n).unwrap_err(),
            TimeVaryingKalman::new(model.clone(), &n, p0.clone()).unwrap_err(),
            ExtendedKalman::new(lin(), EkfSettings::new(0.1), &n, p0.clone()).unwrap_err(),
        ];
        for e in errors {
            eprintln!("{name}: {e}");
            assert!(e.to_string().contains(check), "{name}: {e}");
            let typed = matches!(
                (name, &e),
                (
                    "asymmetric Qn" | "indefinite Rn",
                    MpcError::Covariance { .. }
                ) | ("wrong-size Rn", MpcError::Dimension { .. })
                    | ("NaN in Qn", MpcError::NonFinite { .. })
            );
            assert!(typed, "{name}: {e:?}");
        }
    }
    // A bad initial covariance.
    let e = TimeVaryingKalman::new(
        model,
        &noise,
        dmatrix![1.0, 0.0, 0.0; 0.0, -1.0, 0.0; 0.0, 0.0, 1.0],
    )
    .unwrap_err();
    assert!(
        matches!(e, MpcError::Covariance { .. }) && e.to_string().contains("P0"),
        "{e}"
    );
}

#[test]
fn undetectable_disturbance_model_is_refused_with_the_reason() {
    // A plant with an eigenvalue at exactly 1 (1.1 -> 1 and 1.05) and output
    // disturbances on both outputs.
    let model = LinearModel::discrete(
        dmatrix![1.1, 0.1, 0.0; -0.05, 0.95, 0.1; 0.0, 0.0, 0.9],
        dmatrix![0.0; 0.05; 0.1],
        dmatrix![1.0, 0.0, 0.0; 0.0, 0.0, 1.0],
        DMatrix::zeros(2, 1),
        0.1,
    )
    .unwrap();
    let e = DisturbanceModel::Output.augment(&model).unwrap_err();
    eprintln!("{e}");
    assert!(matches!(e, MpcError::NotDetectable { .. }), "{e}");
    assert!(e.to_string().contains("output disturbances"), "{e}");
    // Input disturbances on the same plant are detectable.
    DisturbanceModel::Input.augment(&model).unwrap();
}

#[test]
fn steady_state_filter_without_a_solution_is_an_error_not_a_wrong_gain() {
    let (model, noise) = plant();
    // Qd = 0: the disturbance mode at 1 is never excited, so the filter DARE
    // has no stabilising solution (the disturbance would never be learnt).
    let aug = DisturbanceModel::Input.augment(&model).unwrap();
    let e = KalmanFilter::new(
        aug.model.clone(),
        &aug.noise(&noise, &dmatrix![0.0]).unwrap(),
    )
    .unwrap_err();
    eprintln!("{e}");
    assert!(matches!(e, MpcError::Numerical { .. }), "{e}");
    // Only the stable third state measured: the unstable mode is invisible.
    let blind = model
        .clone()
        .with_output(dmatrix![0.0, 0.0, 1.0], dmatrix![0.0])
        .unwrap();
    let e = KalmanFilter::new(
        blind,
        &Noise {
            measurement: dmatrix![0.01],
            ..noise
        },
    )
    .unwrap_err();
    eprintln!("{e}");
    assert!(matches!(e, MpcError::NotDetectable { .. }), "{e}");
}
