//! `bench qp --solutions` never presents an infeasible QP as a solution:
//! the built-in result of each QP of a sequence carries its status, and
//! the vector only when the QP was solved (issue 11).
#![allow(clippy::unwrap_used)] // test code: a failed unwrap is a failed test

use recede::qp::{Backend, QpStatus};
use recede_sim::bench::bench_qp;
use recede_sim::qpseq::{MatrixJson, QpJson, QpSequence, FORMAT};

#[test]
fn an_infeasible_qp_has_its_status_and_no_vector() {
    // min 1/2 |x|^2 with the row x1 + x2 and the bounds x <= 1.
    let qp = |lower: f64| QpJson {
        f: vec![0.0, 0.0],
        a_lower: vec![Some(lower)],
        a_upper: vec![None],
        lb: vec![None, None],
        ub: vec![Some(1.0), Some(1.0)],
    };
    let seq = QpSequence {
        format: FORMAT.into(),
        h: MatrixJson {
            rows: 2,
            cols: 2,
            data: vec![1.0, 0.0, 0.0, 1.0],
        },
        a: MatrixJson {
            rows: 1,
            cols: 2,
            data: vec![1.0, 1.0],
        },
        // feasible; infeasible (x1 + x2 >= 3 but each <= 1); feasible again
        // (the solver recovers from the infeasible one's working set).
        qps: vec![qp(1.0), qp(3.0), qp(1.5)],
    };
    seq.check().unwrap();
    let report = bench_qp(&seq, &[Backend::Builtin], 1, None).unwrap();
    let r = &report.builtin_solutions;
    assert_eq!(r.len(), 3);
    assert_eq!(r[1].status, QpStatus::Infeasible);
    assert!(r[1].x.is_none(), "an infeasible QP was given a vector");
    // Analytic minimisers: the projection of 0 onto x1 + x2 >= c is
    // (c/2, c/2); 1e-9 is far above the active-set solver's round-off on a
    // 2-variable problem and far below any wrong active set (0.25 away).
    for (k, c) in [(0, 1.0), (2, 1.5)] {
        assert_eq!(r[k].status, QpStatus::Solved);
        let x = r[k].x.as_ref().unwrap();
        for xi in x {
            assert!((xi - c / 2.0).abs() < 1e-9, "QP {k}: {x:?}");
        }
    }
    // As written by the CLI: a null vector beside a non-solved status.
    let json = serde_json::to_value(r).unwrap();
    assert!(json[1]["x"].is_null());
    assert!(!json[1]["status"].is_null());
}
