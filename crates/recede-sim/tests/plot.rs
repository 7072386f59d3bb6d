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

/// Every label of every axis is a number that is the tick's value to the
/// printed digits, with no floating-point noise such as `-1.11e-16`.
fn assert_clean_ticks(fig: &Figure) {
    for (i, p) in fig.layout().panels.iter().enumerate() {
        for (t, _) in p.x_ticks.iter().chain(&p.y_ticks) {
            let v: f64 = t
                .label
                .parse()
                .unwrap_or_else(|_| panic!("panel {i}: label {:?} is not a number", t.label));
            let scale = t.value.abs().max(1e-300);
            assert!(
                (v - t.value).abs() <= 1e-6 * scale || (v == 0.0 && t.value == 0.0),
                "panel {i}: label {:?} for tick {}",
                t.label,
                t.value
            );
            assert!(
                !t.label.starts_with("-0") || t.label.starts_with("-0."),
                "{:?}",
                t.label
            );
            assert!(t.label.len() <= 8, "panel {i}: long label {:?}", t.label);
        }
    }
}

#[test]
fn awkward_data_lays_out_without_defects() {
    let fig = awkward_figure();
    let lay = fig.layout();
    assert_eq!(lay.defects(), Vec::<String>::new());
    assert_clean_ticks(&fig);
}

/// The defects of issue 16, each as data that provoked it.
fn issue_16_figures() -> Vec<Figure> {
    // Fig 3-9: a log x axis over 0.01 .. 0.5 in a half-width panel (labels ran together).
    let ts = vec![0.5, 0.25, 0.2, 0.1, 0.05, 0.025, 0.02, 0.01];
    let gain: Vec<f64> = ts.iter().map(|t| -1.0 + 1.6 * t).collect();
    let rel: Vec<f64> = ts.iter().map(|t| 0.9 * t).collect();
    let fig_3_9 = Figure::new("f39", "log x")
        .panel(
            Panel::new("Gain", "Ts (s)", "gain")
                .line("MPC", ts.clone(), gain)
                .hline(-1.0, "lqr")
                .log_x(),
        )
        .panel(
            Panel::new("Relative", "Ts (s)", "rel")
                .line("relative difference", ts.clone(), rel)
                .log_x()
                .log_y(),
        )
        .columns(2);
    // Fig 3-8: a gain converging to its limit, with values that differ by round-off.
    let l: Vec<f64> = (1..=20).map(|k| 5.0 * f64::from(k)).collect();
    let noisy: Vec<f64> = l.iter().map(|_| -1.11e-16).collect();
    let conv: Vec<f64> = l.iter().map(|l| -0.7 + 0.7 * (-l / 10.0).exp()).collect();
    let fig_3_8 = Figure::new("f38", "noise")
        .panel(Panel::new("conv", "l", "gain").line("MPC", l.clone(), conv))
        .panel(
            Panel::new("noise", "l", "gain")
                .line("noise", l.clone(), noisy)
                .hline(0.0, "0"),
        )
        .columns(2);
    // Fig 4-1: log-log data to 160 with many series (labels stopped at 100, legend over data).
    let n = vec![10.0, 20.0, 40.0, 80.0, 160.0];
    let mut p41 = Panel::new("time", "size of U", "time (s)").log_x().log_y();
    for (k, name) in [
        "built-in",
        "clarabel",
        "osqp",
        "built-in (pre)",
        "clarabel (pre)",
    ]
    .iter()
    .enumerate()
    {
        let y: Vec<f64> = n
            .iter()
            .map(|n| 1e-6 * f64::powi(3.0, k as i32) * n * n / 100.0)
            .collect();
        p41 = p41.line(*name, n.clone(), y);
    }
    p41 = p41
        .dotted(
            "quadprog (thesis)",
            vec![10.0, 20.0, 40.0],
            vec![0.013, 0.03, 0.262],
        )
        .points(
            "O(n^2)",
            n.clone(),
            n.iter().map(|n| 4e-6 * n * n / 100.0).collect(),
        );
    let fig_4_1 = Figure::new("f41", "log-log").panel(p41.clone()).panel(p41);
    // Bode: a gain-margin marker at the right end of the axis ("GM 11." was cut).
    let w: Vec<f64> = (0..100)
        .map(|k| 10f64.powf(-3.0 + 4.5 * f64::from(k) / 99.0))
        .collect();
    let mag: Vec<f64> = w
        .iter()
        .map(|w| 60.0 - 20.0 * (1.0 + w).log10() * 2.0)
        .collect();
    let last = *w.last().unwrap_or(&1.0);
    let bode = Figure::new("bode", "Bode").panel(
        Panel::new("Magnitude", "omega (rad/s)", "|L| (dB)")
            .line("L(z)", w.clone(), mag.clone())
            .marker(last, *mag.last().unwrap_or(&0.0), "GM 11.4 dB")
            .log_x(),
    );
    // Figs 3-13..15: five series filling the panel (legend over data).
    let t: Vec<f64> = (0..=100).map(|k| 0.1 * f64::from(k)).collect();
    let mut crowded = Panel::new("Cart position", "t (s)", "x (ft)");
    for k in 0..5 {
        let a = 6.0 + 2.0 * f64::from(k);
        crowded = crowded.line(
            format!("|x| <= {a} ft"),
            t.clone(),
            t.iter()
                .map(|t| a * (3.0 * t + f64::from(k)).sin())
                .collect(),
        );
    }
    let crowded = Figure::new("crowded", "crowded").panel(crowded);
    vec![fig_3_9, fig_3_8, fig_4_1, bode, crowded]
}

