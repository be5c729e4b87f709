//! Aggregation of trials into per-condition and per-terrain figures, and their rendering as
//! JSON, CSV, Markdown and a LaTeX booktabs table laid out like the paper's Table 1.
//!
//! Aggregation follows the paper's appendix B.8: every continuous metric is computed per
//! trial, then averaged over the valid trials (those with at least one gated step); peaks
//! are means of per-trial peaks; success rates count every trial.

use std::fmt::Write;

use serde::{Deserialize, Serialize};

use crate::metrics::mean_std;
use crate::protocol::{EvalOptions, LevelingTrial, SuccessOutcome, SuccessTrial, TERRAINS, TIERS, condition};

/// The trials of one method.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct MethodTrials<T> {
    /// Name in tables ("Base Policy", "LocoWM", …).
    pub label: String,
    /// Checkpoint directory it was loaded from.
    pub checkpoint: String,
    /// One entry per trial.
    pub trials: Vec<T>,
}

/// The evaluation suites.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Suite {
    /// Terrain leveling on the 16 evaluation lanes.
    Terrain,
    /// Payload success on the success track.
    Success,
    /// The ramp-and-hold drive on flat ground.
    Flat,
    /// Acceleration compensation: speed steps and a triangle wave on flat ground.
    Accel,
    /// Push recovery over a direction × force grid.
    Push,
}

impl Suite {
    /// Every suite, in the order `reproduce-tables` runs them.
    pub const ALL: [Suite; 5] = [Suite::Terrain, Suite::Success, Suite::Flat, Suite::Accel, Suite::Push];

    /// Its name on the command line and in file paths.
    pub fn name(self) -> &'static str {
        match self {
            Suite::Terrain => "terrain",
            Suite::Success => "success",
            Suite::Flat => "flat",
            Suite::Accel => "accel",
            Suite::Push => "push",
        }
    }
}

impl std::str::FromStr for Suite {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        Suite::ALL
            .into_iter()
            .find(|v| v.name() == s)
            .ok_or_else(|| format!("{s:?}: expected terrain, success, flat, accel or push"))
    }
}

impl std::fmt::Display for Suite {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// Everything one `eval` run measured: the raw trials per method.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Report<T> {
    /// Which suite.
    pub suite: Suite,
    /// The protocol settings.
    pub options: EvalOptions,
    /// Wall time of the whole run, s.
    pub wall_s: f32,
    /// Per method.
    pub methods: Vec<MethodTrials<T>>,
}

/// Mean and sample std over `n` valid trials (`None` when there are none).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Stat {
    /// Mean.
    pub mean: f32,
    /// Sample standard deviation (0 for one trial).
    pub std: f32,
    /// Trials it is over.
    pub n: usize,
}

fn stat(values: impl Iterator<Item = f32>) -> Option<Stat> {
    let v: Vec<f32> = values.filter(|x| x.is_finite()).collect();
    mean_std(&v).map(|(mean, std)| Stat { mean, std, n: v.len() })
}

/// Columns of the terrain-leveling tables, in order.
pub const LEVELING_COLUMNS: [&str; 11] = [
    "pitch_rms_deg",
    "pitch_peak_deg",
    "roll_rms_deg",
    "roll_peak_deg",
    "az_mean",
    "az_peak",
    "vz_mean",
    "vz_peak",
    "e_track",
    "pitch_mae_deg",
    "roll_mae_deg",
];

fn leveling_value(t: &LevelingTrial, col: usize) -> f32 {
    match col {
        0 => t.pitch_deg[0],
        1 => t.pitch_deg[1],
        2 => t.roll_deg[0],
        3 => t.roll_deg[1],
        4 => t.az[0],
        5 => t.az[1],
        6 => t.vz[0],
        7 => t.vz[1],
        8 => t.e_track,
        9 => t.pitch_deg[2],
        _ => t.roll_deg[2],
    }
}

