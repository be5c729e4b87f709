//! Figures drawn in Rust with plotters (PNG and SVG), with a font bundled in the binary so they
//! render on a machine without any fonts installed: the acceleration-compensation traces and
//! scatter, the push-recovery polar maps and their 50 % envelopes.

use std::path::Path;

use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::{FontStyle, register_font};

/// DejaVu Sans (Bitstream Vera licence, `fonts/DejaVuSans-LICENSE.txt`).
static FONT: &[u8] = include_bytes!("../fonts/DejaVuSans.ttf");
/// The family name the bundled font is registered under.
pub const FONT_FAMILY: &str = "locowm-sans";

/// Registers the bundled font with plotters (once per process).
pub fn register_bundled_font() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        // the bytes are a valid TrueType font; the figure tests draw text with it
        let _ = register_font(FONT_FAMILY, FontStyle::Normal, FONT);
    });
}

/// Why a figure was not written.
#[derive(Debug, thiserror::Error)]
#[error("{path}: {message}")]
pub struct FigureError {
    /// The file.
    pub path: String,
    /// What plotters said.
    pub message: String,
}

fn err(path: &Path, e: impl std::fmt::Display) -> FigureError {
    FigureError {
        path: path.display().to_string(),
        message: e.to_string(),
    }
}

/// Line colours, one per method or series.
pub const PALETTE: [RGBColor; 8] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
];

/// A figure that can draw itself on any plotters backend.
pub trait Figure {
    /// Pixel size.
    fn size(&self) -> (u32, u32);
    /// Draws into `root`.
    fn draw<DB: DrawingBackend>(&self, root: DrawingArea<DB, Shift>) -> Result<(), String>;
}

/// Writes `fig` to `<stem>.png` and `<stem>.svg`, each drawn into a temporary file and
/// renamed into place.
pub fn write_png_svg(stem: &Path, fig: &impl Figure) -> Result<(), FigureError> {
    register_bundled_font();
    // a suite draws its figures before it writes its tables, into an output folder that may
    // not exist yet (`reproduce-tables --out <new dir>` failed on the accel figures, session 12)
    if let Some(dir) = stem.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(|e| err(dir, e))?;
    }
    for ext in ["png", "svg"] {
        let path = stem.with_extension(ext);
        let tmp = stem.with_extension(format!("tmp.{ext}"));
        if ext == "png" {
            fig.draw(BitMapBackend::new(&tmp, fig.size()).into_drawing_area())
        } else {
            fig.draw(SVGBackend::new(&tmp, fig.size()).into_drawing_area())
        }
        .map_err(|e| {
            let _ = std::fs::remove_file(&tmp);
            err(&path, e)
        })?;
        std::fs::rename(&tmp, &path).map_err(|e| err(&path, e))?;
    }
    Ok(())
}

fn s<E: std::fmt::Debug>(e: E) -> String {
    format!("{e:?}")
}

fn range(vals: impl Iterator<Item = f32>, pad: f32) -> (f32, f32) {
    let (lo, hi) = vals
        .filter(|v| v.is_finite())
        .fold((f32::INFINITY, f32::NEG_INFINITY), |(a, b), v| (a.min(v), b.max(v)));
    if !lo.is_finite() {
        return (-1.0, 1.0);
    }
    let span = (hi - lo).max(1e-3);
    (lo - pad * span, hi + pad * span)
}

/// One method's acceleration-compensation traces: per profile, v_cmd and v_x, pitch and θ*
/// against time, and g·tan θ against a_x (the steps profile's first acceleration event, the
/// whole triangle wave) with the y = x line.
#[derive(Debug)]
pub struct AccelFigure<'a> {
    /// Method label.
    pub method: &'a str,
    /// The traces, in profile order.
    pub traces: &'a [crate::accel::AccelTrace],
    /// `(start, end)` s of the steps profile's first acceleration event.
    pub event: (f32, f32),
}

