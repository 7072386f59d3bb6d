//! `recede plant serve` and `recede rt`: the real-time loop against a plant
//! process over the UDP plant link (docs/plant-link.md), or in-process.

use anyhow::{bail, Context, Result};
use recede_sim::atomic::{check_file_name, out_path, write_atomic};
use recede_sim::link::client::{ClientSettings, UdpPlant};
use recede_sim::link::server::{serve, ServeSettings};
use recede_sim::link::{FaultPlan, LinkKey};
use recede_sim::realtime::{run_realtime_estimating, LocalPlant, PlantIo, RtSettings, SelectedIo};
use recede_sim::scenario::Scenario;
use recede_sim::SimError;
use std::path::Path;

/// Library setting names and the flags that set them.
const FLAGS: &[(&str, &str)] = &[
    ("duration", "--duration"),
    ("rate_hz", "--rate"),
    ("budget_fraction", "--budget"),
    ("link_timeout", "--link-timeout"),
    ("connect_timeout", "--connect-timeout"),
    ("max_cycles", "--max-cycles"),
    ("physics_hz", "--physics-hz"),
    ("idle_exit", "--idle-exit"),
    ("ramp_rate", "--ramp-rate"),
];

/// A setting error names the flag that set it.
pub fn flag_error(e: SimError) -> anyhow::Error {
    match e {
        SimError::Setting { name, reason } => match FLAGS.iter().find(|(n, _)| *n == name) {
            Some((_, flag)) => anyhow::anyhow!("{flag}: {reason}"),
            None => anyhow::anyhow!("invalid setting `{name}`: {reason}"),
        },
        other => other.into(),
    }
}

fn load_key(path: Option<&Path>) -> Result<Option<LinkKey>> {
    path.map(|p| LinkKey::load(p).context("--key")).transpose()
}

/// `recede plant serve helicopter --bind ADDR`.
pub fn serve_plant(
    kind: &str,
    bind: &str,
    settings: &ServeSettings,
    key: Option<&Path>,
) -> Result<()> {
    if kind != "helicopter" {
        bail!("unknown plant kind {kind:?} for `plant serve` (expected \"helicopter\")");
    }
    let settings = ServeSettings {
        key: load_key(key)?,
        ..settings.clone()
    };
    settings.validate().map_err(flag_error)?;
    recede_sim::interrupt::install()?;
    eprintln!(
        "serving the helicopter on {bind} (physics {} Hz, link timeout {} s, {}); Ctrl-C to stop",
        settings.physics_hz,
        settings.link_timeout,
        match &settings.key {
            Some(k) => format!("keyed link, key {}", k.fingerprint_hex()),
            None => "unkeyed link: use on loopback only".to_string(),
        }
    );
    let rep = serve(bind, &settings, recede_sim::interrupt::flag()).map_err(flag_error)?;
    let l = rep.link;
    println!(
        "plant server stopped ({}): {} session(s), {} rejected HELLO(s), {} link fault(s), {} bye(s), \
         {} command(s) applied; link: {} received, {} lost, {} stale/duplicate, {} malformed, \
         {} foreign, {} unauthenticated, {} sent; final voltages {:?}",
        rep.exit, rep.sessions, rep.rejected_hellos, rep.link_faults, rep.byes, rep.commands_applied,
        l.received, l.lost, l.stale_or_duplicate, l.malformed, l.foreign, l.unauthenticated, l.sent,
        rep.final_voltages
    );
    Ok(())
}

/// Options of `recede rt`.
pub struct RtOptions<'a> {
    pub plant: Option<&'a str>,
    pub duration: Option<f64>,
    pub rate: Option<f64>,
    pub budget: f64,
    pub link_timeout: f64,
    pub connect_timeout: f64,
    pub max_cycles: u64,
    pub out: Option<&'a Path>,
    pub key: Option<&'a Path>,
    pub faults: FaultPlan,
}

/// `recede rt SCENARIO [--plant ADDR]`.
pub fn rt(path: &Path, o: &RtOptions<'_>) -> Result<()> {
    let (sc, src) = Scenario::load(path)?;
    // The output file is checked before anything runs.
    let file = o
        .out
        .map(|out| {
            check_file_name(sc.name())
                .and_then(|()| out_path(out, &format!("{}-rt.json", sc.name())))
        })
        .transpose()
        .with_context(|| {
            format!(
                "--out: {}: the scenario's `name` is the stem of the output file",
                path.display()
            )
        })?;
    let b = sc.build(&src, path)?;
    let settings = RtSettings {
        rate_hz: o.rate,
        duration: o.duration.unwrap_or(b.duration),
        budget_fraction: o.budget,
        link_timeout: o.link_timeout,
        max_cycles: o.max_cycles,
        ..Default::default()
    };
    let own_rate = 1.0 / (b.controller.dt() * b.controller.applied() as f64);
    settings.validate(own_rate).map_err(flag_error)?;
    let cs = ClientSettings {
        faults: o.faults,
        connect_timeout: o.connect_timeout,
        key: load_key(o.key)?,
        ..Default::default()
    };
    cs.validate().map_err(flag_error)?;
    if let Some(out) = o.out {
        std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    }
    recede_sim::interrupt::install()?;
    // With an [estimator] the controller takes the measured signals: the
    // in-process plant hands them over itself; a remote helicopter streams
    // all its sensed signals, of which the estimator's are selected.
    let mut io: Box<dyn PlantIo> = match (o.plant, &b.sensed) {
        (Some(addr), Some(sensed)) => Box::new(SelectedIo::new(
            UdpPlant::connect(addr, cs)?,
            sensed.clone(),
        )?),
        (Some(addr), None) => Box::new(UdpPlant::connect(addr, cs)?),
        (None, _) => Box::new(LocalPlant::new(b.plant)),
    };
    if let Some(tap) = &b.estimates {
        eprintln!(
            "{}: estimator in the loop, estimates {}",
            sc.name(),
            tap.names().join(", ")
        );
    }
    let where_ = o.plant.unwrap_or("in-process plant");
    eprintln!(
        "{}: real-time loop for {} s against {where_} ...",
        sc.name(),
        settings.duration
    );
    let rep = run_realtime_estimating(
        io.as_mut(),
        b.controller,
        b.reference.as_ref(),
        &settings,
        recede_sim::interrupt::flag(),
        b.estimates.as_ref(),
    )
    .map_err(flag_error)?;
    println!("{}", rep.summary());
    if let Some(file) = &file {
        let json = serde_json::to_string(&rep)?;
        write_atomic(file, json.as_bytes())?;
        println!(
            "wrote {}{}",
            file.display(),
            if rep.interrupted { " (partial)" } else { "" }
        );
    }
    if let Some(f) = &rep.fault {
        bail!("real-time run ended with a fault: {f}");
    }
    if rep.interrupted {
        bail!(
            "real-time run interrupted after {} cycle(s); BYE sent, statistics above",
            rep.cycles
        );
    }
    Ok(())
}