/// One aggregated row: a method on a terrain, at one tier or over all four (`tier = None`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct LevelingRow {
    /// Method label.
    pub method: String,
    /// Terrain type.
    pub terrain: String,
    /// Tier in percent, `None` for the terrain over all tiers.
    pub tier: Option<u32>,
    /// Trials run.
    pub trials: usize,
    /// Trials with at least one gated step.
    pub valid: usize,
    /// Per [`LEVELING_COLUMNS`] entry, over the valid trials.
    pub metrics: Vec<Option<Stat>>,
    /// Payload retained (not tipped), % of all trials.
    pub success_pct: f32,
    /// Trials in which the base or a hip touched the ground, %.
    pub fell_pct: f32,
    /// Gated steps on the lane ([`LevelingTrial::off_lane_steps`]), % of the gated steps
    /// pooled over the valid trials; NaN when none was measured.
    #[serde(default = "nan")]
    pub on_lane_pct: f32,
}

fn nan() -> f32 {
    f32::NAN
}

fn leveling_row(method: &str, terrain: usize, tier: Option<usize>, trials: &[LevelingTrial]) -> LevelingRow {
    let sel: Vec<&LevelingTrial> = trials
        .iter()
        .filter(|t| t.condition / 4 == terrain && tier.is_none_or(|k| t.condition % 4 == k))
        .collect();
    let valid: Vec<&&LevelingTrial> = sel.iter().filter(|t| t.gated_steps > 0).collect();
    let pct = |f: &dyn Fn(&LevelingTrial) -> bool| {
        if sel.is_empty() {
            f32::NAN
        } else {
            100.0 * sel.iter().filter(|t| f(t)).count() as f32 / sel.len() as f32
        }
    };
    LevelingRow {
        method: method.to_string(),
        terrain: TERRAINS[terrain].to_string(),
        tier: tier.map(|k| TIERS[k]),
        trials: sel.len(),
        valid: valid.len(),
        metrics: (0..LEVELING_COLUMNS.len())
            .map(|c| stat(valid.iter().map(|t| leveling_value(t, c))))
            .collect(),
        success_pct: pct(&|t| t.success),
        fell_pct: pct(&|t| t.fell),
        on_lane_pct: {
            let (gated, off) = valid
                .iter()
                .filter_map(|t| Some((t.gated_steps, t.off_lane_steps?)))
                .fold((0u32, 0u32), |(g, o), (a, b)| (g + a, o + b));
            if gated == 0 {
                f32::NAN
            } else {
                100.0 * (gated - off) as f32 / gated as f32
            }
        },
    }
}

/// Per-terrain rows (all tiers pooled) in the paper's terrain order, then per-condition rows.
pub fn leveling_rows(r: &Report<LevelingTrial>) -> (Vec<LevelingRow>, Vec<LevelingRow>) {
    let order = [0usize, 1, 3, 2]; // Slope, Bump, Bridge, Rough as in the paper's Table 1
    let mut terrain = Vec::new();
    let mut cond = Vec::new();
    for &t in &order {
        for m in &r.methods {
            terrain.push(leveling_row(&m.label, t, None, &m.trials));
        }
    }
    for c in 0..crate::protocol::CONDITIONS {
        for m in &r.methods {
            cond.push(leveling_row(&m.label, c / 4, Some(c % 4), &m.trials));
        }
    }
    (terrain, cond)
}

fn fmt(s: &Option<Stat>) -> String {
    s.map_or("–".into(), |s| format!("{:.2}", s.mean))
}

fn fmt_pct(v: f32) -> String {
    if v.is_finite() { format!("{v:.1}") } else { "–".into() }
}

/// Markdown: the per-terrain table (means over valid trials) and the per-condition table.
pub fn leveling_markdown(r: &Report<LevelingTrial>) -> String {
    let (terrain, cond) = leveling_rows(r);
    let mut s = String::new();
    let head = "| Pitch RMS (°) | Pitch peak (°) | Roll RMS (°) | Roll peak (°) | \\|a_z\\| mean (m/s²) | \\|a_z\\| peak (m/s²) | \\|v_z\\| mean (m/s) | \\|v_z\\| peak (m/s) | e_track (m/s) | Succ (%) | Fell (%) | On lane (%) | valid / trials |";
    let rule = "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|\n";
    let body = |s: &mut String, row: &LevelingRow, first: &str| {
        let m: Vec<String> = row.metrics.iter().take(9).map(fmt).collect();
        writeln!(
            s,
            "| {first} | {} | {} | {} | {} | {} | {} |",
            row.method,
            m.join(" | "),
            fmt_pct(row.success_pct),
            fmt_pct(row.fell_pct),
            fmt_pct(row.on_lane_pct),
            format_args!("{} / {}", row.valid, row.trials)
        )
        .unwrap();
    };
    writeln!(
        s,
        "Terrain leveling: {} trial(s) per condition, seed {}, ramp {} s to {} m/s, 15 s measured on feature-present steps; on lane = the measured steps with the base within {} m sideways of its lane's centre line (on the bridge, its wheels straddle the edge).\n",
        r.options.trials, r.options.seed, r.options.ramp_s, r.options.speed, crate::protocol::OFF_LANE_M
    )
    .unwrap();
    writeln!(s, "| Terrain | Method {head}").unwrap();
    s.push_str(rule);
    for row in &terrain {
        body(&mut s, row, &row.terrain);
    }
    writeln!(s, "\nPer condition:\n\n| Condition | Method {head}").unwrap();
    s.push_str(rule);
    for row in &cond {
        body(&mut s, row, &format!("{} {}%", row.terrain, row.tier.unwrap_or(0)));
    }
    s
}

