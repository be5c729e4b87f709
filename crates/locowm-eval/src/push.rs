//! Push recovery (paper §4.4, appendix C.1.3): robots drive forward at 0.5 m/s on flat ground
//! with the payload on and get one horizontal shove on the torso, over a grid of body-frame
//! directions × force magnitudes. A trial succeeds with no base or hip contact and the payload
//! kept through a settle window after the push. Any [`Controller`] runs unchanged.

use locowm_adapter::Controller;
use locowm_sim::commands::CommandProfile;
use locowm_sim::{PushEvent, RobotModel, TerrainChoice};
use serde::{Deserialize, Serialize};

use crate::metrics::{Envelope, envelope_50};
use crate::protocol::{EvalError, EvalOptions, MAX_TRIALS, TIP_CHECK_FROM_STEP, check, check_actions, eval_env};

/// The push grid and timing. The paper gives no duration; 0.1 s matches its humanoid appendix
/// (docs/decisions.md, "Push recovery").
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PushSettings {
    /// Directions, evenly spaced from 0° (forward), counter-clockwise (90°: to the left).
    pub directions: usize,
    /// Force magnitudes, N, ascending.
    pub forces_n: Vec<f32>,
    /// Trials per cell (direction × force).
    pub trials: usize,
    /// Push duration, s.
    pub duration_s: f32,
    /// Forward speed command, m/s.
    pub speed: f32,
    /// Ramp to the speed, s.
    pub ramp_s: f32,
    /// Push start after the reset, s.
    pub push_at_s: f32,
    /// Settle window after the push ends, s.
    pub settle_s: f32,
}

impl Default for PushSettings {
    fn default() -> Self {
        Self {
            directions: 16,
            forces_n: vec![50.0, 100.0, 150.0, 200.0, 250.0, 300.0, 350.0, 400.0],
            trials: 4,
            duration_s: 0.1,
            speed: 0.5,
            ramp_s: 1.0,
            push_at_s: 3.0,
            settle_s: 2.0,
        }
    }
}

/// Most robots one push grid may run (directions × forces × trials).
pub const MAX_PUSH_ROBOTS: usize = 4096;

impl PushSettings {
    /// Checks every field.
    pub fn validate(&self) -> Result<(), EvalError> {
        let bad = |field: &'static str, value: f32, range: &'static str| Err(EvalError::Option { field, value, range });
        if !(1..=72).contains(&self.directions) {
            return bad("push.directions", self.directions as f32, "1..=72");
        }
        if self.forces_n.is_empty() || self.forces_n.len() > 32 {
            return bad("push.forces_n", self.forces_n.len() as f32, "1 to 32 forces");
        }
        for w in self.forces_n.windows(2) {
            if !(w[1] > w[0]) {
                return bad("push.forces_n", w[1], "strictly ascending");
            }
        }
        if let Some(&v) = self
            .forces_n
            .iter()
            .find(|v| !(v.is_finite() && **v > 0.0 && **v <= 2000.0))
        {
            return bad("push.forces_n", v, "(0, 2000] N");
        }
        if !(1..=MAX_TRIALS).contains(&self.trials) {
            return bad("push.trials", self.trials as f32, "1..=256");
        }
        if self.robots() > MAX_PUSH_ROBOTS {
            return bad(
                "push.trials",
                self.robots() as f32,
                "directions × forces × trials ≤ 4096",
            );
        }
        if !(self.duration_s.is_finite() && self.duration_s > 0.0 && self.duration_s <= 1.0) {
            return bad("push.duration_s", self.duration_s, "(0, 1] s");
        }
        if !(self.speed.is_finite() && self.speed.abs() <= 2.0) {
            return bad("push.speed", self.speed, "[−2, 2] m/s");
        }
        if !(self.ramp_s.is_finite() && (0.0..=10.0).contains(&self.ramp_s)) {
            return bad("push.ramp_s", self.ramp_s, "[0, 10] s");
        }
        if !(self.push_at_s.is_finite() && self.push_at_s >= self.ramp_s && self.push_at_s <= 20.0) {
            return bad("push.push_at_s", self.push_at_s, "[ramp_s, 20] s");
        }
        if !(self.settle_s.is_finite() && self.settle_s > 0.0 && self.settle_s <= 10.0) {
            return bad("push.settle_s", self.settle_s, "(0, 10] s");
        }
        Ok(())
    }

