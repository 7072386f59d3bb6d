//! Integration tests of the report writer: schema of results.json, the
//! HTML page, and merging with an existing report.
#![allow(clippy::unwrap_used)] // test code: a failed unwrap is a failed test

use std::path::PathBuf;

use recede_sim::plot::{Figure, Panel};
use recede_thesis::report::{
    complex_json, complexes, num, nums, write_report, Check, Experiment, Table, Tolerance,
};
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
        assert_eq!(keys, ["thesis", "title", "values", "verdicts"], "{id}");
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

/// An experiment with one check of every kind.
fn verdict_experiment() -> Experiment {
    Experiment::new("table-x", "Every verdict")
        .value("gm", num(-5.58))
        .value("rms", nums(&[0.058, 9.6, 1.9]))
        .value("miss", nums(&[153.0, 110.0, 124.0]))
        .value(
            "builtin",
            serde_json::json!({"failures": [0, 0], "max_s": [1e-4, 2e-4]}),
        )
        .check(Check::at(
            "gain margin",
            "/gm",
            -5.6,
            Tolerance::abs(0.05),
            "one decimal",
        ))
        .check(Check::at(
            "gain margin, tight",
            "/gm",
            -5.6,
            Tolerance::abs(0.001),
            "too tight",
        ))
        .check(
            Check::at(
                "miss",
                "/miss",
                nums(&[161.6, 125.0, 100.2]),
                Tolerance::Trend,
                "trend only",
            )
            .labels(["L = 100", "L = 200", "L = 300"]),
        )
        .check(
            Check::at(
                "rms",
                "/rms",
                nums(&[1.46, 14.99, 2.61]),
                Tolerance::NotComparable,
                "real rig",
            )
            .labels(["pitch", "yaw", "roll"]),
        )
        .check(Check::beyond(
            "max time",
            "/builtin/max_s",
            "the thesis has none",
        ))
}

#[test]
fn verdicts_are_computed_and_the_summary_counts_agree_with_results_json() {
    let dir = fresh_dir("report-verdicts");
    write_report(&dir, &[verdict_experiment(), step_experiment()]).expect("write report");
    let root = read_json(dir.join("results.json"));
    let v = root["experiments"]["table-x"]["verdicts"]
        .as_object()
        .expect("verdicts object");
    let verdict = |k: &str| v[k]["verdict"].as_str().unwrap_or("?").to_string();
    assert_eq!(verdict("gain margin"), "reproduced");
    assert_eq!(verdict("gain margin, tight"), "differs");
    assert_eq!(
        verdict("miss"),
        "differs",
        "161.6 > 125 > 100.2 against 153 > 110 < 124"
    );
    assert_eq!(verdict("rms"), "not_reproducible");
    assert_eq!(verdict("max time"), "beyond_thesis");
    for e in v.values() {
        for field in ["verdict", "thesis", "ours", "tolerance", "reason"] {
            assert!(e.get(field).is_some(), "{field} missing in {e}");
        }
    }
    assert!((v["gain margin, tight"]["distance"].as_f64().unwrap() - 0.02).abs() < 1e-9);
    assert_eq!(v["miss"]["distance"].as_f64(), Some(1.0));

    // The page's counts are those of results.json, over all experiments.
    let html = std::fs::read_to_string(dir.join("index.html")).expect("read html");
    let mut want = std::collections::BTreeMap::new();
    for e in root["experiments"].as_object().unwrap().values() {
        for d in e["verdicts"].as_object().unwrap().values() {
            *want
                .entry(d["verdict"].as_str().unwrap().to_string())
                .or_insert(0usize) += 1;
        }
    }
    for key in ["reproduced", "differs", "not_reproducible", "beyond_thesis"] {
        let marker = format!("data-verdict=\"{key}\">");
        let at = html
            .find(&marker)
            .unwrap_or_else(|| panic!("no count for {key}"));
        let rest = &html[at..];
        let b = rest.find("<b>").unwrap() + 3;
        let e = rest.find("</b>").unwrap();
        let shown: usize = rest[b..e].parse().unwrap();
        assert_eq!(shown, want.get(key).copied().unwrap_or(0), "{key}");
    }
    // figure-3.2 declares nothing: the page says so.
    assert!(html.contains("data-verdict=\"none\">experiments without a verdict: <b>1</b>"));
    // The summary links every verdict to its section; sections start with their verdicts.
    assert!(
        html.matches("<td><a href=\"#table-x\">table-x</a></td>")
            .count()
            == 5
    );
    let section = &html[html.find("<section id=\"table-x\">").unwrap()..];
    assert!(section.find("<caption>Verdicts</caption>") < section.find("<caption>Values"));
    assert!(section.contains("href=\"#top\""));
    // Values are tables of numbers, never struct dumps.
    assert!(
        !html.contains("{failures") && !html.contains("failures: ["),
        "struct dump"
    );
    assert!(section.contains("<th><code>failures</code></th>"));
}