fn latex_escape(s: &str) -> String {
    s.replace('\\', "\\textbackslash{}")
        .replace('&', "\\&")
        .replace('%', "\\%")
        .replace('_', "\\_")
        .replace('#', "\\#")
}

/// LaTeX booktabs table laid out like the paper's Table 1 (terrain × method; pitch and roll
/// RMS and peak, |a_z| mean and peak, e_track, Succ %). With two or more methods, `\tb` and
/// `\tn` mark the best and second best of each column within a terrain (lower is better,
/// except success).
pub fn leveling_latex(r: &Report<LevelingTrial>) -> String {
    let (rows, _) = leveling_rows(r);
    let nm = r.methods.len();
    let mut s = String::new();
    s.push_str(
        "% generated by `cargo xtask eval --suite terrain`; needs \\usepackage{booktabs,multirow}\n\
         % \\newcommand{\\tb}[1]{\\textbf{#1}} \\newcommand{\\tn}[1]{\\underline{#1}}\n",
    );
    s.push_str("\\begin{tabular}{@{}llcccccccc@{}}\n\\toprule\n");
    s.push_str(
        "\\multicolumn{2}{l}{Simulation Results} & \\multicolumn{2}{c}{Pitch (deg)} & \\multicolumn{2}{c}{Roll (deg)} & \\multicolumn{2}{c}{$|a_z|$ (m/s$^2$)} & \\multirow{2}{*}{$e^{\\mathrm{track}}$} & \\multirow{2}{*}{Succ (\\%)} \\\\\n\
         \\cmidrule(lr){3-4}\\cmidrule(lr){5-6}\\cmidrule(lr){7-8}\n\
         \\textbf{Terrain} & \\textbf{Method} & RMS & peak & RMS & peak & mean & peak & & \\\\\n\\midrule\n",
    );
    let cols = [0usize, 1, 2, 3, 4, 5, 8];
    for (ti, chunk) in rows.chunks(nm.max(1)).enumerate() {
        // value matrix: 7 metric columns + success
        let vals: Vec<Vec<f32>> = chunk
            .iter()
            .map(|row| {
                let mut v: Vec<f32> = cols
                    .iter()
                    .map(|&c| row.metrics[c].map_or(f32::NAN, |s| s.mean))
                    .collect();
                v.push(row.success_pct);
                v
            })
            .collect();
        let rank = |col: usize, m: usize| -> usize {
            let x = vals[m][col];
            if nm < 2 || !x.is_finite() {
                return usize::MAX;
            }
            let better = |y: f32| if col == 7 { y > x } else { y < x };
            // compare at the printed precision so ties print the same mark
            let p = |v: f32| (v * if col == 7 { 10.0 } else { 100.0 }).round();
            vals.iter()
                .filter(|v| v[col].is_finite() && better(v[col]) && p(v[col]) != p(x))
                .count()
        };
        for (m, row) in chunk.iter().enumerate() {
            let first = if m == 0 {
                format!("\\multirow{{{nm}}}{{*}}{{{}}}", row.terrain)
            } else {
                String::new()
            };
            let cells: Vec<String> = (0..8)
                .map(|c| {
                    let v = vals[m][c];
                    let txt = if !v.is_finite() {
                        "--".to_string()
                    } else if c == 7 {
                        format!("{v:.1}")
                    } else {
                        format!("{v:.2}")
                    };
                    match rank(c, m) {
                        0 => format!("\\tb{{{txt}}}"),
                        1 if nm > 2 => format!("\\tn{{{txt}}}"),
                        _ => txt,
                    }
                })
                .collect();
            writeln!(
                s,
                "{first} & {} & {} \\\\",
                latex_escape(&row.method),
                cells.join(" & ")
            )
            .unwrap();
        }
        if ti + 1 < rows.len() / nm.max(1) {
            s.push_str("\\cmidrule(l){1-10}\n");
        }
    }
    s.push_str("\\bottomrule\n\\end{tabular}\n");
    s
}

