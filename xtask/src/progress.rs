//! Progress bars (indicatif) behind the libraries' [`Progress`] trait.

use locowm_train::Progress;

/// A progress bar over `total` steps starting at `done`, hidden when stderr is not a
/// terminal.
pub(crate) fn bar(total: u64, done: u64, label: &str) -> indicatif::ProgressBar {
    let bar = indicatif::ProgressBar::new(total);
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "{prefix:>16} {bar:30} {pos}/{len}  {elapsed_precise}<{eta_precise}  {msg}",
        )
        .expect("static template"),
    );
    bar.set_prefix(label.to_string());
    bar.set_position(done);
    bar
}

/// Prints a line above the bar, or to stderr when the bar is hidden (no terminal).
pub(crate) fn say(bar: &indicatif::ProgressBar, m: &str) {
    if bar.is_hidden() {
        eprintln!("{m}")
    } else {
        bar.println(m)
    }
}

/// One bar per phase of a library run.
#[derive(Debug, Default)]
pub(crate) struct Bars {
    bar: Option<indicatif::ProgressBar>,
}

impl Progress for Bars {
    fn begin(&mut self, label: &str, total: u64, done: u64) {
        self.end();
        self.bar = Some(bar(total, done, label));
    }
    fn advance(&mut self, pos: u64, msg: &str) {
        if let Some(b) = &self.bar {
            b.set_position(pos);
            if !msg.is_empty() {
                b.set_message(msg.to_string());
            }
        }
    }
    fn say(&mut self, line: &str) {
        match &self.bar {
            Some(b) => say(b, line),
            None => eprintln!("{line}"),
        }
    }
    fn end(&mut self) {
        if let Some(b) = self.bar.take() {
            b.finish();
        }
    }
}

/// A `(done, total, message)` callback over an "iterations" bar made on the first call and
/// cleared when `done` reaches `total` (a new bar follows for the next run).
pub(crate) fn iterations_bar() -> impl FnMut(u64, u64, &str) + Send {
    let mut current: Option<indicatif::ProgressBar> = None;
    move |done, total, msg| {
        let b = current.get_or_insert_with(|| bar(total, 0, "iterations"));
        b.set_position(done);
        b.set_message(msg.to_string());
        if done >= total {
            b.finish_and_clear();
            current = None;
        }
    }
}
