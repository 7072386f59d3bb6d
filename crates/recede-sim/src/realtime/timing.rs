//! The fixed-rate timing loop - run realtime and its variants, deadlines, misses and sleeping.

use super::*;

/// Runs `controller` against `plant` at a fixed rate for `settings.duration`,
/// or until the process-wide stop flag ([`crate::interrupt::flag`]) is
/// raised (Ctrl-C, SIGTERM once [`crate::interrupt::install`] ran).
///
/// The controller's reference preview is taken from `reference` at the
/// cycle time plus multiples of the controller's `Ts`. However the loop
/// ends, the plant's [`PlantIo::finish`] is called (the link sends BYE: the
/// plant ramps the motors to 0 V).
///
/// # Errors
/// [`SimError::Mpc`] for mismatched dimensions; [`SimError::Setting`] for a
/// setting out of range ([`RtSettings::validate`]); link errors from the
/// first read. A link that goes quiet later is not an error: the loop stops
/// and reports it in [`RtReport::fault`]; a stop request is reported in
/// [`RtReport::interrupted`].
pub fn run_realtime(
    plant: &mut dyn PlantIo,
    controller: Box<dyn Controller>,
    reference: &dyn Reference,
    settings: &RtSettings,
) -> Result<RtReport> {
    run_realtime_until(
        plant,
        controller,
        reference,
        settings,
        crate::interrupt::flag(),
    )
}

/// As [`run_realtime`], polling `stop` (once per cycle) instead of the
/// process-wide flag.
///
/// # Errors
/// As [`run_realtime`].
pub fn run_realtime_until(
    plant: &mut dyn PlantIo,
    controller: Box<dyn Controller>,
    reference: &dyn Reference,
    settings: &RtSettings,
    stop: &AtomicBool,
) -> Result<RtReport> {
    run_realtime_estimating(plant, controller, reference, settings, stop, None)
}

/// As [`run_realtime_until`] for a controller with an estimator in the
/// loop (a scenario's `[estimator]`: the controller takes the measured
/// signals, e.g. the helicopter's encoder angles): `estimates` is its
/// [`EstimateTap`], read after each solve that met its deadline into
/// [`RtReport::estimates`] (with the trajectory).
///
/// The estimator runs inside the controller, on the worker thread: one
/// measurement update and one time update per solve. A solve that misses
/// its deadline leaves the estimator one time update short for each cycle
/// that applied the shifted plan instead (its next update corrects with
/// the newest measurement); the deadline statistics say how often.
///
/// # Errors
/// As [`run_realtime`].
pub fn run_realtime_estimating(
    plant: &mut dyn PlantIo,
    controller: Box<dyn Controller>,
    reference: &dyn Reference,
    settings: &RtSettings,
    stop: &AtomicBool,
    estimates: Option<&EstimateTap>,
) -> Result<RtReport> {
    let (ny, nu) = (plant.ny(), plant.nu());
    if controller.nu() != nu || controller.nx() != ny {
        return Err(recede::MpcError::dim(
            "controller (nx, nu) vs plant (ny, nu)",
            format!("({ny}, {nu})"),
            format!("({}, {})", controller.nx(), controller.nu()),
        )
        .into());
    }
    let ts = controller.dt();
    let rate = settings.validate(1.0 / (ts * controller.applied() as f64))?;
    let period = 1.0 / rate;
    let l = controller.horizon();
    let nr = controller.ny();
    let shared = Arc::new(Shared {
        slot: Mutex::new(Slot {
            job_pending: false,
            job_k: 0,
            job_t: 0.0,
            job_y: vec![0.0; ny],
            job_ref: vec![0.0; l * nr],
            busy: false,
            done_k: None,
            done_ok: false,
            done_plan: Vec::new(),
            done_time: 0.0,
            quit: false,
        }),
        cv: Condvar::new(),
    });
    let w_shared = Arc::clone(&shared);
    let handle = std::thread::Builder::new()
        .name("recede-controller".into())
        .spawn(move || worker(w_shared, controller, ny, nr))
        .map_err(|e| SimError::Link {
            addr: "controller thread".into(),
            reason: e.to_string(),
        })?;
    let result = timing_loop(
        plant, reference, settings, stop, &shared, period, ts, l, nr, nu, ny, estimates,
    );
    {
        let mut g = lock(&shared);
        g.quit = true;
        shared.cv.notify_all();
    }
    // The worker exits after its current solve. Wait for that at most 1 s;
    // a solve that takes longer is left to finish on its own (detached), so
    // returning never hangs on the controller.
    let waited = Instant::now();
    while !handle.is_finished() && waited.elapsed() < Duration::from_secs(1) {
        std::thread::sleep(Duration::from_millis(1));
    }
    if handle.is_finished() {
        let _ = handle.join();
    }
    plant.finish();
    let mut rep = result?;
    rep.link = plant.link_stats();
    Ok(rep)
}