/// CSV: one line per (method, terrain, tier) with every metric's mean and std, tier `all`
/// for the terrain over all tiers.
pub fn leveling_csv(r: &Report<LevelingTrial>) -> String {
    let (terrain, cond) = leveling_rows(r);
    let mut s = String::from("method,terrain,tier,trials,valid");
    for c in LEVELING_COLUMNS {
        write!(s, ",{c}_mean,{c}_std").unwrap();
    }
    s.push_str(",success_pct,fell_pct,on_lane_pct\n");
    for row in terrain.iter().chain(&cond) {
        write!(
            s,
            "{},{},{},{},{}",
            row.method,
            row.terrain,
            row.tier.map_or("all".into(), |t| t.to_string()),
            row.trials,
            row.valid
        )
        .unwrap();
        for m in &row.metrics {
            match m {
                Some(m) => write!(s, ",{},{}", m.mean, m.std).unwrap(),
                None => s.push_str(",,"),
            }
        }
        writeln!(s, ",{},{},{}", row.success_pct, row.fell_pct, row.on_lane_pct).unwrap();
    }
    s
}

/// One success-suite row: a method on a terrain, per tier and pooled.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SuccessRow {
    /// Method label.
    pub method: String,
    /// Terrain type.
    pub terrain: String,
    /// Pooled success rate per tier (25, 50, 75, 100 %), % of counted trials.
    pub tier_pct: [f32; 4],
    /// Pooled over the four tiers.
    pub all_pct: f32,
    /// Counted trials (success + drop + time-out).
    pub counted: usize,
    /// Successes.
    pub successes: usize,
    /// Drops after the ramp.
    pub drops: usize,
    /// Time-outs.
    pub timeouts: usize,
    /// Drops during the ramp, retried and excluded.
    pub ramp_drops: u32,
    /// Counted trials that reached the feature band off their lane ([`SuccessTrial::off_lane`]).
    pub off_lane: usize,
    /// Successes that reached the band on their lane, % of counted trials.
    pub on_lane_pct: f32,
}

/// Success rows in the paper's terrain order.
pub fn success_rows(r: &Report<SuccessTrial>) -> Vec<SuccessRow> {
    let mut rows = Vec::new();
    for &t in &[0usize, 1, 3, 2] {
        for m in &r.methods {
            let of = |k: Option<usize>| -> (usize, usize) {
                let sel = m
                    .trials
                    .iter()
                    .filter(|x| x.condition / 4 == t && k.is_none_or(|k| x.condition % 4 == k))
                    .filter(|x| x.outcome != SuccessOutcome::Uncounted);
                let (mut n, mut ok) = (0, 0);
                for x in sel {
                    n += 1;
                    ok += (x.outcome == SuccessOutcome::Success) as usize;
                }
                (ok, n)
            };
            let pct = |(ok, n): (usize, usize)| if n == 0 { f32::NAN } else { 100.0 * ok as f32 / n as f32 };
            let (successes, counted) = of(None);
            let here = m.trials.iter().filter(|x| x.condition / 4 == t);
            let counted_here = || here.clone().filter(|x| x.outcome != SuccessOutcome::Uncounted);
            let off_lane = counted_here().filter(|x| x.off_lane()).count();
            let on_lane_ok = counted_here()
                .filter(|x| x.outcome == SuccessOutcome::Success && !x.off_lane())
                .count();
            let count = |o: SuccessOutcome| {
                m.trials
                    .iter()
                    .filter(|x| x.condition / 4 == t && x.outcome == o)
                    .count()
            };
            rows.push(SuccessRow {
                method: m.label.clone(),
                terrain: TERRAINS[t].to_string(),
                tier_pct: std::array::from_fn(|k| pct(of(Some(k)))),
                all_pct: pct((successes, counted)),
                counted,
                successes,
                drops: count(SuccessOutcome::Drop),
                timeouts: count(SuccessOutcome::Timeout),
                ramp_drops: here.map(|x| x.ramp_drops).sum(),
                off_lane,
                on_lane_pct: pct((on_lane_ok, counted)),
            });
        }
    }
    rows
}