#[test]
fn the_issue_16_figures_lay_out_without_defects() {
    for fig in issue_16_figures() {
        let lay = fig.layout();
        assert_eq!(lay.defects(), Vec::<String>::new(), "{}", fig.name);
        assert_clean_ticks(&fig);
    }
}

#[test]
fn log_axes_cover_the_data_with_labels() {
    let figs = issue_16_figures();
    let lay = figs[2].layout();
    let x = &lay.panels[0].x_ticks;
    let last = x.last().map_or(0.0, |t| t.0.value);
    let first = x.first().map_or(f64::INFINITY, |t| t.0.value);
    assert!(
        first <= 10.0 && last >= 160.0,
        "labels {first} .. {last} do not cover 10 .. 160"
    );
    // Fig 3-9's axis: several labels, none touching (checked by defects()).
    let lay = figs[0].layout();
    assert!(lay.panels[0].x_ticks.len() >= 3);
}

#[test]
fn a_crowded_panel_puts_its_legend_outside_the_data() {
    let figs = issue_16_figures();
    let lay = figs[4].layout();
    let p = &lay.panels[0];
    let legend = p.legend.expect("a legend");
    assert!(
        !p.legend_inside && legend.y1 <= p.plot.y0,
        "legend {legend:?} not above the plot {:?}",
        p.plot
    );
    // Data that leave a corner free keep the legend inside, over no data.
    let t: Vec<f64> = (0..=50).map(|k| 0.1 * f64::from(k)).collect();
    let fig = Figure::new("decay", "decay").panel(Panel::new("y", "t", "y").line(
        "exp(-t)",
        t.clone(),
        t.iter().map(|t| (-t).exp()).collect(),
    ));
    let lay = fig.layout();
    let p = &lay.panels[0];
    assert!(p.legend_inside);
    let l = p.legend.expect("a legend");
    for (x, y) in t.iter().map(|t| (*t, (-t).exp())) {
        let q = p.to_px(x, y).expect("visible");
        assert!(!l.contains(q), "legend over the point ({x}, {y})");
    }
}

#[test]
fn the_svg_writes_the_laid_out_tick_labels() {
    let figs = issue_16_figures();
    let svg = figs[1]
        .to_svg_string(&out_dir("plot").join("f38.svg"))
        .expect("svg");
    assert!(
        !svg.contains("e-16") && !svg.contains("e-17"),
        "noise in the labels"
    );
    for p in &figs[1].layout().panels {
        for (t, _) in &p.y_ticks {
            assert!(
                svg.contains(&format!(">{}</text>", t.label)),
                "{:?}",
                t.label
            );
        }
    }
}