    /// Robots in the grid.
    pub fn robots(&self) -> usize {
        self.directions * self.forces_n.len() * self.trials
    }

    /// Direction `d` in degrees.
    pub fn direction_deg(&self, d: usize) -> f32 {
        360.0 * d as f32 / self.directions as f32
    }
}

/// One push trial.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PushTrial {
    /// Direction index.
    pub direction: usize,
    /// Direction from the heading, degrees (0 forward, 90 left).
    pub direction_deg: f32,
    /// Force magnitude, N.
    pub force_n: f32,
    /// No base or hip contact and the payload kept, to the end of the settle window.
    pub success: bool,
    /// The base or a hip touched the ground.
    pub fell: bool,
    /// The payload stayed upright on the platform.
    pub payload_kept: bool,
}

/// Runs the grid: robot `r` gets direction `r / (forces × trials)`, force
/// `(r / trials) mod forces`.
pub fn run_push(
    controller: &mut dyn Controller,
    model: RobotModel,
    opts: &EvalOptions,
    progress: &mut dyn FnMut(usize, usize),
) -> Result<Vec<PushTrial>, EvalError> {
    let s = &opts.push;
    s.validate()?;
    // the grid's robot count is checked by `validate`; `check` sees one trial per robot
    check(
        controller,
        &EvalOptions {
            trials: 1,
            ..opts.clone()
        },
    )?;
    let n = s.robots();
    let duration = s.push_at_s + s.duration_s + s.settle_s;
    let mut env = eval_env(TerrainChoice::Flat, duration + 1.0, model, n);
    let dt = env.config().control_dt();
    env.set_command_profile(Some(CommandProfile::Ramp {
        vx: s.speed,
        ramp_s: s.ramp_s,
    }));
    let nf = s.forces_n.len();
    let cell = |r: usize| (r / (nf * s.trials), (r / s.trials) % nf);
    for r in 0..n {
        let (d, k) = cell(r);
        env.set_push(
            r,
            Some(PushEvent {
                start_s: s.push_at_s,
                duration_s: s.duration_s,
                force_n: s.forces_n[k],
                direction_deg: s.direction_deg(d),
            }),
        );
    }
    env.reset(opts.seed);
    let mut rec = crate::record::Recording::start(opts.record.as_ref(), "push", &env, |r| {
        let (d, k) = cell(r);
        format!("dir{:03.0}-{:.0}N", s.direction_deg(d), s.forces_n[k])
    })?;
    let steps = (duration / dt).round() as usize;
    let mut actions = vec![0.0f32; n * locowm_spec::ACTIONS];
    let mut fell = vec![false; n];
    let mut tipped = vec![false; n];
    for step in 0..steps {
        controller.act(env.observations().0, n, &mut actions);
        check_actions(&actions, step)?;
        let out = env.step(&actions);
        for (i, t) in tipped.iter_mut().enumerate() {
            if step + 1 >= TIP_CHECK_FROM_STEP && (out.info.payload_tipped[i] || out.info.payload_dropped[i]) {
                *t = true;
            }
        }
        rec.capture(&out);
        for (i, f) in fell.iter_mut().enumerate() {
            *f |= env.fallen(i);
        }
        rec.step(&env, (step + 1) as f32 * dt)?;
        progress(step + 1, steps);
    }
    rec.finish()?;
    Ok((0..n)
        .map(|r| {
            let (d, k) = cell(r);
            PushTrial {
                direction: d,
                direction_deg: s.direction_deg(d),
                force_n: s.forces_n[k],
                success: !fell[r] && !tipped[r],
                fell: fell[r],
                payload_kept: !tipped[r],
            }
        })
        .collect())
}

