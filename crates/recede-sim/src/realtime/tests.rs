use super::*;

#[test]
fn percentiles_by_nearest_rank() {
    let v: Vec<f64> = (1..=1000).map(f64::from).collect();
    let s = Stats::of(&v);
    assert_eq!((s.p50, s.p99, s.p999, s.max), (500.0, 990.0, 999.0, 1000.0));
    let s = Stats::of(&[f64::NAN, 2.0]);
    assert_eq!((s.n, s.max), (1, 2.0));
}
