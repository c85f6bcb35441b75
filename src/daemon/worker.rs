//! The two worker threads beside the control loop: one plans, one writes and
//! removes template files, so that a slow disk never holds up a plan and
//! neither ever holds up the loop. The loop hands them jobs without waiting;
//! a job they have no room for is answered at once, as they would answer it.

use std::thread::JoinHandle;
use std::time::Duration;

use crossbeam_channel::{bounded, Receiver, RecvTimeoutError, Sender, TrySendError};

use super::event::{Event, PlanJob, ReplyId};
use super::planning::{plan_move, Move, Planners};
use super::scene::SceneReader;
use super::store::{Learnt, Store};

/// Plans queued behind the one being planned. The heart asks for one at a
/// time; a second waits only behind one it gave up on (see `PLAN_TIMEOUT_S`).
pub const PLAN_QUEUE: usize = 1;

/// Template files to write or remove queued behind the one in hand.
pub const FILE_QUEUE: usize = 16;

/// How long closing waits for a worker to finish what it holds (a plan, a file).
pub const CLOSE_WAIT: Duration = Duration::from_secs(5);

/// A worker thread, and word of its end that comes even when it panics.
pub struct Worker {
    thread: JoinHandle<()>,
    gone: Receiver<()>,
}

impl Worker {
    pub fn spawn(name: &str, work: impl FnOnce() + Send + 'static) -> Result<Worker, String> {
        let (done, gone) = bounded::<()>(0);
        let thread = std::thread::Builder::new()
            .name(name.into())
            .spawn(move || {
                // dropped as the thread ends, however it ends
                let _done = done;
                work()
            })
            .map_err(|e| format!("cannot start the {name} thread: {e}"))?;
        Ok(Worker { thread, gone })
    }

    /// Waits up to `limit` for the thread to end; one still busy then (a disk that
    /// hangs) is left behind, and said, so that the daemon still closes. True when it ended.
    pub fn finish(self, limit: Duration) -> bool {
        let name = self.thread.thread().name().unwrap_or("worker").to_string();
        if let Err(RecvTimeoutError::Timeout) = self.gone.recv_timeout(limit) {
            tracing::warn!("{name}: still busy after {:.1} s: closing without it", limit.as_secs_f64());
            return false;
        }
        let _ = self.thread.join();
        true
    }
}

/// A template file to write (then answer the learn) or to remove.
pub enum FileJob {
    Save(ReplyId, Box<Learnt>),
    Forget(ReplyId, String),
}

/// Queues `job` for the planner, or, when it is busy, the refusal the heart
/// would otherwise hear only at its timeout.
pub fn submit_plan(jobs: &Sender<Box<PlanJob>>, job: Box<PlanJob>) -> Option<Event> {
    let (TrySendError::Full(job) | TrySendError::Disconnected(job)) = jobs.try_send(job).err()?;
    tracing::error!("the planner is busy: plan {} refused", job.job);
    Some(Event::Planned { job: job.job, result: Err("the planner is busy with an earlier plan: try again".into()) })
}

/// Queues `job` for the file worker, or, when it is busy, its answer.
pub fn submit_file(jobs: &Sender<FileJob>, job: FileJob) -> Option<Event> {
    let (TrySendError::Full(job) | TrySendError::Disconnected(job)) = jobs.try_send(job).err()?;
    let (id, why) = match job {
        FileJob::Save(id, t) => (id, unsaved(&t.name, "the file worker is busy (a slow disk?)")),
        FileJob::Forget(id, name) => (id, format!("the file worker is busy (a slow disk?): {name} is not forgotten; try again")),
    };
    tracing::error!("{why}");
    Some(Event::Worked { id, result: Err(why) })
}

/// The planner thread: plans each job, writing each move into `plans` when
/// given, and hands the result to `deliver` until that fails.
pub fn plan_all(jobs: Receiver<Box<PlanJob>>, mut deliver: impl FnMut(Event) -> bool, plans: Option<std::path::PathBuf>) {
    let mut planned = 0;
    let mut planners = Planners::default();
    for j in jobs {
        let reader = SceneReader { classes: &[], board: None, stereo: &j.calib.stereo, root: &j.calib.root };
        let result = plan_move(&mut planners, &j.template, &j.task, &reader, &j.settings);
        match &result {
            Ok(m) => {
                tracing::info!("planned {}: {} waypoints in {} us", m.template, m.path.len(), m.plan_us);
                planned += 1;
                if let Some(dir) = &plans {
                    if let Err(e) = write_move(dir, planned, m) {
                        tracing::warn!("plans: {e}");
                    }
                }
            }
            Err(e) => tracing::warn!("plan {} refused: {e}", j.template.name),
        }
        if !deliver(Event::Planned { job: j.job, result }) {
            return;
        }
    }
}