/// A method's success rates on the grid.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct PushMap {
    /// Method label.
    pub method: String,
    /// Directions, degrees.
    pub directions_deg: Vec<f32>,
    /// Forces, N.
    pub forces_n: Vec<f32>,
    /// `rate[d][k]`: success rate of direction d at force k.
    pub rate: Vec<Vec<f32>>,
    /// Success rate per force, averaged over directions.
    pub by_force: Vec<f32>,
    /// Rate of trials with no base or hip contact (payload or not) per force, averaged over
    /// directions: what the robot alone withstands.
    pub stood_by_force: Vec<f32>,
    /// The force at which each direction's success rate crosses 50 % (linear interpolation);
    /// below the smallest force or above the largest as a bound.
    pub envelope: Vec<EnvelopePoint>,
    /// Success over the whole grid.
    pub overall: f32,
    /// Successful trials over the whole grid.
    pub successes: usize,
    /// Trials over the whole grid.
    pub trials: usize,
}

/// A direction's 50 % envelope.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
#[serde(tag = "kind", content = "force_n", rename_all = "snake_case")]
pub enum EnvelopePoint {
    /// Under 50 % already at this (the smallest) force.
    Below(f32),
    /// Crosses 50 % at this force.
    At(f32),
    /// At least 50 % up to this (the largest) force.
    Above(f32),
}

impl EnvelopePoint {
    /// The force drawn for it: the crossing, or the bound.
    pub fn radius(self) -> f32 {
        match self {
            EnvelopePoint::Below(f) | EnvelopePoint::At(f) | EnvelopePoint::Above(f) => f,
        }
    }
}

/// The success map of one method's trials under `s`.
pub fn push_map(method: &str, s: &PushSettings, trials: &[PushTrial]) -> PushMap {
    let nf = s.forces_n.len();
    let mut ok = vec![vec![0usize; nf]; s.directions];
    let mut all = vec![vec![0usize; nf]; s.directions];
    let mut stood = vec![0usize; nf];
    let mut per_force = vec![0usize; nf];
    for t in trials {
        let k = s.forces_n.iter().position(|&f| f == t.force_n).expect("a grid force");
        all[t.direction][k] += 1;
        ok[t.direction][k] += usize::from(t.success);
        per_force[k] += 1;
        stood[k] += usize::from(!t.fell);
    }
    let rate: Vec<Vec<f32>> = (0..s.directions)
        .map(|d| (0..nf).map(|k| ok[d][k] as f32 / all[d][k].max(1) as f32).collect())
        .collect();
    let by_force = (0..nf)
        .map(|k| rate.iter().map(|r| r[k]).sum::<f32>() / s.directions as f32)
        .collect();
    let envelope = rate
        .iter()
        .map(|r| match envelope_50(&s.forces_n, r) {
            Envelope::Below(f) => EnvelopePoint::Below(f),
            Envelope::At(f) => EnvelopePoint::At(f),
            Envelope::Above(f) => EnvelopePoint::Above(f),
        })
        .collect();
    let total: usize = all.iter().flatten().sum();
    let successes: usize = ok.iter().flatten().sum();
    PushMap {
        method: method.to_string(),
        directions_deg: (0..s.directions).map(|d| s.direction_deg(d)).collect(),
        forces_n: s.forces_n.clone(),
        rate,
        by_force,
        stood_by_force: (0..nf).map(|k| stood[k] as f32 / per_force[k].max(1) as f32).collect(),
        envelope,
        overall: successes as f32 / total.max(1) as f32,
        successes,
        trials: total,
    }
}

fn envelope_text(e: EnvelopePoint) -> String {
    match e {
        EnvelopePoint::Below(f) => format!("<{f:.0}"),
        EnvelopePoint::At(f) => format!("{f:.0}"),
        EnvelopePoint::Above(f) => format!(">{f:.0}"),
    }
}

