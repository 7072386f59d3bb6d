//! The controller thread of the real-time loop and the slot it shares with the timing loop.

use super::*;

/// The slot shared by the timing thread and the controller's worker.
pub(super) struct Slot {
    pub(super) job_pending: bool,
    pub(super) job_k: usize,
    pub(super) job_t: f64,
    pub(super) job_y: Vec<f64>,
    pub(super) job_ref: Vec<f64>,
    pub(super) busy: bool,
    pub(super) done_k: Option<usize>,
    pub(super) done_ok: bool,
    pub(super) done_plan: Vec<f64>,
    pub(super) done_time: f64,
    pub(super) quit: bool,
}

pub(super) struct Shared {
    pub(super) slot: Mutex<Slot>,
    pub(super) cv: Condvar,
}

pub(super) fn lock(s: &Shared) -> std::sync::MutexGuard<'_, Slot> {
    // A poisoned lock means the other thread panicked mid-update; the slot's
    // data are plain numbers, still usable, so recover them.
    s.slot.lock().unwrap_or_else(|e| e.into_inner())
}

pub(super) fn worker(
    shared: Arc<Shared>,
    mut controller: Box<dyn Controller>,
    ny: usize,
    nr: usize,
) {
    let l = controller.horizon();
    let mut y = vec![0.0; ny];
    let mut r = vec![0.0; l * nr];
    let mut plan: Vec<f64> = Vec::new();
    loop {
        let (k, t) = {
            let mut g = lock(&shared);
            while !g.job_pending && !g.quit {
                g = shared.cv.wait(g).unwrap_or_else(|e| e.into_inner());
            }
            if g.quit {
                return;
            }
            g.job_pending = false;
            g.busy = true;
            y.copy_from_slice(&g.job_y);
            r.copy_from_slice(&g.job_ref);
            (g.job_k, g.job_t)
        };
        let start = Instant::now();
        let ok = match controller.control(t, &y, &r, &[]) {
            Ok(out) => {
                if plan.len() != out.plan.len() {
                    plan.resize(out.plan.len(), 0.0); // first solve only
                }
                plan.copy_from_slice(out.plan);
                true
            }
            Err(_) => false,
        };
        let dt = start.elapsed().as_secs_f64();
        let mut g = lock(&shared);
        g.busy = false;
        g.done_k = Some(k);
        g.done_ok = ok;
        if ok {
            if g.done_plan.len() != plan.len() {
                g.done_plan.resize(plan.len(), 0.0); // first solve only
            }
            g.done_plan.copy_from_slice(&plan);
        }
        g.done_time = dt;
        shared.cv.notify_all();
    }
}