impl Figure for AccelFigure<'_> {
    fn size(&self) -> (u32, u32) {
        (1500, 820)
    }

    fn draw<DB: DrawingBackend>(&self, root: DrawingArea<DB, Shift>) -> Result<(), String> {
        root.fill(&WHITE).map_err(s)?;
        let (title, body) = root.split_vertically(40);
        title
            .draw_text(
                &format!("{}: acceleration compensation (flat ground, payload on)", self.method),
                &(FONT_FAMILY, 20).into_font().color(&BLACK),
                (20, 10),
            )
            .map_err(s)?;
        let rows = body.split_evenly((self.traces.len().max(1), 3));
        for (r, tr) in self.traces.iter().enumerate() {
            let name = tr.profile.map_or("?", |p| p.name());
            let t_end = tr.t.last().copied().unwrap_or(1.0);
            let v = [(&tr.v_cmd[..], "v_cmd", BLACK), (&tr.v_x[..], "v_x", PALETTE[0])];
            time_panel(&rows[3 * r], &format!("{name}: v_cmd and v_x (m/s)"), &tr.t, t_end, &v)?;
            let p = [
                (&tr.ideal_pitch_deg[..], "θ*", BLACK),
                (&tr.pitch_deg[..], "θ", PALETTE[3]),
            ];
            time_panel(
                &rows[3 * r + 1],
                &format!("{name}: pitch θ and ideal θ* (°)"),
                &tr.t,
                t_end,
                &p,
            )?;
            // scatter
            let in_event = |t: f32| r > 0 || (t >= self.event.0 && t < self.event.1);
            let sc: Vec<(f32, f32)> =
                tr.t.iter()
                    .zip(tr.a_x.iter().zip(&tr.g_tan_pitch))
                    .filter(|(t, (a, g))| in_event(**t) && a.is_finite() && g.is_finite())
                    .map(|(_, (a, g))| (*a, *g))
                    .collect();
            let (lo, hi) = range(sc.iter().flat_map(|p| [p.0, p.1]), 0.08);
            let what = if r == 0 {
                format!(
                    "{name}: g·tanθ vs a_x, {:.1}–{:.1} s (m/s²)",
                    self.event.0, self.event.1
                )
            } else {
                format!("{name}: g·tanθ vs a_x, whole run (m/s²)")
            };
            let mut c = ChartBuilder::on(&rows[3 * r + 2])
                .caption(what, (FONT_FAMILY, 15))
                .margin(8)
                .x_label_area_size(28)
                .y_label_area_size(44)
                .build_cartesian_2d(lo..hi, lo..hi)
                .map_err(s)?;
            c.configure_mesh()
                .x_desc("a_x")
                .label_style((FONT_FAMILY, 12))
                .draw()
                .map_err(s)?;
            c.draw_series(LineSeries::new([(lo, lo), (hi, hi)], BLACK.mix(0.6)))
                .map_err(s)?
                .label("y = x")
                .legend(|(x, y)| PathElement::new([(x, y), (x + 16, y)], BLACK.mix(0.6)));
            c.draw_series(sc.iter().map(|&p| Circle::new(p, 2, PALETTE[0].filled())))
                .map_err(s)?;
            c.configure_series_labels()
                .label_font((FONT_FAMILY, 12))
                .background_style(WHITE.mix(0.8))
                .border_style(BLACK)
                .draw()
                .map_err(s)?;
        }
        root.present().map_err(s)
    }
}

/// One panel of signals against time `t` (0 … `t_end`), each `(values, legend, colour)`.
fn time_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    caption: &str,
    t: &[f32],
    t_end: f32,
    series: &[(&[f32], &str, RGBColor)],
) -> Result<(), String> {
    let (lo, hi) = range(series.iter().flat_map(|(v, _, _)| v.iter().copied()), 0.08);
    let mut c = ChartBuilder::on(area)
        .caption(caption, (FONT_FAMILY, 15))
        .margin(8)
        .x_label_area_size(28)
        .y_label_area_size(44)
        .build_cartesian_2d(0f32..t_end, lo..hi)
        .map_err(s)?;
    c.configure_mesh()
        .x_desc("t (s)")
        .label_style((FONT_FAMILY, 12))
        .draw()
        .map_err(s)?;
    for &(values, label, colour) in series {
        let pts: Vec<(f32, f32)> = t.iter().copied().zip(values.iter().copied()).collect();
        c.draw_series(LineSeries::new(pts, colour.stroke_width(2)))
            .map_err(s)?
            .label(label)
            .legend(move |(x, y)| PathElement::new([(x, y), (x + 16, y)], colour));
    }
    c.configure_series_labels()
        .label_font((FONT_FAMILY, 12))
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()
        .map_err(s)
}