/// Mean of the directions' 50 % forces (bounds counted at the bound) and how many are bounds.
pub fn mean_envelope(m: &PushMap) -> (f32, usize) {
    let n = m.envelope.len().max(1) as f32;
    let bounds = m.envelope.iter().filter(|e| !matches!(e, EnvelopePoint::At(_))).count();
    (m.envelope.iter().map(|e| e.radius()).sum::<f32>() / n, bounds)
}

/// The Markdown tables: success against force, and the envelope per direction.
pub fn push_markdown(maps: &[PushMap], opts: &EvalOptions) -> String {
    let s = &opts.push;
    let mut md = format!(
        "Push recovery on flat ground with the payload, driving at {} m/s: {} directions × {} forces × {} trial(s), seed {}; a {} s push at {} s, success = no base/hip contact and the payload kept until {} s after it; the 95 % CI is the Wilson score interval of the whole grid's rate (trial-to-trial spread only: one trained seed per method).\n\n",
        s.speed,
        s.directions,
        s.forces_n.len(),
        s.trials,
        opts.seed,
        s.duration_s,
        s.push_at_s,
        s.settle_s
    );
    md.push_str("| Method |");
    for f in &s.forces_n {
        md.push_str(&format!(" {f:.0} N |"));
    }
    md.push_str(" All (%) | All, 95 % CI | Mean 50 % force (N) |\n|---|");
    md.push_str(&"---:|".repeat(s.forces_n.len() + 3));
    md.push('\n');
    for m in maps {
        md.push_str(&format!("| {} |", m.method));
        for r in &m.by_force {
            md.push_str(&format!(" {:.1} |", 100.0 * r));
        }
        let (env, bounds) = mean_envelope(m);
        let note = if bounds > 0 {
            format!(" ({bounds} bound)")
        } else {
            String::new()
        };
        md.push_str(&format!(
            " {:.1} | {} | {env:.0}{note} |\n",
            100.0 * m.overall,
            crate::metrics::wilson95_pct(m.successes, m.trials)
        ));
    }
    md.push_str("\nNo base or hip contact, payload or not (%):\n\n| Method |");
    for f in &s.forces_n {
        md.push_str(&format!(" {f:.0} N |"));
    }
    md.push_str("\n|---|");
    md.push_str(&"---:|".repeat(s.forces_n.len()));
    md.push('\n');
    for m in maps {
        md.push_str(&format!("| {} |", m.method));
        for r in &m.stood_by_force {
            md.push_str(&format!(" {:.1} |", 100.0 * r));
        }
        md.push('\n');
    }
    md.push_str(
        "\n50 % envelope per direction (N; `<`/`>`: below the smallest / above the largest force):\n\n| Method |",
    );
    if let Some(m) = maps.first() {
        for d in &m.directions_deg {
            md.push_str(&format!(" {d:.0}° |"));
        }
        md.push_str("\n|---|");
        md.push_str(&"---:|".repeat(m.directions_deg.len()));
        md.push('\n');
    }
    for m in maps {
        md.push_str(&format!("| {} |", m.method));
        for e in &m.envelope {
            md.push_str(&format!(" {} |", envelope_text(*e)));
        }
        md.push('\n');
    }
    md
}

/// The CSV: one row per method, direction and force.
pub fn push_csv(maps: &[PushMap]) -> String {
    let mut s = String::from("method,direction_deg,force_n,success_rate\n");
    for m in maps {
        for (d, row) in m.rate.iter().enumerate() {
            for (k, r) in row.iter().enumerate() {
                s.push_str(&format!(
                    "{},{},{},{}\n",
                    m.method, m.directions_deg[d], m.forces_n[k], r
                ));
            }
        }
    }
    s
}

