//! `recede plant serve` and `recede rt`: the real-time loop against a plant
//! process over the UDP plant link (docs/plant-link.md), or in-process.

use anyhow::{bail, Context, Result};
use recede_sim::link::client::{ClientSettings, UdpPlant};
use recede_sim::link::server::{serve, ServeSettings};
use recede_sim::link::FaultPlan;
use recede_sim::realtime::{run_realtime, LocalPlant, PlantIo, RtSettings};
use recede_sim::scenario::Scenario;
use std::path::Path;
use std::sync::atomic::AtomicBool;

/// `recede plant serve helicopter --bind ADDR`.
pub fn serve_plant(kind: &str, bind: &str, settings: &ServeSettings) -> Result<()> {
    if kind != "helicopter" {
        bail!("unknown plant kind {kind:?} for `plant serve` (expected \"helicopter\")");
    }
    eprintln!(
        "serving the helicopter on {bind} (physics {} Hz, link timeout {} s); Ctrl-C to stop",
        settings.physics_hz, settings.link_timeout
    );
    let stop = AtomicBool::new(false);
    let rep = serve(bind, settings, &stop)?;
    let l = rep.link;
    println!(
        "plant server stopped ({}): {} session(s), {} link fault(s), {} bye(s), {} command(s) applied; \
         link: {} received, {} lost, {} stale/duplicate, {} malformed, {} foreign, {} sent; \
         final voltages {:?}",
        rep.exit, rep.sessions, rep.link_faults, rep.byes, rep.commands_applied, l.received, l.lost,
        l.stale_or_duplicate, l.malformed, l.foreign, l.sent, rep.final_voltages
    );
    Ok(())
}

/// Options of `recede rt`.
pub struct RtOptions<'a> {
    pub plant: Option<&'a str>,
    pub duration: Option<f64>,
    pub rate: Option<f64>,
    pub out: Option<&'a Path>,
    pub faults: FaultPlan,
}

/// `recede rt SCENARIO [--plant ADDR]`.
pub fn rt(path: &Path, o: &RtOptions<'_>) -> Result<()> {
    let (sc, src) = Scenario::load(path)?;
    let b = sc.build(&src, path)?;
    let settings = RtSettings {
        rate_hz: o.rate,
        duration: o.duration.unwrap_or(b.duration),
        ..Default::default()
    };
    let mut io: Box<dyn PlantIo> = match o.plant {
        Some(addr) => {
            let cs = ClientSettings {
                faults: o.faults,
                ..Default::default()
            };
            Box::new(UdpPlant::connect(addr, cs)?)
        }
        None => Box::new(LocalPlant::new(b.plant)),
    };
    let where_ = o.plant.unwrap_or("in-process plant");
    eprintln!(
        "{}: real-time loop for {} s against {where_} ...",
        sc.name(),
        settings.duration
    );
    let rep = run_realtime(io.as_mut(), b.controller, b.reference.as_ref(), &settings)?;
    println!("{}", rep.summary());
    if let Some(out) = o.out {
        std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
        let file = out.join(format!("{}-rt.json", sc.name()));
        let json = serde_json::to_string(&rep)?;
        std::fs::write(&file, json).with_context(|| format!("writing {}", file.display()))?;
        println!("wrote {}", file.display());
    }
    if let Some(f) = &rep.fault {
        bail!("real-time run ended with a fault: {f}");
    }
    Ok(())
}
