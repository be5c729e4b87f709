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

type Counters = Vec<(String, Vec<(&'static str, u64)>)>;

thread_local! {
    /// The controllers' counters over the suite running on this thread (see
    /// `locowm_adapter::Controller::counters`), gathered by `run_each`.
    static COUNTERS: std::cell::RefCell<Counters> = const { std::cell::RefCell::new(Vec::new()) };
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
    COUNTERS.with(|cell| cell.borrow_mut().clear());
    let markdown = match suite {
        Suite::Terrain | Suite::Flat => {
            let protocol = if suite == Suite::Flat { run_flat } else { run_leveling };
            let methods = run_methods(loaded, model, opts, progress, |c, m, o, p| protocol(c, m, o, p))?;
            let report = Report {
                suite,
                options: opts.clone(),
                wall_s: t0.elapsed().as_secs_f32(),
                methods,
            };
            if suite == Suite::Flat {
                let md = flat_markdown(&report);
                write_all(
                    out,
                    &report,
                    serde_json::json!({}),
                    &flat_csv(&report),
                    &md,
                    &flat_latex(&report),
                )?;
                md
            } else {
                let (per_terrain, per_condition) = leveling_rows(&report);
                let md = leveling_markdown(&report);
                let rows = serde_json::json!({"per_terrain": per_terrain, "per_condition": per_condition});
                write_all(
                    out,
                    &report,
                    rows,
                    &leveling_csv(&report),
                    &md,
                    &leveling_latex(&report),
                )?;
                md
            }
        }
        Suite::Success => {
            let methods = run_methods(loaded, model, opts, progress, |c, m, o, p| run_success(c, m, o, p))?;
            let report = Report {
                suite,
                options: opts.clone(),
                wall_s: t0.elapsed().as_secs_f32(),
                methods,
            };
            let md = success_markdown(&report);
            let rows = serde_json::json!({"per_terrain": success_rows(&report)});
            write_all(out, &report, rows, &success_csv(&report), &md, &success_latex(&report))?;
            md
        }
        Suite::Accel => {
            let results = run_each(loaded, model, opts, progress, |c, m, o, p| run_accel(c, m, o, p))?;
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
            write_all(
                out,
                &report,
                serde_json::json!({"rows": rows, "traces": traces}),
                &accel_csv(&rows),
                &md,
                &accel_latex(&rows, opts),
            )?;
            let s = &opts.accel;
            for (label, _, r) in &results {
                let fig = AccelFigure {
                    method: label,
                    traces: &r.traces,
                    event: (s.hold_s, s.hold_s + s.event_s),
                };
                write_png_svg(&out.join(format!("accel-{}", file_label(label))), &fig)?;
            }
            md
        }
        Suite::Push => {
            let results = run_methods(loaded, model, opts, progress, |c, m, o, p| run_push(c, m, o, p))?;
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
            write_all(
                out,
                &report,
                serde_json::json!({"maps": maps}),
                &push_csv(&maps),
                &md,
                &push_latex(&maps, opts),
            )?;
            for m in &maps {
                write_png_svg(
                    &out.join(format!("push-{}", file_label(&m.method))),
                    &PushPolarFigure { map: m },
                )?;
            }
            write_png_svg(&out.join("push-envelopes"), &PushEnvelopeFigure { maps: &maps })?;
            md
        }
    };
    let (json, note) = COUNTERS.with(|cell| counters_report(&cell.borrow()));
    let markdown = if note.is_empty() {
        markdown
    } else {
        // the counters go beside the tables: into metrics.json and after the Markdown table
        let path = out.join("metrics.json");
        let mut v: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&path)?).map_err(std::io::Error::other)?;
        v["counters"] = json;
        atomic_write(
            &path,
            serde_json::to_string_pretty(&v).expect("JSON serialises").as_bytes(),
        )?;
        let md = format!("{markdown}{note}");
        atomic_write(&out.join("table.md"), md.as_bytes())?;
        md
    };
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
    protocol: impl FnMut(
        &mut dyn locowm_adapter::Controller,
        RobotModel,
        &EvalOptions,
        &mut dyn FnMut(usize, usize),
    ) -> Result<Vec<T>, EvalError>,
) -> Result<Vec<MethodTrials<T>>, SuiteError> {
    Ok(run_each(loaded, model, opts, progress, protocol)?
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
        let r = protocol(c.controller.as_mut(), model.clone(), opts, &mut |done, total| {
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
            COUNTERS.with(|cell| cell.borrow_mut().push((label.clone(), delta)));
        }
        out.push((label, c.dir.display().to_string(), r));
    }
    Ok(out)
}

fn write_all<T: Serialize>(
    out: &Path,
    report: &Report<T>,
    rows: serde_json::Value,
    csv: &str,
    md: &str,
    tex: &str,
) -> Result<(), std::io::Error> {
    let json = serde_json::json!({"report": report, "aggregate": rows});
    let text = serde_json::to_string_pretty(&json).expect("a report serialises");
    atomic_write(&out.join("metrics.json"), text.as_bytes())?;
    atomic_write(&out.join("metrics.csv"), csv.as_bytes())?;
    atomic_write(&out.join("table.md"), md.as_bytes())?;
    atomic_write(&out.join("table.tex"), tex.as_bytes())
}