#[allow(clippy::too_many_arguments)]
pub(super) fn timing_loop(
    plant: &mut dyn PlantIo,
    reference: &dyn Reference,
    settings: &RtSettings,
    stop: &AtomicBool,
    shared: &Shared,
    period: f64,
    ts: f64,
    l: usize,
    nr: usize,
    nu: usize,
    ny: usize,
    estimates: Option<&EstimateTap>,
) -> Result<RtReport> {
    // validate() bounded duration / period by max_cycles.
    let n_cycles = (settings.duration / period).round() as usize;
    // Reserve at most 2^16 cycles up front; longer runs grow as they go.
    let cap = n_cycles.min(1 << 16);
    let mut rep = RtReport {
        rate_hz: 1.0 / period,
        compute: Vec::with_capacity(cap),
        jitter: Vec::with_capacity(cap),
        t: Vec::with_capacity(cap),
        ..Default::default()
    };
    if settings.record_trajectory {
        rep.y.reserve(cap);
        rep.u.reserve(cap);
        rep.reference.reserve(cap);
    }
    let mut estimate = Vec::new();
    if let Some(tap) = estimates {
        rep.estimate_names = tap.names().to_vec();
        if settings.record_trajectory {
            rep.estimates.reserve(cap);
        }
    }
    let mut y = vec![0.0; ny];
    let mut preview = vec![0.0; l * nr];
    let mut r_now = vec![0.0; nr];
    let mut plan: Vec<f64> = vec![0.0; nu];
    let mut plan_k: usize = 0;
    let mut have_plan = false;
    // The newest solve whose compute time is in the report (on time or late).
    let mut counted_k: Option<usize> = None;
    let mut u = vec![0.0; nu];
    // The first read must succeed (it checks the link is up).
    plant.read(&mut y)?;
    let start = Instant::now();
    let mut last_fresh = 0.0f64;
    let mut k = 0usize;
    while k < n_cycles {
        let tick = k as f64 * period;
        sleep_until(start, tick, stop);
        if stop.load(Ordering::Relaxed) {
            rep.interrupted = true;
            break;
        }
        let now = start.elapsed().as_secs_f64();
        if now >= tick + period {
            // Woke after the next tick: skip to the current one.
            let cur = ((now / period).floor() as usize).max(k + 1);
            rep.overruns += cur - k;
            k = cur;
            continue;
        }
        rep.jitter.push(now - tick);
        rep.t.push(tick);
        match plant.read(&mut y) {
            Ok(Freshness::Fresh) => last_fresh = now,
            Ok(Freshness::Stale) => {
                rep.stale_measurements += 1;
                if now - last_fresh > settings.link_timeout {
                    rep.fault = Some(format!(
                        "no measurement for {:.3} s (link timeout {} s) at t = {now:.3} s",
                        now - last_fresh,
                        settings.link_timeout
                    ));
                    break;
                }
            }
            Err(e) => {
                rep.fault = Some(format!("link read failed at t = {now:.3} s: {e}"));
                break;
            }
        }
        reference.at(tick, &mut r_now);
        for i in 0..l {
            reference.at(tick + i as f64 * ts, &mut preview[i * nr..(i + 1) * nr]);
        }
        let deadline = tick + settings.budget_fraction * period;
        let mut compute = f64::NAN;
        let mut errored = false;
        let posted_job: bool;
        {
            let mut g = lock(shared);
            // A solve of an earlier cycle that finished after its deadline:
            // its time, read before this cycle's job can replace it.
            if let Some(dk) = g.done_k {
                if g.done_ok && dk < k && counted_k.map_or(true, |c| dk > c) {
                    rep.late_compute.push(g.done_time);
                    counted_k = Some(dk);
                }
            }
            let posted = !g.busy && !g.job_pending;
            posted_job = posted;
            if posted {
                g.job_y.copy_from_slice(&y);
                g.job_ref.copy_from_slice(&preview);
                g.job_k = k;
                g.job_t = tick;
                g.job_pending = true;
                shared.cv.notify_all();
            }
            while posted && g.done_k != Some(k) {
                let left = deadline - start.elapsed().as_secs_f64();
                if left <= 0.0 {
                    break;
                }
                g = shared
                    .cv
                    .wait_timeout(g, Duration::from_secs_f64(left))
                    .unwrap_or_else(|e| e.into_inner())
                    .0;
            }
            // Adopt the newest finished plan (on time, or late with its age).
            if let Some(dk) = g.done_k {
                if g.done_ok && (!have_plan || dk > plan_k) {
                    if plan.len() != g.done_plan.len() {
                        plan.resize(g.done_plan.len(), 0.0); // first plan only
                    }
                    plan.copy_from_slice(&g.done_plan);
                    plan_k = dk;
                    have_plan = true;
                }
                if dk == k {
                    if g.done_ok {
                        compute = g.done_time;
                        counted_k = Some(k);
                    } else {
                        errored = true;
                    }
                }
            }
        }
        rep.compute.push(compute);
        if errored {
            rep.controller_errors += 1;
        } else if compute.is_nan() {
            rep.deadline_misses += 1;
            if !posted_job {
                rep.busy_misses += 1;
            }
        }
        // The plan computed at cycle plan_k, shifted by k - plan_k, last control held.
        let steps = plan.len() / nu;
        if have_plan && steps > 0 {
            let idx = (k - plan_k).min(steps - 1);
            u.copy_from_slice(&plan[idx * nu..(idx + 1) * nu]);
        } else {
            u.fill(0.0);
        }
        if let Err(e) = plant.write(&u) {
            rep.fault = Some(format!("link write failed at t = {now:.3} s: {e}"));
            break;
        }
        if settings.record_trajectory {
            rep.y.push(y.clone());
            rep.u.push(u.clone());
            rep.reference.push(r_now.clone());
            if let Some(tap) = estimates {
                // The worker publishes before it reports the solve done: a
                // solve of this cycle that met its deadline left its estimate.
                if compute.is_finite() {
                    tap.read(&mut estimate);
                    rep.estimates.push(estimate.clone());
                } else {
                    rep.estimates.push(Vec::new());
                }
            }
        }
        rep.cycles += 1;
        k += 1;
    }
    Ok(rep)
}

/// Sleeps until `offset` seconds after `start` (returns at once if past),
/// in slices of at most 20 ms so that a stop request is seen at a slow rate.
pub(super) fn sleep_until(start: Instant, offset: f64, stop: &AtomicBool) {
    let target = start + Duration::from_secs_f64(offset.max(0.0));
    let slice = Duration::from_millis(20);
    // Bounded: each pass sleeps min(slice, remaining) > 0 towards a fixed target.
    loop {
        let now = Instant::now();
        if target <= now || stop.load(Ordering::Relaxed) {
            return;
        }
        std::thread::sleep((target - now).min(slice));
    }
}
