//! Integration tests of the SVG writer on imperfect data.
#![allow(clippy::unwrap_used)] // test code: a failed unwrap is a failed test

use std::path::PathBuf;

use recede_sim::plot::{time_series_figure, Figure, Panel};
use recede_sim::SimError;

fn out_dir(name: &str) -> PathBuf {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(name);
    std::fs::create_dir_all(&dir).expect("create test output dir");
    dir
}

/// A Bode-like figure: log x axis, NaN and non-positive values, an empty
/// series, a constant series, reference lines and markers.
fn awkward_figure() -> Figure {
    let w: Vec<f64> = (0..200)
        .map(|k| 10f64.powf(-2.0 + 4.0 * k as f64 / 199.0))
        .collect();
    let mag: Vec<f64> = w
        .iter()
        .map(|w| -20.0 * (w * w + 1.0).sqrt().log10() - 20.0 * w.log10())
        .collect();
    let mut mag_nan = mag.clone();
    mag_nan[50] = f64::NAN;
    mag_nan[51] = f64::INFINITY;
    let phase: Vec<f64> = w.iter().map(|w| -90.0 - w.atan().to_degrees()).collect();
    let mut w_bad = w.clone();
    w_bad[0] = 0.0;
    w_bad[1] = -1.0;
    Figure::new("awkward", "Loop transfer <L(jw)> & margins")
        .panel(
            Panel::new("Magnitude", "frequency [rad/s]", "|L| [dB]")
                .line("open loop", w_bad.clone(), mag_nan)
                .dashed("shifted", w.clone(), mag.iter().map(|m| m + 10.0).collect())
                .line("empty series", vec![], vec![])
                .hline(0.0, "0 dB")
                .vline(0.786, "crossover")
                .marker(0.786, 0.0, "GM = 12.3 dB")
                .log_x(),
        )
        .panel(
            Panel::new("Phase", "frequency [rad/s]", "phase [deg]")
                .line("phase", w.clone(), phase)
                .dotted("constant", w.clone(), vec![-150.0; w.len()])
                .points(
                    "samples",
                    w.iter().step_by(20).copied().collect(),
                    vec![-120.0; 10],
                )
                .hline(-180.0, "-180 deg")
                .log_x(),
        )
        .panel(
            Panel::new("Log-log with non-positive values", "x", "y")
                .line(
                    "y = x^2",
                    vec![-1.0, 0.0, 0.1, 1.0, 10.0],
                    vec![1.0, 0.0, 0.01, 1.0, 100.0],
                )
                .log_x()
                .log_y(),
        )
        .panel(Panel::new("Nothing to show", "x", "y").line(
            "no finite data",
            vec![f64::NAN; 3],
            vec![1.0; 3],
        ))
        .columns(2)
}

#[test]
fn awkward_data_still_gives_an_svg_with_all_labels() {
    let path = out_dir("plot").join("awkward.svg");
    awkward_figure().write_svg(&path).expect("write svg");
    let svg = std::fs::read_to_string(&path).expect("read svg back");
    assert!(svg.starts_with("<svg"), "not an SVG document");
    for label in [
        "open loop",
        "shifted",
        "empty series",
        "phase",
        "constant",
        "samples",
        "no finite data",
        "0 dB",
        "crossover",
        "GM = 12.3 dB",
        "frequency [rad/s]",
        "|L| [dB]",
    ] {
        assert!(svg.contains(label), "missing label {label:?}");
    }
    assert!(
        svg.contains("&lt;L(jw)&gt; &amp; margins"),
        "title not escaped"
    );
    assert!(!svg.contains("NaN"), "a NaN reached the SVG");
    assert!(!svg.contains("inf"), "an infinity reached the SVG");
}

#[test]
fn time_series_helper_draws_each_panel() {
    let t: Vec<f64> = (0..101).map(|k| 0.05 * k as f64).collect();
    let fig = time_series_figure(
        "time-series",
        "Pendulum",
        &t,
        vec![
            (
                "Angle".into(),
                "theta [rad]".into(),
                vec![(
                    "theta".into(),
                    t.iter().map(|t| (-t).exp() * t.cos()).collect(),
                )],
            ),
            (
                "Input".into(),
                "u [N]".into(),
                vec![
                    ("u".into(), vec![1.0; t.len()]),
                    ("u max".into(), vec![2.0; t.len()]),
                ],
            ),
        ],
    );
    let path = out_dir("plot").join("time-series.svg");
    fig.write_svg(&path).expect("write svg");
    let svg = std::fs::read_to_string(&path).expect("read svg back");
    for label in ["Angle", "Input", "theta", "u max", "time [s]"] {
        assert!(svg.contains(label), "missing {label:?}");
    }
}

#[test]
fn a_bad_figure_name_is_a_plot_error_naming_the_file() {
    let path = out_dir("plot").join("bad.svg");
    let err = Figure::new("../escape", "x")
        .write_svg(&path)
        .expect_err("bad name accepted");
    assert!(matches!(err, SimError::Plot { .. }));
    assert!(err.to_string().contains("bad.svg"));
}