/// Success rate → colour: red (0) through yellow (0.5) to green (1).
pub fn success_colour(rate: f32) -> RGBColor {
    let r = rate.clamp(0.0, 1.0);
    if r < 0.5 {
        RGBColor(215, (40.0 + 360.0 * r) as u8, 40)
    } else {
        RGBColor((215.0 - 350.0 * (r - 0.5)) as u8, 220, (40.0 + 40.0 * (r - 0.5)) as u8)
    }
}

/// Polar → plot coordinates: forward up, left to the left.
fn polar(deg: f32, radius: f32) -> (f32, f32) {
    let a = deg.to_radians();
    (-radius * a.sin(), radius * a.cos())
}

fn draw_polar_axes<DB: DrawingBackend>(
    c: &mut ChartContext<
        '_,
        DB,
        Cartesian2d<plotters::coord::types::RangedCoordf32, plotters::coord::types::RangedCoordf32>,
    >,
    forces: &[f32],
    r_max: f32,
) -> Result<(), String> {
    for &f in forces {
        let ring: Vec<(f32, f32)> = (0..=72).map(|k| polar(5.0 * k as f32, f)).collect();
        c.draw_series(LineSeries::new(ring, BLACK.mix(0.25))).map_err(s)?;
        c.draw_series([Text::new(format!("{f:.0}"), polar(0.0, f), (FONT_FAMILY, 11))])
            .map_err(s)?;
    }
    for (deg, label) in [(0.0, "forward"), (90.0, "left"), (180.0, "back"), (270.0, "right")] {
        c.draw_series(LineSeries::new([(0.0, 0.0), polar(deg, r_max)], BLACK.mix(0.25)))
            .map_err(s)?;
        let p = polar(deg, r_max * 1.08);
        c.draw_series([Text::new(label, (p.0 - 0.06 * r_max, p.1), (FONT_FAMILY, 13))])
            .map_err(s)?;
    }
    Ok(())
}

/// One method's polar success map: direction as angle (forward up, left to the left), force
/// as radius, success rate as colour, the 50 % envelope drawn.
#[derive(Debug)]
pub struct PushPolarFigure<'a> {
    /// The map.
    pub map: &'a crate::push::PushMap,
}

