//! Integration tests of the report writer: schema of results.json, the
//! HTML page, and merging with an existing report.
#![allow(clippy::unwrap_used)] // test code: a failed unwrap is a failed test

use std::path::PathBuf;

use recede_sim::plot::{Figure, Panel};
use recede_thesis::report::{complex_json, complexes, num, nums, write_report, Experiment, Table};
use recede_thesis::ThesisError;
use serde_json::Value;

fn fresh_dir(name: &str) -> PathBuf {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(name);
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

fn read_json(path: PathBuf) -> Value {
    let text = std::fs::read_to_string(&path).expect("read json");
    serde_json::from_str(&text).expect("parse json")
}

fn poles_experiment() -> Experiment {
    Experiment::new("table-3.1", "Closed-loop <poles> & gains")
        .summary("Poles of the loop with K0 for l = 10, m = 3 <script>.")
        .value(
            "closed_loop_poles",
            complexes(&[(-0.5, 0.8), (-0.5, -0.8), (-2.0, 0.0)]),
        )
        .value("dominant_pole", complex_json(-0.5, 0.8))
        .value("gain", nums(&[1.0, -2.5, f64::NAN]))
        .value("cost", num(f64::INFINITY))
        .value("iterations", Value::from(7))
        .thesis(
            "closed_loop_poles",
            complexes(&[(-0.5, 0.81), (-0.5, -0.81), (-2.0, 0.0)]),
        )
        .thesis("gain", nums(&[1.0, -2.5, 0.3]))
        .thesis("thesis_only", num(1.0))
        .table(Table {
            caption: "Raw".into(),
            header: vec!["a".into(), "b".into()],
            rows: vec![vec!["1".into(), "x<y".into()]],
        })
        .note("The thesis rounds to two digits.")
}

fn step_experiment() -> Experiment {
    let t: Vec<f64> = (0..50).map(|k| 0.1 * f64::from(k)).collect();
    let y: Vec<f64> = t.iter().map(|t| 1.0 - (-t).exp()).collect();
    Experiment::new("figure-3.2", "Step response")
        .value("rise_time", num(2.2))
        .figure(
            Figure::new("fig-3.2", "Step").panel(Panel::new("y", "time [s]", "y").line("y", t, y)),
        )
}

#[test]
fn results_json_has_the_documented_schema() {
    let dir = fresh_dir("report-schema");
    write_report(&dir, &[poles_experiment(), step_experiment()]).expect("write report");
    let root = read_json(dir.join("results.json"));
    let exps = root["experiments"].as_object().expect("experiments object");
    assert_eq!(root.as_object().map(|o| o.len()), Some(1));
    assert_eq!(exps.len(), 2);
    for (id, e) in exps {
        let e = e.as_object().expect("entry object");
        let mut keys: Vec<&str> = e.keys().map(String::as_str).collect();
        keys.sort_unstable();
        assert_eq!(keys, ["thesis", "title", "values"], "{id}");
        assert!(e["title"].is_string() && e["values"].is_object() && e["thesis"].is_object());
    }
    let v = &exps["table-3.1"]["values"];
    let poles = v["closed_loop_poles"].as_array().expect("poles array");
    assert!(poles.iter().all(|p| p
        .as_array()
        .is_some_and(|p| p.len() == 2 && p[0].is_number())));
    assert!(v["dominant_pole"].is_array());
    assert!(
        v["gain"][0].is_number() && v["gain"][2].is_null(),
        "NaN must be null"
    );
    assert!(v["cost"].is_null(), "inf must be null");
    assert_eq!(v["iterations"], Value::from(7));
    assert_eq!(
        exps["figure-3.2"]["values"]["rise_time"].as_f64(),
        Some(2.2)
    );
    assert!(dir.join("fig-3.2.svg").exists());
}

#[test]
fn html_has_both_sections_and_escapes_text() {
    let dir = fresh_dir("report-html");
    write_report(&dir, &[poles_experiment(), step_experiment()]).expect("write report");
    let html = std::fs::read_to_string(dir.join("index.html")).expect("read html");
    assert!(html.contains("id=\"table-3.1\"") && html.contains("href=\"#table-3.1\""));
    assert!(html.contains("id=\"figure-3.2\"") && html.contains("href=\"#figure-3.2\""));
    assert!(html.contains("Closed-loop &lt;poles&gt; &amp; gains"));
    assert!(html.contains("&lt;script&gt;") && !html.contains("<script"));
    assert!(html.contains("x&lt;y"));
    assert!(html.contains("<img src=\"fig-3.2.svg\""));
    assert!(
        html.contains("-0.5+0.8i") && html.contains("-0.5-0.81i"),
        "complex formatting"
    );
    assert!(html.contains("thesis_only"));
    assert!(
        !html.contains("http://") && !html.contains("https://"),
        "external asset"
    );
}

#[test]
fn a_partial_run_keeps_the_other_experiments() {
    let dir = fresh_dir("report-merge");
    write_report(&dir, &[poles_experiment(), step_experiment()]).expect("first run");
    let rerun = step_experiment()
        .value("rise_time", num(2.3))
        .note("re-run");
    write_report(&dir, &[rerun]).expect("second run");
    let root = read_json(dir.join("results.json"));
    let exps = &root["experiments"];
    assert_eq!(exps.as_object().map(|o| o.len()), Some(2));
    assert_eq!(
        exps["figure-3.2"]["values"]["rise_time"].as_f64(),
        Some(2.3)
    );
    assert_eq!(exps["table-3.1"]["thesis"]["gain"][2].as_f64(), Some(0.3));
    let html = std::fs::read_to_string(dir.join("index.html")).expect("read html");
    // The kept experiment keeps its text, tables and notes; order is kept.
    assert!(html.contains("The thesis rounds to two digits."));
    assert!(html.contains("<caption>Raw</caption>"));
    assert!(html.contains("re-run"));
    let (a, b) = (
        html.find("id=\"table-3.1\""),
        html.find("id=\"figure-3.2\""),
    );
    assert!(a < b, "page order changed");
    write_report(&dir, &[Experiment::new("extra", "Third")]).expect("third run");
    let root = read_json(dir.join("results.json"));
    assert_eq!(root["experiments"].as_object().map(|o| o.len()), Some(3));
}

#[test]
fn bad_input_is_an_error() {
    let dir = fresh_dir("report-bad");
    let e = Experiment::new("x", "X");
    assert!(matches!(
        write_report(&dir, &[e.clone(), e]),
        Err(ThesisError::Experiment { .. })
    ));
    let clash = Experiment::new("y", "Y").figure(step_experiment().figures[0].clone());
    assert!(matches!(
        write_report(&dir, &[step_experiment(), clash]),
        Err(ThesisError::Experiment { .. })
    ));
    std::fs::write(dir.join("results.json"), "{\"experiments\": 3}").expect("write");
    let err = write_report(&dir, &[]).expect_err("malformed results accepted");
    assert!(matches!(err, ThesisError::Report { .. }));
    assert!(err.to_string().contains("results.json"));
}
