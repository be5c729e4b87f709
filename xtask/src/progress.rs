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

/// The line a hidden bar (no terminal, e.g. a run under `nohup`) prints instead of drawing:
/// one each time the position crosses a 5 % step, with the elapsed time and the time left at
/// the rate since `start` (the position the bar began at, so a resumed run's estimate is its own).
pub(crate) fn plain_line(
    label: &str,
    start: u64,
    prev: u64,
    pos: u64,
    total: u64,
    elapsed: std::time::Duration,
    msg: &str,
) -> Option<String> {
    if total == 0 || pos <= prev || pos * 20 / total <= prev * 20 / total {
        return None;
    }
    let hms = |s: u64| format!("{}:{:02}:{:02}", s / 3600, s / 60 % 60, s % 60);
    let secs = elapsed.as_secs();
    let left = match pos.checked_sub(start) {
        Some(d) if d > 0 => hms((elapsed.as_secs_f64() * total.saturating_sub(pos) as f64 / d as f64) as u64),
        _ => "?".into(),
    };
    let mut line = format!(
        "{label}: {pos}/{total} ({}%), {} elapsed, {left} left",
        pos * 100 / total,
        hms(secs)
    );
    if !msg.is_empty() {
        line.push_str(", ");
        line.push_str(msg);
    }
    Some(line)
}

/// One bar per phase of a library run.
#[derive(Debug, Default)]
pub(crate) struct Bars {
    bar: Option<indicatif::ProgressBar>,
    /// The phase's label, start position and last position (for [`plain_line`]).
    label: String,
    start: u64,
    pos: u64,
}

impl Progress for Bars {
    fn begin(&mut self, label: &str, total: u64, done: u64) {
        self.end();
        self.bar = Some(bar(total, done, label));
        (self.label, self.start, self.pos) = (label.to_string(), done, done);
    }
    fn advance(&mut self, pos: u64, msg: &str) {
        if let Some(b) = &self.bar {
            b.set_position(pos);
            if !msg.is_empty() {
                b.set_message(msg.to_string());
            }
            if b.is_hidden() {
                let total = b.length().unwrap_or(0);
                if let Some(l) = plain_line(&self.label, self.start, self.pos, pos, total, b.elapsed(), msg) {
                    eprintln!("{l}");
                }
            }
            self.pos = pos;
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
    let mut last = 0u64;
    move |done, total, msg| {
        let b = current.get_or_insert_with(|| {
            last = 0;
            bar(total, 0, "iterations")
        });
        b.set_position(done);
        b.set_message(msg.to_string());
        if b.is_hidden()
            && let Some(l) = plain_line("iterations", 0, last, done, total, b.elapsed(), msg)
        {
            eprintln!("{l}");
        }
        last = done;
        if done >= total {
            b.finish_and_clear();
            current = None;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::plain_line;
    use std::time::Duration;

    #[test]
    fn a_hidden_bar_prints_a_line_per_five_percent() {
        let at = |prev, pos| plain_line("stage 1", 0, prev, pos, 1000, Duration::from_secs(600), "");
        assert_eq!(at(0, 49), None);
        assert_eq!(
            at(49, 50).as_deref(),
            Some("stage 1: 50/1000 (5%), 0:10:00 elapsed, 3:10:00 left")
        );
        assert_eq!(at(50, 99), None);
        assert_eq!(at(50, 50), None, "no move, no line");
        // one line even when an advance skips several steps
        assert!(at(0, 300).unwrap().starts_with("stage 1: 300/1000 (30%)"));
        // a resumed run's estimate uses its own rate: 100 iterations in 10 min, 400 to go
        let resumed = plain_line("stage 1", 500, 599, 600, 1000, Duration::from_secs(600), "lr 1e-4").unwrap();
        assert_eq!(
            resumed,
            "stage 1: 600/1000 (60%), 0:10:00 elapsed, 0:40:00 left, lr 1e-4"
        );
        assert_eq!(plain_line("x", 0, 0, 1, 0, Duration::ZERO, ""), None, "no total");
        assert_eq!(
            plain_line("x", 5, 0, 5, 5, Duration::ZERO, "").unwrap(),
            "x: 5/5 (100%), 0:00:00 elapsed, ? left"
        );
    }
}
