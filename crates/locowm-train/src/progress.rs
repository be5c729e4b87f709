//! How a long run reports progress without knowing about terminals: the CLI implements
//! [`Progress`] with progress bars; tests pass [`Quiet`].

/// Progress of a run: phases with a known number of steps, and lines above them.
pub trait Progress {
    /// A new phase of `total` steps, `done` of them already done (a resumed run).
    fn begin(&mut self, label: &str, total: u64, done: u64);
    /// The phase reached `pos`; `msg` is a one-line status.
    fn advance(&mut self, pos: u64, msg: &str);
    /// A line of output for the person watching.
    fn say(&mut self, line: &str);
    /// The phase is over.
    fn end(&mut self);
}

/// Reports nothing.
#[derive(Clone, Copy, Debug, Default)]
pub struct Quiet;

impl Progress for Quiet {
    fn begin(&mut self, _: &str, _: u64, _: u64) {}
    fn advance(&mut self, _: u64, _: &str) {}
    fn say(&mut self, _: &str) {}
    fn end(&mut self) {}
}
