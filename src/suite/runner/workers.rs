//! The `J` workers: every pending run started once its dependencies have finished (blocked
//! when one failed), one at a time per worker, with the suite's progress bar and the manifest
//! rewritten after each run.

use std::collections::{BTreeMap, VecDeque};
use std::path::Path;
use std::sync::{Condvar, Mutex};
use std::time::Instant;

use anyhow::Result;

use super::{execute_one, write_manifest, Entry, Executor, Options, State};
use crate::suite::plan::Run;

/// The suite's bar over the frames of all runs (hidden with `quiet`), at `done` of `total`.
pub(super) fn progress_bar(quiet: bool, total: u64, done: u64) -> indicatif::ProgressBar {
    let pb = if quiet {
        indicatif::ProgressBar::hidden()
    } else {
        let pb = indicatif::ProgressBar::new(total);
        pb.set_style(
            indicatif::ProgressStyle::with_template(
                "{msg} [{bar:40}] {percent}% of the frames (ETA {eta})",
            )
            .expect("valid template")
            .progress_chars("=> "),
        );
        pb
    };
    pb.set_position(done);
    pb
}

/// Run every pending run of `runs` on `opts.jobs` workers, each when its dependencies have
/// finished (blocked when one failed), the manifest rewritten after each; the final entries.
pub(super) fn run_all(
    out: &Path,
    runs: &[Run],
    fps: &BTreeMap<String, String>,
    entries: Vec<Entry>,
    opts: &Options,
    exec: &Executor,
) -> Result<Vec<Entry>> {
    let total_cost: u64 = runs.iter().map(|r| r.cost.max(1)).sum();
    let done_cost: u64 = runs
        .iter()
        .zip(&entries)
        .filter(|(_, e)| e.state == State::Done)
        .map(|(r, _)| r.cost.max(1))
        .sum();
    let pb = progress_bar(opts.quiet, total_cost, done_cost);
    // A line per finished run: above the bar on a terminal, on stdout otherwise.
    let quiet = opts.quiet;
    let say = |pb: &indicatif::ProgressBar, line: String| match (quiet, pb.is_hidden()) {
        (true, _) => {}
        (false, true) => println!("{line}"),
        (false, false) => pb.println(line),
    };
    let n_runs = runs.len();
    let shared = Mutex::new(Shared {
        entries,
        queue: (0..n_runs).collect(),
        running: 0,
    });
    let cv = Condvar::new();
    let index: BTreeMap<&str, usize> = runs
        .iter()
        .enumerate()
        .map(|(i, r)| (r.id.as_str(), i))
        .collect();
    pb.set_message(shared.lock().expect("lock").message());
    let manifest_error: Mutex<Option<anyhow::Error>> = Mutex::new(None);
    std::thread::scope(|scope| {
        for _ in 0..opts.jobs.max(1) {
            scope.spawn(|| loop {
                let picked = {
                    let mut s = shared.lock().expect("lock");
                    loop {
                        if let Some(i) = s.take_ready(runs, &index) {
                            s.running += 1;
                            break Some(i);
                        }
                        if s.queue.is_empty() || s.running == 0 {
                            cv.notify_all();
                            break None;
                        }
                        s = cv.wait(s).expect("lock");
                    }
                };
                let Some(i) = picked else { break };
                let run = &runs[i];
                let t0 = Instant::now();
                let result = execute_one(out, run, fps, exec);
                let wall = t0.elapsed().as_secs_f64();
                let mut s = shared.lock().expect("lock");
                s.running -= 1;
                match result {
                    Ok(()) => {
                        s.entries[i].state = State::Done;
                        s.entries[i].wall_s = Some(wall);
                        s.entries[i].error = None;
                        say(&pb, format!("done   {} ({wall:.1} s)", run.id));
                    }
                    Err(e) => {
                        s.entries[i].state = State::Failed;
                        s.entries[i].error = Some(format!("{e:#}"));
                        say(&pb, format!("FAILED {}: {e:#}", run.id));
                    }
                }
                pb.inc(run.cost.max(1));
                pb.set_message(s.message());
                if let Err(e) = write_manifest(out, &s.entries) {
                    *manifest_error.lock().expect("lock") = Some(e);
                }
                cv.notify_all();
            });
        }
    });
    pb.finish_and_clear();
    if let Some(e) = manifest_error.into_inner().expect("lock") {
        return Err(e.context("writing the manifest"));
    }
    let s = shared.into_inner().expect("lock");
    write_manifest(out, &s.entries)?;
    Ok(s.entries)
}

/// The workers' shared state: every run's entry, the queue of runs not yet taken, how many
/// are running.
struct Shared {
    entries: Vec<Entry>,
    queue: VecDeque<usize>,
    running: usize,
}

impl Shared {
    /// The bar's message: runs done and failed.
    fn message(&self) -> String {
        let n_runs = self.entries.len();
        let done = self
            .entries
            .iter()
            .filter(|e| e.state == State::Done)
            .count();
        let failed = self
            .entries
            .iter()
            .filter(|e| matches!(e.state, State::Failed | State::Blocked))
            .count();
        format!("runs {done}/{n_runs} done, {failed} failed")
    }

    /// Take the first queued run whose dependencies have all finished; on the way, drop the
    /// finished runs from the queue and mark blocked (and drop) those with a failed or blocked
    /// dependency.
    fn take_ready(&mut self, runs: &[Run], index: &BTreeMap<&str, usize>) -> Option<usize> {
        let failed = |s: State| matches!(s, State::Failed | State::Blocked);
        let mut k = 0;
        while k < self.queue.len() {
            let i = self.queue[k];
            let deps: Vec<State> = runs[i]
                .deps
                .iter()
                .map(|d| {
                    index
                        .get(d.as_str())
                        .map_or(State::Done, |&j| self.entries[j].state)
                })
                .collect();
            if self.entries[i].state == State::Done {
                self.queue.remove(k);
                continue;
            }
            if deps.iter().any(|d| failed(*d)) {
                self.queue.remove(k);
                let bad: Vec<String> = runs[i]
                    .deps
                    .iter()
                    .filter(|d| {
                        index
                            .get(d.as_str())
                            .is_some_and(|&j| failed(self.entries[j].state))
                    })
                    .cloned()
                    .collect();
                self.entries[i].state = State::Blocked;
                self.entries[i].error = Some(format!("dependency failed: {}", bad.join(", ")));
                continue;
            }
            if deps.iter().all(|d| *d == State::Done) {
                self.queue.remove(k);
                return Some(i);
            }
            k += 1;
        }
        None
    }
}