/// The LaTeX table of success against force.
pub fn push_latex(maps: &[PushMap], opts: &EvalOptions) -> String {
    let s = &opts.push;
    let mut t = format!(
        "\\begin{{tabular}}{{l{}rr}}\n\\toprule\nMethod",
        "r".repeat(s.forces_n.len())
    );
    for f in &s.forces_n {
        t.push_str(&format!(" & {f:.0}\\,N"));
    }
    t.push_str(" & All (\\%) & 50\\,\\% (N) \\\\\n\\midrule\n");
    for m in maps {
        t.push_str(&m.method.replace('_', "\\_"));
        for r in &m.by_force {
            t.push_str(&format!(" & {:.1}", 100.0 * r));
        }
        t.push_str(&format!(
            " & {:.1} & {:.0} \\\\\n",
            100.0 * m.overall,
            mean_envelope(m).0
        ));
    }
    t.push_str(&format!(
        "\\bottomrule\n\\end{{tabular}}\n% {} directions x {} trial(s), seed {}\n",
        s.directions, s.trials, opts.seed
    ));
    t
}

#[cfg(test)]
mod tests {
    use super::*;

    fn settings() -> PushSettings {
        PushSettings {
            directions: 4,
            forces_n: vec![100.0, 200.0, 300.0],
            trials: 2,
            ..PushSettings::default()
        }
    }

    #[test]
    fn settings_are_validated_by_field() {
        assert!(PushSettings::default().validate().is_ok());
        let e = |s: PushSettings| format!("{}", s.validate().unwrap_err());
        assert!(
            e(PushSettings {
                forces_n: vec![200.0, 100.0],
                ..settings()
            })
            .contains("push.forces_n")
        );
        assert!(
            e(PushSettings {
                forces_n: vec![f32::NAN],
                ..settings()
            })
            .contains("push.forces_n")
        );
        assert!(
            e(PushSettings {
                duration_s: f32::INFINITY,
                ..settings()
            })
            .contains("push.duration_s")
        );
        assert!(
            e(PushSettings {
                trials: 256,
                ..PushSettings::default()
            })
            .contains("4096")
        );
        assert!(
            e(PushSettings {
                push_at_s: 0.5,
                ..settings()
            })
            .contains("push.push_at_s")
        );
    }

    #[test]
    fn the_map_counts_cells_and_finds_the_envelope() {
        let s = settings();
        // direction 0 survives everything, 1 fails at 200 N and above, 2 fails everything,
        // 3 half-succeeds at 200 N
        let ok = |d: usize, k: usize, t: usize| match d {
            0 => true,
            1 => k == 0,
            2 => false,
            _ => k == 0 || (k == 1 && t == 0),
        };
        let mut trials = Vec::new();
        for d in 0..4 {
            for (k, &f) in s.forces_n.iter().enumerate() {
                for t in 0..2 {
                    trials.push(PushTrial {
                        direction: d,
                        direction_deg: s.direction_deg(d),
                        force_n: f,
                        success: ok(d, k, t),
                        fell: !ok(d, k, t),
                        payload_kept: true,
                    });
                }
            }
        }
        let m = push_map("m", &s, &trials);
        assert_eq!(m.rate[3], vec![1.0, 0.5, 0.0]);
        assert_eq!(m.envelope[0], EnvelopePoint::Above(300.0));
        assert_eq!(m.envelope[1], EnvelopePoint::At(150.0), "1.0 at 100 N, 0.0 at 200 N");
        assert_eq!(m.envelope[2], EnvelopePoint::Below(100.0));
        assert_eq!(m.envelope[3], EnvelopePoint::At(200.0), "exactly 0.5 at 200 N");
        assert_eq!(m.by_force, vec![0.75, 0.375, 0.25]);
        assert_eq!(m.stood_by_force, m.by_force, "every failure here is a fall");
        assert!((m.overall - 11.0 / 24.0).abs() < 1e-6);
        assert_eq!((m.successes, m.trials), (11, 24));
        assert_eq!(s.direction_deg(1), 90.0);
        let opts = EvalOptions {
            push: s.clone(),
            ..EvalOptions::default()
        };
        let md = push_markdown(&[m], &opts);
        assert!(md.contains("| m | 75.0 | 37.5 | 25.0 |"), "{md}");
        // 11 of 24: the Wilson interval 27.89–64.93 %
        assert!(md.contains("| 45.8 | 27.9–64.9 |"), "{md}");
    }
}
