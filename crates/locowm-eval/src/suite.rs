//! One evaluation suite on several controllers, written out: `metrics.json` (the raw trials
//! and the aggregates), `metrics.csv`, `table.md` and `table.tex`. The CLI's `eval` and
//! `reproduce-tables` both call [`run_suite`].

use std::path::{Path, PathBuf};
use std::time::Instant;

use locowm_nn::atomic_write;
use locowm_sim::RobotModel;
use serde::Serialize;

use crate::accel::{AccelRow, accel_csv, accel_latex, accel_markdown, accel_rows, run_accel};
use crate::checkpoint::LoadedController;
use crate::figures::{AccelFigure, PushEnvelopeFigure, PushPolarFigure, write_png_svg};
use crate::protocol::{EvalError, EvalOptions, run_flat, run_leveling, run_success};
use crate::push::{PushMap, push_csv, push_latex, push_map, push_markdown, run_push};
use crate::report::{
    MethodTrials, Report, Suite, flat_csv, flat_latex, flat_markdown, leveling_csv, leveling_latex, leveling_markdown,
    leveling_rows, success_csv, success_latex, success_markdown, success_rows,
};

/// Why a suite did not complete.
#[derive(Debug, thiserror::Error)]
pub enum SuiteError {
    /// A protocol refused a controller or the options.
    #[error("{}: {source}", dir.display())]
    Protocol {
        /// The controller's checkpoint directory.
        dir: PathBuf,
        /// The cause.
        #[source]
        source: EvalError,
    },
    /// An output file could not be written.
    #[error("{0}")]
    Io(#[from] std::io::Error),
    /// A figure could not be drawn or written.
    #[error("{0}")]
    Figure(#[from] crate::figures::FigureError),
}

/// What a suite wrote.
#[derive(Clone, Debug)]
pub struct SuiteOutput {
    /// The Markdown table.
    pub markdown: String,
    /// Wall time, s.
    pub wall_s: f32,
}

/// Progress of a suite: `(method label, steps done, steps in all)`.
pub type SuiteProgress<'a> = &'a mut dyn FnMut(&str, usize, usize);

/// Each controller's counters over the suite (see `locowm_adapter::Controller::counters`),
/// gathered by `run_each`.
type Counters = Vec<(String, Vec<(&'static str, u64)>)>;

/// What every suite's files carry besides its own table: the controllers' counters and each
/// method's training budget.
struct Notes {
    counters: Counters,
    budgets: Vec<(String, String)>,
}

impl Notes {
    fn new(loaded: &[LoadedController]) -> Self {
        Self {
            counters: Vec::new(),
            budgets: loaded
                .iter()
                .map(|c| {
                    let b = c.manifest.as_ref().map_or_else(|| "–".into(), |m| m.budget());
                    (c.label.clone(), b)
                })
                .collect(),
        }
    }

    /// The budget line (Markdown) and its LaTeX comment.
    fn budget_line(&self) -> String {
        let parts: Vec<String> = self.budgets.iter().map(|(l, b)| format!("{l} {b}")).collect();
        format!(
            "Training environment steps behind each checkpoint (manifest `env_steps`): {}.",
            parts.join("; ")
        )
    }
}

/// The counters as JSON and as a Markdown note (empty when no controller counts anything).
fn counters_report(c: &Counters) -> (serde_json::Value, String) {
    let mut json = serde_json::Map::new();
    let mut md = String::new();
    for (label, list) in c {
        let obj: serde_json::Map<String, serde_json::Value> =
            list.iter().map(|(k, v)| (k.to_string(), (*v).into())).collect();
        json.insert(label.clone(), obj.into());
        let text: Vec<String> = list.iter().map(|(k, v)| format!("{k} {v}")).collect();
        md.push_str(&format!("\n{label}: {}.\n", text.join(", ")));
    }
    (json.into(), md)
}

/// Runs `suite` on every controller in `loaded`, one after the other, and writes its files
/// into `out`.
pub fn run_suite(
    suite: Suite,
    loaded: &mut [LoadedController],
    model: &RobotModel,
    opts: &EvalOptions,
    out: &Path,
    progress: SuiteProgress<'_>,
) -> Result<SuiteOutput, SuiteError> {
    let t0 = Instant::now();
    let mut notes = Notes::new(loaded);
    let n = &mut notes.counters;
    let files = match suite {
        Suite::Terrain | Suite::Flat => {
            let protocol = if suite == Suite::Flat { run_flat } else { run_leveling };
            let methods = run_methods(loaded, model, opts, progress, n, |c, m, o, p| protocol(c, m, o, p))?;
            let report = Report {
                suite,
                options: opts.clone(),
                wall_s: t0.elapsed().as_secs_f32(),
                methods,
            };
            if suite == Suite::Flat {
                let md = flat_markdown(&report);
                Files::new(
                    &report,
                    serde_json::json!({}),
                    &flat_csv(&report),
                    &md,
                    &flat_latex(&report),
                )
            } else {
                let (per_terrain, per_condition) = leveling_rows(&report);
                let md = leveling_markdown(&report);
                let rows = serde_json::json!({"per_terrain": per_terrain, "per_condition": per_condition});
                Files::new(&report, rows, &leveling_csv(&report), &md, &leveling_latex(&report))
            }
        }
        Suite::Success => {
            let methods = run_methods(loaded, model, opts, progress, n, |c, m, o, p| run_success(c, m, o, p))?;
            let report = Report {
                suite,
                options: opts.clone(),
                wall_s: t0.elapsed().as_secs_f32(),
                methods,
            };
            let md = success_markdown(&report);
            let rows = serde_json::json!({"per_terrain": success_rows(&report)});
            Files::new(&report, rows, &success_csv(&report), &md, &success_latex(&report))
        }
        Suite::Accel => {
            let results = run_each(loaded, model, opts, progress, n, |c, m, o, p| run_accel(c, m, o, p))?;
            let rows: Vec<AccelRow> = results.iter().flat_map(|(l, _, r)| accel_rows(l, r)).collect();
            let md = accel_markdown(&rows, opts);
            let traces: serde_json::Map<String, serde_json::Value> = results
                .iter()
                .map(|(l, _, r)| (l.clone(), serde_json::json!(r.traces)))
                .collect();
            let report = Report {
                suite,
                options: opts.clone(),
                wall_s: t0.elapsed().as_secs_f32(),
                methods: results
                    .iter()
                    .map(|(label, checkpoint, r)| MethodTrials {
                        label: label.clone(),
                        checkpoint: checkpoint.clone(),
                        trials: r.trials.clone(),
                    })
                    .collect(),
            };
            let files = Files::new(
                &report,
                serde_json::json!({"rows": rows, "traces": traces}),
                &accel_csv(&rows),
                &md,
                &accel_latex(&rows, opts),
            );
            let s = &opts.accel;
            for (label, _, r) in &results {
                let fig = AccelFigure {
                    method: label,
                    traces: &r.traces,
                    event: (s.hold_s, s.hold_s + s.event_s),
                };
                write_png_svg(&out.join(format!("accel-{}", file_label(label))), &fig)?;
            }
            files
        }
        Suite::Push => {
            let results = run_methods(loaded, model, opts, progress, n, |c, m, o, p| run_push(c, m, o, p))?;
            let maps: Vec<PushMap> = results
                .iter()
                .map(|m| push_map(&m.label, &opts.push, &m.trials))
                .collect();
            let md = push_markdown(&maps, opts);
            let report = Report {
                suite,
                options: opts.clone(),
                wall_s: t0.elapsed().as_secs_f32(),
                methods: results,
            };
            let files = Files::new(
                &report,
                serde_json::json!({"maps": maps}),
                &push_csv(&maps),
                &md,
                &push_latex(&maps, opts),
            );
            for m in &maps {
                write_png_svg(
                    &out.join(format!("push-{}", file_label(&m.method))),
                    &PushPolarFigure { map: m },
                )?;
            }
            write_png_svg(&out.join("push-envelopes"), &PushEnvelopeFigure { maps: &maps })?;
            files
        }
    };
    let markdown = files.write(out, &notes)?;
    Ok(SuiteOutput {
        markdown,
        wall_s: t0.elapsed().as_secs_f32(),
    })
}

/// A method label as a file-name part: ASCII letters, digits, `-` and `_` kept, the rest `_`.
pub fn file_label(label: &str) -> String {
    label
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '-' || c == '_' {
                c
            } else {
                '_'
            }
        })
        .collect()
}

fn run_methods<T>(
    loaded: &mut [LoadedController],
    model: &RobotModel,
    opts: &EvalOptions,
    progress: SuiteProgress<'_>,
    counters: &mut Counters,
    protocol: impl FnMut(
        &mut dyn locowm_adapter::Controller,
        RobotModel,
        &EvalOptions,
        &mut dyn FnMut(usize, usize),
    ) -> Result<Vec<T>, EvalError>,
) -> Result<Vec<MethodTrials<T>>, SuiteError> {
    Ok(run_each(loaded, model, opts, progress, counters, protocol)?
        .into_iter()
        .map(|(label, checkpoint, trials)| MethodTrials {
            label,
            checkpoint,
            trials,
        })
        .collect())
}

/// Runs `protocol` on each controller: `(label, checkpoint dir, result)`.
fn run_each<R>(
    loaded: &mut [LoadedController],
    model: &RobotModel,
    opts: &EvalOptions,
    progress: SuiteProgress<'_>,
    counters: &mut Counters,
    mut protocol: impl FnMut(
        &mut dyn locowm_adapter::Controller,
        RobotModel,
        &EvalOptions,
        &mut dyn FnMut(usize, usize),
    ) -> Result<R, EvalError>,
) -> Result<Vec<(String, String, R)>, SuiteError> {
    let mut out = Vec::new();
    for c in loaded {
        let label = c.label.clone();
        c.controller.reset();
        let before = c.controller.counters();
        // recordings are named by the method
        let mut o = opts.clone();
        if let Some(r) = &mut o.record {
            r.label = label.clone();
        }
        let r = protocol(c.controller.as_mut(), model.clone(), &o, &mut |done, total| {
            progress(&label, done, total)
        })
        .map_err(|source| SuiteError::Protocol {
            dir: c.dir.clone(),
            source,
        })?;
        let after = c.controller.counters();
        let delta: Vec<(&'static str, u64)> = after
            .iter()
            .map(|&(name, v)| (name, v - before.iter().find(|b| b.0 == name).map_or(0, |b| b.1)))
            .collect();
        if !delta.is_empty() {
            counters.push((label.clone(), delta));
        }
        out.push((label, c.dir.display().to_string(), r));
    }
    Ok(out)
}

/// A suite's four files before the notes are added.
struct Files {
    json: serde_json::Value,
    csv: String,
    md: String,
    tex: String,
}

impl Files {
    fn new<T: Serialize>(report: &Report<T>, rows: serde_json::Value, csv: &str, md: &str, tex: &str) -> Self {
        Self {
            json: serde_json::json!({"report": report, "aggregate": rows}),
            csv: csv.into(),
            md: md.into(),
            tex: tex.into(),
        }
    }

    /// Adds the notes (budgets; counters when any controller counted something) and writes
    /// `metrics.json`, `metrics.csv`, `table.md` and `table.tex`; returns the Markdown.
    fn write(mut self, out: &Path, notes: &Notes) -> Result<String, std::io::Error> {
        let budget = notes.budget_line();
        self.json["budgets"] = notes
            .budgets
            .iter()
            .map(|(l, b)| (l.clone(), serde_json::Value::from(b.as_str())))
            .collect::<serde_json::Map<_, _>>()
            .into();
        let (counters, counters_md) = counters_report(&notes.counters);
        if !notes.counters.is_empty() {
            self.json["counters"] = counters;
        }
        let md = format!(
            "{}
{budget}
{counters_md}",
            self.md
        );
        let tex = format!(
            "% {budget}
{}",
            self.tex
        );
        let text = serde_json::to_string_pretty(&self.json).expect("a report serialises");
        atomic_write(&out.join("metrics.json"), text.as_bytes())?;
        atomic_write(&out.join("metrics.csv"), self.csv.as_bytes())?;
        atomic_write(&out.join("table.md"), md.as_bytes())?;
        atomic_write(&out.join("table.tex"), tex.as_bytes())?;
        Ok(md)
    }
}
