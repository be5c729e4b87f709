//! The learning-curve figure of a run, drawn in Rust from its log (PNG and SVG), with a font
//! bundled in the binary so it renders on a machine without any fonts installed.

use std::path::Path;

use plotters::prelude::*;
use plotters::style::{FontStyle, register_font};

use crate::error::TrainError;
use crate::log::LogTable;

/// DejaVu Sans (Bitstream Vera licence, `fonts/DejaVuSans-LICENSE.txt`).
static FONT: &[u8] = include_bytes!("../fonts/DejaVuSans.ttf");
/// The family name the bundled font is registered under.
pub const FONT_FAMILY: &str = "locowm-sans";

/// Registers the bundled font with plotters (once per process).
pub fn register_bundled_font() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        // the bytes are a valid TrueType font, checked by the figure test
        let _ = register_font(FONT_FAMILY, FontStyle::Normal, FONT);
    });
}

/// The panels of the learning curve: log column, title, and whether the axis is logarithmic.
const PANELS: [(&str, &str, bool); 4] = [
    ("mean_return", "mean return (last 100 episodes)", false),
    ("action_std", "action std", false),
    ("learning_rate", "learning rate (log)", true),
    (
        "wm_r2_gravity_h5",
        "world model: held-out R², 5-step gravity (clipped at −1)",
        false,
    ),
];

/// Draws `stem.png` and `stem.svg` from `table`: one panel per column of [`PANELS`] that the
/// log has, against the iteration. Non-finite values are left out.
pub fn learning_curve(table: &LogTable, stem: &Path) -> Result<(), TrainError> {
    register_bundled_font();
    let png = stem.with_extension("png");
    let svg = stem.with_extension("svg");
    let size = (1200, 800);
    draw(BitMapBackend::new(&png, size).into_drawing_area(), table).map_err(|e| figure_err(&png, e))?;
    draw(SVGBackend::new(&svg, size).into_drawing_area(), table).map_err(|e| figure_err(&svg, e))?;
    Ok(())
}

fn figure_err(path: &Path, e: impl std::fmt::Display) -> TrainError {
    TrainError::run_dir(path, format!("drawing the learning curve: {e}"))
}

type DrawResult<DB> = Result<(), DrawingAreaErrorKind<<DB as DrawingBackend>::ErrorType>>;

fn draw<DB: DrawingBackend>(root: DrawingArea<DB, plotters::coord::Shift>, table: &LogTable) -> DrawResult<DB> {
    root.fill(&WHITE)?;
    let Some(iters) = table.column("iteration") else {
        return root.present();
    };
    let panels: Vec<_> = PANELS
        .iter()
        .filter_map(|(col, title, log)| table.column(col).map(|v| (*title, *log, v)))
        .collect();
    let areas = root.split_evenly((2, 2));
    let x_max = iters.last().copied().unwrap_or(1.0).max(1.0);
    for ((title, log, values), area) in panels.into_iter().zip(areas.iter()) {
        let pts: Vec<(f64, f64)> = iters
            .iter()
            .zip(&values)
            .filter(|(_, v)| v.is_finite() && (!log || **v > 0.0))
            .map(|(&x, &y)| (x, if log { y.log10() } else { y }))
            // an R² below −1 (the first, untrained iterations) would flatten the rest
            .map(|(x, y)| (x, if title.contains("R²") { y.max(-1.0) } else { y }))
            .collect();
        let (lo, hi) = pts
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), p| (a.min(p.1), b.max(p.1)));
        let (lo, hi) = if lo.is_finite() { (lo, hi) } else { (0.0, 1.0) };
        let pad = ((hi - lo) * 0.05).max(1e-6);
        // enough decimals that neighbouring labels differ
        let decimals = (2.0 - ((hi - lo).max(1e-9)).log10().floor()).clamp(0.0, 8.0) as usize;
        let mut chart = ChartBuilder::on(area)
            .caption(title, (FONT_FAMILY, 20))
            .margin(12)
            .x_label_area_size(36)
            .y_label_area_size(64)
            .build_cartesian_2d(0.0..x_max, (lo - pad)..(hi + pad))?;
        chart
            .configure_mesh()
            .x_desc("iteration")
            .x_label_formatter(&|x| format!("{x:.0}"))
            .label_style((FONT_FAMILY, 14))
            .axis_desc_style((FONT_FAMILY, 14))
            .y_label_formatter(&|y| {
                if log {
                    format!("1e{y:.1}")
                } else {
                    format!("{y:.decimals$}")
                }
            })
            .draw()?;
        chart.draw_series(LineSeries::new(pts, &BLUE))?;
    }
    root.present()
}
