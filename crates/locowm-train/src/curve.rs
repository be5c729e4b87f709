//! The learning-curve figure of a run, drawn in Rust from its logs (PNG and SVG), with a font
//! bundled in the binary so it renders on a machine without any fonts installed.

use std::path::Path;

use plotters::prelude::*;

pub use locowm_eval::figures::{FONT_FAMILY, register_bundled_font};

use crate::error::TrainError;
use crate::log::LogTable;

/// One line of a panel: its points, legend (empty: none) and colour.
type Series = (Vec<(f64, f64)>, &'static str, RGBColor);

/// One panel: a title, its series, the y range it is clipped to and whether the axis is
/// logarithmic.
struct Panel {
    title: &'static str,
    series: Vec<Series>,
    clip: Option<(f64, f64)>,
    log: bool,
    /// A vertical marker (the selected iteration).
    mark: Option<f64>,
}

fn points(table: &LogTable, x: &str, y: &str) -> Vec<(f64, f64)> {
    match (table.column(x), table.column(y)) {
        (Some(xs), Some(ys)) => xs.into_iter().zip(ys).filter(|(_, v)| v.is_finite()).collect(),
        _ => Vec::new(),
    }
}

/// Draws `stem.png` and `stem.svg`: mean return, episode length, the stage's own panel (Stage
/// 1: the substate models' held-out R²; Stage 2: the residual's RMS), action std, learning rate,
/// the curricula (logs that have them), and (with `validation`, the run's `validation.csv`)
/// the validation tracking error with the selected iteration marked, or under the task-return
/// rule the tracking error and the task returns, each against the iteration, in two rows of
/// three or four panels. Non-finite values are left out.
pub fn learning_curve(table: &LogTable, validation: Option<&LogTable>, stem: &Path) -> Result<(), TrainError> {
    register_bundled_font();
    let it = "iteration";
    let mut panels = vec![
        Panel {
            title: "mean return (last 100 episodes)",
            series: vec![(points(table, it, "mean_return"), "", BLUE)],
            clip: None,
            log: false,
            mark: None,
        },
        Panel {
            title: "mean episode length (steps)",
            series: vec![(points(table, it, "mean_length"), "", BLUE)],
            clip: None,
            log: false,
            mark: None,
        },
        Panel {
            title: "action std",
            series: vec![(points(table, it, "action_std"), "", BLUE)],
            clip: None,
            log: false,
            mark: None,
        },
        Panel {
            title: "learning rate (log10)",
            series: vec![(points(table, it, "learning_rate"), "", BLUE)],
            clip: None,
            log: true,
            mark: None,
        },
    ];
    // the stage's own panel: Stage 1's substate models, Stage 2's residual, none for End-to-End
    if table.column("wm_r2_gravity_h5").is_some() {
        panels.insert(
            2,
            Panel {
                title: "substate models: held-out R² (clipped at −0.2)",
                series: vec![
                    (
                        points(table, it, "wm_r2_gravity_h5"),
                        "world model, 5-step gravity",
                        BLUE,
                    ),
                    (points(table, it, "recon_r2_gravity"), "Recon, current gravity", RED),
                ],
                clip: Some((-0.2, 1.0)),
                log: false,
                mark: None,
            },
        );
    } else if table.column("residual_rms").is_some() {
        panels.insert(
            2,
            Panel {
                title: "adapter: residual RMS (raw action units)",
                series: vec![(points(table, it, "residual_rms"), "", BLUE)],
                clip: None,
                log: false,
                mark: None,
            },
        );
    }
    // logs written before the curricula were logged have no such columns
    if table.column("cmd_level_x").is_some() {
        panels.push(Panel {
            title: "curricula: command level vx (blue), terrain row / top row (red)",
            series: vec![
                (points(table, it, "cmd_level_x"), "", BLUE),
                (points(table, it, "terrain_level"), "", RED),
            ],
            clip: Some((0.0, 1.0)),
            log: false,
            mark: None,
        });
    }
    if let Some(v) = validation {
        let pts = points(v, it, "e_track_mean");
        let falls = v.column("falls").unwrap_or_default();
        let best = pts
            .iter()
            .zip(&falls)
            .filter(|(_, f)| **f == 0.0)
            .min_by(|a, b| a.0.1.total_cmp(&b.0.1))
            .map(|(p, _)| p.0);
        let task = v.column("task_return_start").is_some();
        panels.push(Panel {
            title: if task {
                "validation: flat tracking RMS (m/s)"
            } else {
                "validation: flat tracking RMS (m/s), selected dashed"
            },
            series: vec![(pts, "", BLUE)],
            clip: None,
            log: false,
            mark: (!task).then_some(best).flatten(),
        });
        if task {
            panels.push(Panel {
                title: "validation: task return, curricula at start (blue) / top (red)",
                series: vec![
                    (points(v, it, "task_return_start"), "", BLUE),
                    (points(v, it, "task_return_top"), "", RED),
                ],
                clip: None,
                log: false,
                mark: None,
            });
        }
    }
    let png = stem.with_extension("png");
    let svg = stem.with_extension("svg");
    // two rows of panels, three or four columns
    let columns = panels.len().div_ceil(2).max(3);
    let size = (500 * columns as u32, 860);
    draw(BitMapBackend::new(&png, size).into_drawing_area(), &panels).map_err(|e| figure_err(&png, e))?;
    draw(SVGBackend::new(&svg, size).into_drawing_area(), &panels).map_err(|e| figure_err(&svg, e))?;
    Ok(())
}

fn figure_err(path: &Path, e: impl std::fmt::Display) -> TrainError {
    TrainError::run_dir(path, format!("drawing the learning curve: {e}"))
}

type DrawResult<DB> = Result<(), DrawingAreaErrorKind<<DB as DrawingBackend>::ErrorType>>;

fn draw<DB: DrawingBackend>(root: DrawingArea<DB, plotters::coord::Shift>, panels: &[Panel]) -> DrawResult<DB> {
    root.fill(&WHITE)?;
    let areas = root.split_evenly((2, panels.len().div_ceil(2).max(3)));
    for (p, area) in panels.iter().zip(areas.iter()) {
        let series: Vec<Series> = p
            .series
            .iter()
            .map(|(pts, label, colour)| {
                let pts = pts
                    .iter()
                    .filter(|(_, y)| !p.log || *y > 0.0)
                    .map(|&(x, y)| {
                        let y = if p.log { y.log10() } else { y };
                        (x, p.clip.map_or(y, |(lo, hi)| y.clamp(lo, hi)))
                    })
                    .collect();
                (pts, *label, *colour)
            })
            .collect();
        let all = series.iter().flat_map(|s| s.0.iter());
        let (x_max, lo, hi) = all.fold((1.0f64, f64::INFINITY, f64::NEG_INFINITY), |(x, a, b), q| {
            (x.max(q.0), a.min(q.1), b.max(q.1))
        });
        let (lo, hi) = if lo.is_finite() { (lo, hi) } else { (0.0, 1.0) };
        // a constant series (a capped learning rate) gets a visible band around its value
        let pad = if hi - lo > 1e-9 {
            (hi - lo) * 0.05
        } else {
            0.05 * hi.abs().max(1e-3)
        };
        // enough decimals that neighbouring labels differ
        let decimals = (2.0 - (hi - lo + 2.0 * pad).log10().floor()).clamp(0.0, 8.0) as usize;
        let mut chart = ChartBuilder::on(area)
            .caption(p.title, (FONT_FAMILY, 18))
            .margin(12)
            .x_label_area_size(36)
            .y_label_area_size(64)
            .build_cartesian_2d(0.0..x_max, (lo - pad)..(hi + pad))?;
        chart
            .configure_mesh()
            .x_desc("iteration")
            .x_label_formatter(&|x| format!("{x:.0}"))
            .label_style((FONT_FAMILY, 13))
            .axis_desc_style((FONT_FAMILY, 13))
            .y_label_formatter(&|y| format!("{y:.decimals$}"))
            .draw()?;
        for (pts, label, colour) in series {
            let s = chart.draw_series(LineSeries::new(pts, &colour))?;
            if !label.is_empty() {
                s.label(label)
                    .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], colour));
            }
        }
        if let Some(x) = p.mark {
            chart.draw_series(DashedLineSeries::new(
                vec![(x, lo - pad), (x, hi + pad)],
                6,
                4,
                BLACK.into(),
            ))?;
        }
        if p.series.iter().any(|s| !s.1.is_empty()) {
            chart
                .configure_series_labels()
                .label_font((FONT_FAMILY, 13))
                .background_style(WHITE.mix(0.8))
                .border_style(BLACK)
                .draw()?;
        }
    }
    root.present()
}