/// Markdown table of the success suite.
pub fn success_markdown(r: &Report<SuccessTrial>) -> String {
    let mut s = String::new();
    writeln!(
        s,
        "Payload success: {} trial(s) per condition, seed {}, ramp {} s to {} m/s; success = 5 m with the payload above the base within 15 s; ramp drops retried and excluded; off lane = the base more than {} m sideways from its spawn point when it reached the feature band (on the bridge it then meets a full step or none, not the one-sided one), and on lane = the successes that arrived within it; the 95 % CI is the Wilson score interval of the pooled rate over its counted trials (trial-to-trial spread only: one trained seed per method).\n",
        r.options.trials, r.options.seed, r.options.ramp_s, r.options.speed, crate::protocol::OFF_LANE_M
    )
    .unwrap();
    s.push_str("| Terrain | Method | 25 % | 50 % | 75 % | 100 % | all (%) | all, 95 % CI | on lane (%) | success / counted | off lane | drops | time-outs | ramp drops |\n");
    s.push_str("|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|\n");
    for row in success_rows(r) {
        let t: Vec<String> = row.tier_pct.iter().map(|&v| fmt_pct(v)).collect();
        writeln!(
            s,
            "| {} | {} | {} | {} | {} | {} | {} / {} | {} | {} | {} | {} |",
            row.terrain,
            row.method,
            t.join(" | "),
            fmt_pct(row.all_pct),
            crate::metrics::wilson95_pct(row.successes, row.counted),
            fmt_pct(row.on_lane_pct),
            row.successes,
            row.counted,
            row.off_lane,
            row.drops,
            row.timeouts,
            row.ramp_drops
        )
        .unwrap();
    }
    s
}

/// LaTeX booktabs table of the success suite (terrain × method, success per tier).
pub fn success_latex(r: &Report<SuccessTrial>) -> String {
    let mut s = String::from(
        "% generated by `cargo xtask eval --suite success`; needs \\usepackage{booktabs}\n\
         \\begin{tabular}{@{}llccccc@{}}\n\\toprule\n\
         & & \\multicolumn{5}{c}{Succ (\\%) by tier} \\\\\n\\cmidrule(lr){3-7}\n\
         \\textbf{Terrain} & \\textbf{Method} & 25\\% & 50\\% & 75\\% & 100\\% & all \\\\\n\\midrule\n",
    );
    for row in success_rows(r) {
        let t: Vec<String> = row
            .tier_pct
            .iter()
            .chain([&row.all_pct])
            .map(|v| if v.is_finite() { format!("{v:.1}") } else { "--".into() })
            .collect();
        writeln!(
            s,
            "{} & {} & {} \\\\",
            row.terrain,
            latex_escape(&row.method),
            t.join(" & ")
        )
        .unwrap();
    }
    s.push_str("\\bottomrule\n\\end{tabular}\n");
    s
}

/// CSV of the success suite: one line per (method, terrain, tier).
pub fn success_csv(r: &Report<SuccessTrial>) -> String {
    let mut s = String::from(
        "method,terrain,tier,counted,successes,drops,timeouts,ramp_drops,success_pct,off_lane,on_lane_successes\n",
    );
    for m in &r.methods {
        for c in 0..crate::protocol::CONDITIONS {
            let (terrain, tier) = condition(c);
            let sel: Vec<&SuccessTrial> = m.trials.iter().filter(|x| x.condition == c).collect();
            let count = |o: SuccessOutcome| sel.iter().filter(|x| x.outcome == o).count();
            let (ok, drops, to) = (
                count(SuccessOutcome::Success),
                count(SuccessOutcome::Drop),
                count(SuccessOutcome::Timeout),
            );
            let n = ok + drops + to;
            let pct = if n == 0 { f32::NAN } else { 100.0 * ok as f32 / n as f32 };
            let rd: u32 = sel.iter().map(|x| x.ramp_drops).sum();
            let counted = || sel.iter().filter(|x| x.outcome != SuccessOutcome::Uncounted);
            let off = counted().filter(|x| x.off_lane()).count();
            let on_ok = counted()
                .filter(|x| x.outcome == SuccessOutcome::Success && !x.off_lane())
                .count();
            writeln!(
                s,
                "{},{terrain},{tier},{n},{ok},{drops},{to},{rd},{pct},{off},{on_ok}",
                m.label
            )
            .unwrap();
        }
    }
    s
}

