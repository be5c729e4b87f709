//! One evaluation suite on several controllers, written out: `metrics.json` (the raw trials
//! and the aggregates), `metrics.csv`, `table.md` and `table.tex`. The CLI's `eval` and
//! `reproduce-tables` both call [`run_suite`].

use std::path::{Path, PathBuf};
use std::time::Instant;

use locowm_nn::atomic_write;
use locowm_sim::RobotModel;
use serde::Serialize;

use crate::checkpoint::LoadedController;
use crate::protocol::{EvalError, EvalOptions, run_flat, run_leveling, run_success};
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
    };
    Ok(SuiteOutput {
        markdown,
        wall_s: t0.elapsed().as_secs_f32(),
    })
}

fn run_methods<T>(
    loaded: &mut [LoadedController],
    model: &RobotModel,
    opts: &EvalOptions,
    progress: SuiteProgress<'_>,
    mut protocol: impl FnMut(
        &mut dyn locowm_adapter::Controller,
        RobotModel,
        &EvalOptions,
        &mut dyn FnMut(usize, usize),
    ) -> Result<Vec<T>, EvalError>,
) -> Result<Vec<MethodTrials<T>>, SuiteError> {
    let mut methods = Vec::new();
    for c in loaded {
        let label = c.label.clone();
        let trials = protocol(c.controller.as_mut(), model.clone(), opts, &mut |done, total| {
            progress(&label, done, total)
        })
        .map_err(|source| SuiteError::Protocol {
            dir: c.dir.clone(),
            source,
        })?;
        methods.push(MethodTrials {
            label: c.label.clone(),
            checkpoint: c.dir.display().to_string(),
            trials,
        });
    }
    Ok(methods)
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