/// Why template `name` has no file, and what that leaves: the heart knows it
/// from the moment it is learnt, so it can be done now, and not after a restart.
fn unsaved(name: &str, why: &str) -> String {
    format!("{why}: {name} is learnt but not saved: do {name} works until the daemon stops; learn it again to keep it")
}

/// The file worker thread: writes and removes template files in `store`.
pub fn file_all(jobs: Receiver<FileJob>, mut deliver: impl FnMut(Event) -> bool, store: Store) {
    for job in jobs {
        let event = match job {
            FileJob::Save(id, t) => {
                let result = store
                    .save(&t)
                    .map(|p| format!("learnt {} ({} points, {} features), saved in {}", t.name, t.root.path.len(), t.root.features.len(), p.display()))
                    .map_err(|e| unsaved(&t.name, &e));
                if let Err(e) = &result {
                    tracing::error!("{e}");
                }
                Event::Worked { id, result }
            }
            FileJob::Forget(id, name) => Event::Worked { id, result: store.forget(&name).map(|_| format!("forgot {name}")) },
        };
        if !deliver(event) {
            return;
        }
    }
}

/// A planned move as a template file of the root frame: `NNN-NAME.json`.
fn write_move(dir: &std::path::Path, n: u32, m: &Move) -> Result<(), String> {
    use crate::files::{Template, Timing};
    use crate::plan::{Point, Units};
    std::fs::create_dir_all(dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    let t = Template {
        name: format!("{}-move-{n}", m.template),
        units: Units::M,
        frame: Some("root".into()),
        timing: Timing::T(m.times.iter().map(|t| t - m.times[0]).collect()),
        path: m.path.iter().map(|p| Point::<3>::new(p[0], p[1], p[2])).collect(),
        features: Vec::new(),
    };
    let path = dir.join(format!("{n:03}-{}.json", m.template));
    std::fs::write(&path, t.to_json()).map_err(|e| format!("{}: {e}", path.display()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_save_that_fails_says_the_template_is_known_but_not_kept() {
        let dir = tempfile::tempdir().unwrap();
        // a folder that is a file: no one, root included, can write a template in it
        let blocked = dir.path().join("blocked");
        std::fs::write(&blocked, "").unwrap();
        for (store, saved) in [(Store { dir: dir.path().to_path_buf() }, true), (Store { dir: blocked }, false)] {
            let (jobs, queue) = bounded(1);
            jobs.send(FileJob::Save(3, Box::new(super::super::store::tests::learnt("circle")))).unwrap();
            drop(jobs);
            let mut heard = Vec::new();
            let deliver = |e| {
                heard.push(e);
                true
            };
            file_all(queue, deliver, store);
            let [Event::Worked { id: 3, result }] = &heard[..] else { panic!("{} events", heard.len()) };
            match result {
                Ok(line) => assert!(saved && line.contains("saved in"), "{line}"),
                Err(why) => assert!(!saved && why.contains("circle is learnt but not saved") && why.contains("learn it again to keep it"), "{why}"),
            }
        }
    }

    #[test]
    fn closing_waits_for_a_worker_that_ends_and_leaves_one_that_hangs() {
        let quick = Worker::spawn("quick", || std::thread::sleep(Duration::from_millis(20))).unwrap();
        assert!(quick.finish(Duration::from_secs(10)), "a worker that ends is waited for");
        let panics = Worker::spawn("panics", || panic!("a worker that panics")).unwrap();
        assert!(panics.finish(Duration::from_secs(10)), "a worker that panics has ended too");
        let (_hold, held) = bounded::<()>(0);
        let hangs = Worker::spawn("hangs", move || {
            let _ = held.recv();
        })
        .unwrap();
        let t = std::time::Instant::now();
        assert!(!hangs.finish(Duration::from_millis(100)), "a worker that hangs is left");
        assert!(t.elapsed() < Duration::from_secs(5), "left after {:?}", t.elapsed());
    }
}