#[test]
fn a_check_of_lists_of_different_lengths_is_an_error() {
    let dir = fresh_dir("report-shapes");
    let e = Experiment::new("table-6.1", "RMS")
        .value("q1", nums(&[2.212, 0.0, 0.0]))
        .check(Check::at(
            "q1",
            "/q1",
            nums(&[2.77, 2.42]),
            Tolerance::abs(0.1),
            "r",
        ));
    let err = write_report(&dir, &[e]).expect_err("lists of different lengths compared");
    assert!(err.to_string().contains("different shapes"), "{err}");
    let e = Experiment::new("x", "X")
        .value("a", num(1.0))
        .check(Check::at("a", "/b", 1.0, Tolerance::abs(0.1), "r"));
    assert!(write_report(&dir, &[e]).is_err(), "a pointer to nothing");
}

#[test]
fn a_partial_run_keeps_the_verdicts_of_the_others() {
    let dir = fresh_dir("report-verdict-merge");
    write_report(&dir, &[verdict_experiment(), step_experiment()]).expect("first run");
    write_report(&dir, &[step_experiment()]).expect("second run");
    let root = read_json(dir.join("results.json"));
    let v = root["experiments"]["table-x"]["verdicts"]
        .as_object()
        .unwrap();
    assert_eq!(v.len(), 5);
    let html = std::fs::read_to_string(dir.join("index.html")).expect("read html");
    let section = &html[html.find("<section id=\"table-x\">").unwrap()..];
    // Declaration order survives the round trip through the files.
    let (a, b) = (section.find(">gain margin<"), section.find(">max time<"));
    assert!(a.is_some() && a < b);
}

/// The figures of a few quick experiments: ticks, legends and text, as
/// laid out for the SVG, have none of the defects a reader saw (issue 16).
#[test]
fn experiment_figures_lay_out_without_defects() {
    use recede_thesis::experiments::{constrained, linear_ch3};
    let runs: [fn() -> recede_thesis::Result<Experiment>; 6] = [
        linear_ch3::table_3_1,
        linear_ch3::fig_3_7,
        linear_ch3::fig_3_8,
        linear_ch3::fig_3_9,
        linear_ch3::fig_3_10_12,
        constrained::fig_3_13_15,
    ];
    for run in runs {
        let e = run().expect("experiment");
        assert!(!e.checks.is_empty(), "{}: no verdict declared", e.id);
        e.verdicts().expect("verdicts compute");
        for f in &e.figures {
            assert_eq!(f.layout().defects(), Vec::<String>::new(), "{}", f.name);
        }
    }
}

/// `write_run` (what `recede reproduce` calls): a corrupt results.json of
/// an earlier run (cut mid-file, as an interrupted old writer left it) is
/// set aside and replaced, failures are recorded, and a failed
/// experiment's stale page is dropped.
#[test]
fn a_run_replaces_a_corrupt_report_and_records_failures() {
    use recede_thesis::report::{write_run, RunStatus};
    let dir = fresh_dir("report-run");
    write_report(&dir, &[poles_experiment(), step_experiment()]).expect("first run");
    let full = std::fs::read_to_string(dir.join("results.json")).expect("read");
    std::fs::write(dir.join("results.json"), &full[..full.len() / 2]).expect("cut");
    // write_report keeps refusing it (a library caller decides) ...
    assert!(matches!(
        write_report(&dir, &[]),
        Err(ThesisError::Report { .. })
    ));
    // ... a run sets it aside and starts a new report.
    let status = RunStatus {
        failed: vec![("broken".into(), "it failed".into())],
        not_run: vec!["later".into()],
    };
    let written = write_run(&dir, &[step_experiment()], &status).expect("run");
    assert_eq!(written.experiments, 1);
    assert_eq!(written.replaced.len(), 2, "{:?}", written.replaced);
    assert!(written.replaced[0].contains("results.json"));
    assert_eq!(
        std::fs::read_to_string(dir.join("results.json.corrupt")).expect("kept"),
        full[..full.len() / 2]
    );
    let root = read_json(dir.join("results.json"));
    assert_eq!(root["experiments"].as_object().map(|o| o.len()), Some(1));
    assert_eq!(root["run"]["complete"], serde_json::json!(false));
    assert_eq!(
        root["run"]["failed"]["broken"],
        serde_json::json!("it failed")
    );
    assert_eq!(root["run"]["not_run"], serde_json::json!(["later"]));
    // A failed experiment's page from before is not presented as current.
    let status = RunStatus {
        failed: vec![(step_experiment().id, "now it fails".into())],
        not_run: vec![],
    };
    let written = write_run(&dir, &[poles_experiment()], &status).expect("run");
    assert!(written.replaced.is_empty());
    let root = read_json(dir.join("results.json"));
    let ids: Vec<&String> = root["experiments"]
        .as_object()
        .expect("obj")
        .keys()
        .collect();
    assert_eq!(ids, vec![&poles_experiment().id]);
    // No temporary file is left behind by the atomic writes.
    let leftovers: Vec<_> = std::fs::read_dir(&dir)
        .expect("dir")
        .filter_map(|e| e.ok())
        .filter(|e| e.file_name().to_string_lossy().ends_with(".tmp"))
        .collect();
    assert!(leftovers.is_empty());
}