/// Markdown for the flat-ground drive (`--suite flat`): one row per method, means ± std over
/// trials, and how many trials fell.
pub fn flat_markdown(r: &Report<LevelingTrial>) -> String {
    let mut s = String::new();
    writeln!(
        s,
        "Flat ground: {} trial(s), seed {}, ramp {} s to {} m/s, then 15 s measured (every step after a 0.5 s settle).\n",
        r.options.trials, r.options.seed, r.options.ramp_s, r.options.speed
    )
    .unwrap();
    s.push_str("| Method | e_track RMS (m/s) | v_x − v_cmd mean (m/s) | Pitch RMS (°) | Pitch peak (°) | Roll RMS (°) | Roll peak (°) | \\|a_z\\| mean (m/s²) | Fell | Payload kept |\n");
    s.push_str("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|\n");
    for m in &r.methods {
        let st = |f: &dyn Fn(&LevelingTrial) -> f32| {
            stat(m.trials.iter().filter(|t| t.gated_steps > 0).map(f))
                .map_or("–".into(), |s| format!("{:.3} ± {:.3}", s.mean, s.std))
        };
        let n = m.trials.len();
        writeln!(
            s,
            "| {} | {} | {} | {} | {} | {} | {} | {} | {} / {n} | {} / {n} |",
            m.label,
            st(&|t| t.e_track),
            st(&|t| t.e_track_mean),
            st(&|t| t.pitch_deg[0]),
            st(&|t| t.pitch_deg[1]),
            st(&|t| t.roll_deg[0]),
            st(&|t| t.roll_deg[1]),
            st(&|t| t.az[0]),
            m.trials.iter().filter(|t| t.fell).count(),
            m.trials.iter().filter(|t| t.success).count(),
        )
        .unwrap();
    }
    s
}

/// Per-trial CSV of the flat-ground drive.
pub fn flat_csv(r: &Report<LevelingTrial>) -> String {
    let mut s = String::from(
        "method,trial,measured_steps,e_track,e_track_mean,pitch_rms_deg,pitch_peak_deg,roll_rms_deg,roll_peak_deg,az_mean,az_peak,vz_mean,vz_peak,fell,payload_kept\n",
    );
    for m in &r.methods {
        for (k, t) in m.trials.iter().enumerate() {
            writeln!(
                s,
                "{},{k},{},{},{},{},{},{},{},{},{},{},{},{},{}",
                m.label,
                t.gated_steps,
                t.e_track,
                t.e_track_mean,
                t.pitch_deg[0],
                t.pitch_deg[1],
                t.roll_deg[0],
                t.roll_deg[1],
                t.az[0],
                t.az[1],
                t.vz[0],
                t.vz[1],
                t.fell,
                t.success
            )
            .unwrap();
        }
    }
    s
}

/// LaTeX booktabs table of the flat-ground drive (means over trials).
pub fn flat_latex(r: &Report<LevelingTrial>) -> String {
    let mut s = String::from(
        "% generated by `cargo xtask eval --suite flat`; needs \\usepackage{booktabs}\n\\begin{tabular}{@{}lccccc@{}}\n\\toprule\n\\textbf{Method} & $e^{\\mathrm{track}}$ & Pitch RMS & Roll RMS & $|a_z|$ mean & Fell \\\\\n\\midrule\n",
    );
    for m in &r.methods {
        let mean = |f: &dyn Fn(&LevelingTrial) -> f32| {
            stat(m.trials.iter().filter(|t| t.gated_steps > 0).map(f)).map_or("--".into(), |s| format!("{:.2}", s.mean))
        };
        writeln!(
            s,
            "{} & {} & {} & {} & {} & {}/{} \\\\",
            latex_escape(&m.label),
            mean(&|t| t.e_track),
            mean(&|t| t.pitch_deg[0]),
            mean(&|t| t.roll_deg[0]),
            mean(&|t| t.az[0]),
            m.trials.iter().filter(|t| t.fell).count(),
            m.trials.len()
        )
        .unwrap();
    }
    s.push_str("\\bottomrule\n\\end{tabular}\n");
    s
}
