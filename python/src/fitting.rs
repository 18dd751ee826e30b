//! A `fit` under way: the training thread of `dac train` that pauses after
//! every evaluation until the caller asks for more ([`Learner::fit_next`]),
//! and how one is set up.

use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use dac::train::run::Trained;
use dac::train::settings::{EvalHook, TrainArgs};

use crate::learner::Learner;

/// What the training thread of a `fit` tells the caller.
pub(crate) enum Msg {
    /// An evaluation and its checkpoint are done; the run waits for `go`.
    Eval(u64),
    /// The run ended.
    Done(anyhow::Result<Trained>),
}

/// A `fit` under way: the run's options until it starts, then its thread,
/// which pauses after every evaluation until the caller asks for more.
pub(crate) struct Fitting {
    pub(crate) out: PathBuf,
    pub(crate) cancel: Arc<AtomicBool>,
    pub(crate) tx: std::sync::mpsc::Sender<Msg>,
    pub(crate) rx: std::sync::Mutex<std::sync::mpsc::Receiver<Msg>>,
    pub(crate) go: Option<std::sync::mpsc::SyncSender<()>>,
    pub(crate) handle: Option<std::thread::JoinHandle<()>>,
    pub(crate) args: Option<TrainArgs>,
}

impl Drop for Fitting {
    /// An abandoned fit (a generator dropped half-way) stops at its next
    /// step; its thread ends.
    fn drop(&mut self) {
        self.cancel.store(true, Ordering::SeqCst);
        self.go = None; // a run waiting after an evaluation gets an error and stops
        if let Some(h) = self.handle.take() {
            let _ = h.join();
        }
    }
}

impl Learner {
    /// The fit of `args` (a run of `total` steps into `out`), set up to
    /// run in [`Learner::fit_next`]'s chunks: a hook stops it after each
    /// evaluation before `total` until the caller goes on, and a flag
    /// stops it at its next step on Ctrl-C.
    pub(crate) fn start_fitting(&mut self, mut args: TrainArgs, total: u64, out: PathBuf) {
        let cancel = Arc::new(AtomicBool::new(false));
        let (tx, rx) = std::sync::mpsc::channel();
        let (go_tx, go_rx) = std::sync::mpsc::sync_channel::<()>(0);
        let go_rx = std::sync::Mutex::new(go_rx);
        let to_main = tx.clone();
        args.on_eval = Some(EvalHook(Arc::new(move |step: u64| {
            if step >= total {
                return Ok(());
            }
            to_main
                .send(Msg::Eval(step))
                .map_err(|_| anyhow::anyhow!("the fit was abandoned"))?;
            go_rx
                .lock()
                .map_err(|_| anyhow::anyhow!("the fit was abandoned"))?
                .recv()
                .map_err(|_| anyhow::anyhow!("the fit was abandoned"))
        })));
        args.cancel = Some(cancel.clone());
        self.fitting = Some(Fitting {
            out,
            cancel,
            tx,
            rx: std::sync::Mutex::new(rx),
            go: Some(go_tx),
            handle: None,
            args: Some(args),
        });
    }
}