impl Figure for PushPolarFigure<'_> {
    fn size(&self) -> (u32, u32) {
        (760, 800)
    }

    fn draw<DB: DrawingBackend>(&self, root: DrawingArea<DB, Shift>) -> Result<(), String> {
        let m = self.map;
        root.fill(&WHITE).map_err(s)?;
        let nf = m.forces_n.len();
        let step = if nf > 1 {
            m.forces_n[1] - m.forces_n[0]
        } else {
            m.forces_n[0]
        };
        let r_max = m.forces_n[nf - 1] + step / 2.0;
        let lim = r_max * 1.2;
        let mut c = ChartBuilder::on(&root)
            .caption(
                format!("{}: push success (radius: force, N; 50 % envelope in black)", m.method),
                (FONT_FAMILY, 17),
            )
            .margin(12)
            .build_cartesian_2d(-lim..lim, -lim..lim)
            .map_err(s)?;
        let nd = m.directions_deg.len();
        let half = 180.0 / nd as f32;
        for (d, row) in m.rate.iter().enumerate() {
            let a = m.directions_deg[d];
            for (k, &rate) in row.iter().enumerate() {
                let (r0, r1) = ((m.forces_n[k] - step / 2.0).max(0.0), m.forces_n[k] + step / 2.0);
                let arc = |r: f32| (0..=8).map(move |j| polar(a - half + 2.0 * half * j as f32 / 8.0, r));
                let mut poly: Vec<(f32, f32)> = arc(r0).collect();
                poly.extend(arc(r1).collect::<Vec<_>>().into_iter().rev());
                c.draw_series([Polygon::new(poly, success_colour(rate).filled())])
                    .map_err(s)?;
            }
        }
        draw_polar_axes(&mut c, &m.forces_n, r_max)?;
        let mut env: Vec<(f32, f32)> = m
            .envelope
            .iter()
            .zip(&m.directions_deg)
            .map(|(e, &a)| polar(a, e.radius()))
            .collect();
        if let Some(&first) = env.first() {
            env.push(first);
        }
        c.draw_series(LineSeries::new(env, BLACK.stroke_width(3))).map_err(s)?;
        // colour key, bottom left
        for k in 0..=10 {
            let rate = k as f32 / 10.0;
            let x = -lim + 0.04 * lim + 0.05 * lim * k as f32;
            let y = -lim + 0.03 * lim;
            c.draw_series([Rectangle::new(
                [(x, y), (x + 0.05 * lim, y + 0.04 * lim)],
                success_colour(rate).filled(),
            )])
            .map_err(s)?;
        }
        c.draw_series([
            Text::new("0 %", (-lim + 0.04 * lim, -lim + 0.13 * lim), (FONT_FAMILY, 12)),
            Text::new("100 %", (-lim + 0.50 * lim, -lim + 0.13 * lim), (FONT_FAMILY, 12)),
        ])
        .map_err(s)?;
        root.present().map_err(s)
    }
}

/// Every method's 50 % envelope on one polar plot.
#[derive(Debug)]
pub struct PushEnvelopeFigure<'a> {
    /// The maps, one per method.
    pub maps: &'a [crate::push::PushMap],
}

impl Figure for PushEnvelopeFigure<'_> {
    fn size(&self) -> (u32, u32) {
        (760, 800)
    }

    fn draw<DB: DrawingBackend>(&self, root: DrawingArea<DB, Shift>) -> Result<(), String> {
        root.fill(&WHITE).map_err(s)?;
        let Some(first) = self.maps.first() else {
            return root.present().map_err(s);
        };
        let forces = &first.forces_n;
        let nf = forces.len();
        let step = if nf > 1 { forces[1] - forces[0] } else { forces[0] };
        let r_max = forces[nf - 1] + step / 2.0;
        let lim = r_max * 1.2;
        let mut c = ChartBuilder::on(&root)
            .caption("Push recovery: 50 % success envelope (N)", (FONT_FAMILY, 17))
            .margin(12)
            .build_cartesian_2d(-lim..lim, -lim..lim)
            .map_err(s)?;
        draw_polar_axes(&mut c, forces, r_max)?;
        for (k, m) in self.maps.iter().enumerate() {
            let colour = PALETTE[k % PALETTE.len()];
            let mut env: Vec<(f32, f32)> = m
                .envelope
                .iter()
                .zip(&m.directions_deg)
                .map(|(e, &a)| polar(a, e.radius()))
                .collect();
            if let Some(&p) = env.first() {
                env.push(p);
            }
            c.draw_series(LineSeries::new(env, colour.stroke_width(3)))
                .map_err(s)?
                .label(m.method.clone())
                .legend(move |(x, y)| PathElement::new([(x, y), (x + 18, y)], colour.stroke_width(3)));
        }
        c.configure_series_labels()
            .label_font((FONT_FAMILY, 13))
            .position(SeriesLabelPosition::UpperRight)
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .draw()
            .map_err(s)?;
        root.present().map_err(s)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn colours_run_from_red_to_green() {
        assert_eq!(success_colour(0.0), RGBColor(215, 40, 40));
        assert!(success_colour(1.0).1 > success_colour(1.0).0, "green at 1");
        assert_eq!(success_colour(2.0), success_colour(1.0), "clamped");
        let (x, y) = polar(90.0, 2.0);
        assert!((x + 2.0).abs() < 1e-6 && y.abs() < 1e-5, "left is drawn to the left");
    }
}
