//! Acceleration compensation (paper §4.3, appendix C.1.2): on flat ground with the payload on,
//! a robot follows scripted forward-speed profiles — steps 0 → +1 → −1 → +1 → 0 m/s and a
//! triangle wave between ±1 m/s — and is scored on how well its pitch follows the ideal tilt
//! θ* that leans into the acceleration. Any [`Controller`] runs unchanged; trials are robots of
//! one vectorised simulator from a fixed seed.

use locowm_adapter::Controller;
use locowm_sim::commands::CommandProfile;
use locowm_sim::{RobotModel, TerrainChoice};
use serde::{Deserialize, Serialize};

use crate::metrics::{G, Running, best_lag, correlation, ideal_pitch, roll_pitch};
use crate::protocol::{
    EvalError, EvalOptions, TIP_CHECK_FROM_STEP, check, check_actions, eval_env, payload_xy_in_base,
};

/// The command profiles, in the order they run.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum AccelProfile {
    /// Forward-speed steps 0 → +1 → −1 → +1 → 0 m/s, each held [`AccelSettings::hold_s`].
    Steps,
    /// A triangle wave between −1 and +1 m/s of period [`AccelSettings::period_s`].
    Triangle,
}

impl AccelProfile {
    /// Both profiles.
    pub const ALL: [AccelProfile; 2] = [AccelProfile::Steps, AccelProfile::Triangle];

    /// Its name in tables and files.
    pub fn name(self) -> &'static str {
        match self {
            AccelProfile::Steps => "steps",
            AccelProfile::Triangle => "triangle",
        }
    }
}

/// Timing of the acceleration protocol. The paper gives neither hold times nor periods; these
/// are ours (docs/decisions.md, "Acceleration compensation").
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AccelSettings {
    /// Hold time of each step, s.
    pub hold_s: f32,
    /// Period of the triangle wave, s.
    pub period_s: f32,
    /// Periods of the triangle wave.
    pub cycles: u32,
    /// Steps before this time are not measured (the landing), s.
    pub settle_s: f32,
    /// Largest lag searched between a_x and g·tan θ, s.
    pub max_lag_s: f32,
    /// Length of the acceleration event shown in the scatter (from the first step up), s.
    pub event_s: f32,
}

impl Default for AccelSettings {
    fn default() -> Self {
        Self {
            hold_s: 3.0,
            period_s: 4.0,
            cycles: 3,
            settle_s: 1.5,
            max_lag_s: 0.5,
            event_s: 1.5,
        }
    }
}

impl AccelSettings {
    /// Checks every field is a finite number in range.
    pub fn validate(&self) -> Result<(), EvalError> {
        let bad = |field: &'static str, value: f32, range: &'static str| Err(EvalError::Option { field, value, range });
        if !(self.hold_s.is_finite() && (0.5..=20.0).contains(&self.hold_s)) {
            return bad("accel.hold_s", self.hold_s, "[0.5, 20] s");
        }
        if !(self.period_s.is_finite() && (1.0..=40.0).contains(&self.period_s)) {
            return bad("accel.period_s", self.period_s, "[1, 40] s");
        }
        if !(1..=10).contains(&self.cycles) {
            return bad("accel.cycles", self.cycles as f32, "1..=10");
        }
        if !(self.settle_s.is_finite() && (0.0..self.hold_s).contains(&self.settle_s)) {
            return bad("accel.settle_s", self.settle_s, "[0, hold_s) s");
        }
        if !(self.max_lag_s.is_finite() && (0.0..=2.0).contains(&self.max_lag_s)) {
            return bad("accel.max_lag_s", self.max_lag_s, "[0, 2] s");
        }
        if !(self.event_s.is_finite() && self.event_s > 0.0 && self.event_s <= self.hold_s) {
            return bad("accel.event_s", self.event_s, "(0, hold_s] s");
        }
        Ok(())
    }

    /// The command profile and its duration, s.
    pub fn profile(&self, p: AccelProfile) -> (CommandProfile, f32) {
        match p {
            AccelProfile::Steps => (
                CommandProfile::Steps {
                    values: vec![0.0, 1.0, -1.0, 1.0, 0.0],
                    hold_s: self.hold_s,
                },
                5.0 * self.hold_s,
            ),
            AccelProfile::Triangle => (
                CommandProfile::Triangle {
                    amplitude: 1.0,
                    period_s: self.period_s,
                },
                self.cycles as f32 * self.period_s,
            ),
        }
    }
}

/// One acceleration trial, measured from [`AccelSettings::settle_s`] to the end.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct AccelTrial {
    /// The command profile.
    pub profile: AccelProfile,
    /// Pitch minus the ideal pitch θ*: RMS, peak, mean |·|, degrees.
    pub tilt_error_deg: [f32; 3],
    /// Correlation of g·tan θ with the forward acceleration a_x at zero lag.
    pub correlation: f32,
    /// The lag (s) that maximises that correlation; positive: the tilt follows a_x.
    pub lag_s: f32,
    /// The correlation at that lag.
    pub lag_correlation: f32,
    /// RMS of v_x − v_cmd in the heading frame, m/s.
    pub e_track: f32,
    /// Mean world-frame vertical base acceleration |a_z|, m/s².
    pub az_mean: f32,
    /// Largest slide of the payload on the platform (base-frame xy), m; NaN once it tipped.
    pub slide_m: f32,
    /// The payload stayed upright and on the platform for the whole trial.
    pub payload_kept: bool,
    /// The base or a hip touched the ground at some point.
    pub fell: bool,
}

/// The time series of one robot (trial 0 of a profile), for the figures.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct AccelTrace {
    /// Which profile.
    pub profile: Option<AccelProfile>,
    /// Time since the reset, s.
    pub t: Vec<f32>,
    /// Commanded forward speed, m/s.
    pub v_cmd: Vec<f32>,
    /// Forward speed in the heading frame, m/s.
    pub v_x: Vec<f32>,
    /// Pitch, degrees.
    pub pitch_deg: Vec<f32>,
    /// Ideal pitch θ*, degrees.
    pub ideal_pitch_deg: Vec<f32>,
    /// Forward acceleration in the heading frame over the last control step, m/s².
    pub a_x: Vec<f32>,
    /// g·tan θ, m/s².
    pub g_tan_pitch: Vec<f32>,
}

/// What the protocol measured.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct AccelResult {
    /// Every trial, the steps profile's first.
    pub trials: Vec<AccelTrial>,
    /// Trial 0 of each profile, in [`AccelProfile::ALL`] order.
    pub traces: Vec<AccelTrace>,
}

/// Heading (yaw) of an orientation quaternion `[x, y, z, w]`.
fn yaw(q: [f32; 4]) -> f32 {
    let [x, y, z, w] = q;
    (2.0 * (w * z + x * y)).atan2(1.0 - 2.0 * (y * y + z * z))
}

/// Runs both profiles with `opts.trials` robots each.
pub fn run_accel(
    controller: &mut dyn Controller,
    model: RobotModel,
    opts: &EvalOptions,
    progress: &mut dyn FnMut(usize, usize),
) -> Result<AccelResult, EvalError> {
    check(controller, opts)?;
    let s = &opts.accel;
    s.validate()?;
    let n = opts.trials;
    let mut result = AccelResult::default();
    let steps_of = |p: AccelProfile| -> usize {
        (s.profile(p).1 / locowm_sim::EnvConfig::default().control_dt()).round() as usize
    };
    let total: usize = AccelProfile::ALL.iter().map(|&p| steps_of(p)).sum();
    let mut done_before = 0;
    for profile in AccelProfile::ALL {
        let (command, duration) = s.profile(profile);
        let mut env = eval_env(TerrainChoice::Flat, duration + 1.0, model.clone(), n);
        let dt = env.config().control_dt();
        env.set_command_profile(Some(command));
        env.reset(opts.seed);
        let mut rec = crate::record::Recording::start(opts.record.as_ref(), "accel", &env, |_| profile.name().into())?;
        let steps = steps_of(profile);
        let settle = (s.settle_s / dt).round() as usize;
        let max_lag = (s.max_lag_s / dt).round() as usize;
        let mut actions = vec![0.0f32; n * locowm_spec::ACTIONS];
        let mut tilt = vec![Running::default(); n];
        let mut az = vec![Running::default(); n];
        let mut track = vec![Running::default(); n];
        let mut ax: Vec<Vec<f32>> = vec![Vec::with_capacity(steps); n];
        let mut gtan: Vec<Vec<f32>> = vec![Vec::with_capacity(steps); n];
        let mut v_prev = vec![f32::NAN; n];
        let mut tipped = vec![false; n];
        let mut tip_now = vec![false; n];
        let mut fell = vec![false; n];
        let mut slide_ref: Vec<Option<[f32; 2]>> = vec![None; n];
        let mut slide = vec![0.0f32; n];
        let mut trace = AccelTrace {
            profile: Some(profile),
            ..AccelTrace::default()
        };
        for step in 0..steps {
            controller.act(env.observations().0, n, &mut actions);
            check_actions(&actions, step)?;
            let out = env.step(&actions);
            tip_now.copy_from_slice(&out.info.payload_tipped);
            rec.capture(&out);
            rec.step(&env, (step + 1) as f32 * dt)?;
            for i in 0..n {
                if step + 1 >= TIP_CHECK_FROM_STEP && tip_now[i] {
                    tipped[i] = true;
                }
                fell[i] |= env.fallen(i);
                let k = env.base_kinematics(i);
                let psi = yaw(k.orientation_xyzw);
                let (c, sn) = (psi.cos(), psi.sin());
                let vx = c * k.linear_velocity[0] + sn * k.linear_velocity[1];
                let a = if v_prev[i].is_finite() {
                    (vx - v_prev[i]) / dt
                } else {
                    0.0
                };
                v_prev[i] = vx;
                let fa = env.ideal_acceleration(i);
                let theta_star = ideal_pitch(c * fa[0] + sn * fa[1]);
                let (_, pitch) = roll_pitch(k.orientation_xyzw);
                let cmd = env.command(i)[0];
                if i == 0 {
                    trace.t.push((step + 1) as f32 * dt);
                    trace.v_cmd.push(cmd);
                    trace.v_x.push(vx);
                    trace.pitch_deg.push(pitch.to_degrees());
                    trace.ideal_pitch_deg.push(theta_star.to_degrees());
                    trace.a_x.push(a);
                    trace.g_tan_pitch.push(G * pitch.tan());
                }
                if step < settle {
                    continue;
                }
                tilt[i].push((pitch - theta_star).to_degrees());
                az[i].push(k.linear_acceleration[2]);
                track[i].push(vx - cmd);
                ax[i].push(a);
                gtan[i].push(G * pitch.tan());
                if !tipped[i]
                    && let Some(p) = env.payload_status(i)
                {
                    let xy = payload_xy_in_base(&k, p.pose.translation.to_array());
                    let r = *slide_ref[i].get_or_insert(xy);
                    slide[i] = slide[i].max(((xy[0] - r[0]).powi(2) + (xy[1] - r[1]).powi(2)).sqrt());
                }
            }
            progress(done_before + step + 1, total);
        }
        done_before += steps;
        rec.finish()?;
        for i in 0..n {
            let st = tilt[i].stats();
            let (lag, lag_c) =
                best_lag(&ax[i], &gtan[i], max_lag).map_or((f32::NAN, f32::NAN), |(k, c)| (k as f32 * dt, c));
            result.trials.push(AccelTrial {
                profile,
                tilt_error_deg: st.map_or([f32::NAN; 3], |s| [s.rms, s.peak, s.mean_abs]),
                correlation: correlation(&ax[i], &gtan[i]).unwrap_or(f32::NAN),
                lag_s: lag,
                lag_correlation: lag_c,
                e_track: track[i].stats().map_or(f32::NAN, |s| s.rms),
                az_mean: az[i].stats().map_or(f32::NAN, |s| s.mean_abs),
                slide_m: if tipped[i] { f32::NAN } else { slide[i] },
                payload_kept: !tipped[i],
                fell: fell[i],
            });
        }
        result.traces.push(trace);
    }
    Ok(result)
}

/// One row of the acceleration table: a method on a profile, means over its trials.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct AccelRow {
    /// Method label.
    pub method: String,
    /// Profile name.
    pub profile: &'static str,
    /// Trials.
    pub trials: usize,
    /// Tilt error RMS, peak, mean |·|, degrees.
    pub tilt_error_deg: [f32; 3],
    /// Zero-lag correlation of g·tan θ with a_x.
    pub correlation: f32,
    /// Best lag, s.
    pub lag_s: f32,
    /// Tracking RMS, m/s.
    pub e_track: f32,
    /// Mean |a_z|, m/s².
    pub az_mean: f32,
    /// Largest payload slide, cm (trials that kept it).
    pub slide_cm: f32,
    /// Payload kept, percent.
    pub kept_pct: f32,
    /// Trials with a base or hip contact.
    pub fell: usize,
}

fn mean(v: impl Iterator<Item = f32>) -> f32 {
    let v: Vec<f32> = v.filter(|x| x.is_finite()).collect();
    if v.is_empty() {
        f32::NAN
    } else {
        v.iter().sum::<f32>() / v.len() as f32
    }
}

/// The table rows of one method's result.
pub fn accel_rows(method: &str, r: &AccelResult) -> Vec<AccelRow> {
    AccelProfile::ALL
        .iter()
        .map(|&p| {
            let t: Vec<&AccelTrial> = r.trials.iter().filter(|t| t.profile == p).collect();
            AccelRow {
                method: method.to_string(),
                profile: p.name(),
                trials: t.len(),
                tilt_error_deg: std::array::from_fn(|k| mean(t.iter().map(|x| x.tilt_error_deg[k]))),
                correlation: mean(t.iter().map(|x| x.correlation)),
                lag_s: mean(t.iter().map(|x| x.lag_s)),
                e_track: mean(t.iter().map(|x| x.e_track)),
                az_mean: mean(t.iter().map(|x| x.az_mean)),
                slide_cm: 100.0 * mean(t.iter().map(|x| x.slide_m)),
                kept_pct: 100.0 * t.iter().filter(|x| x.payload_kept).count() as f32 / t.len().max(1) as f32,
                fell: t.iter().filter(|x| x.fell).count(),
            }
        })
        .collect()
}

fn f(v: f32, digits: usize) -> String {
    if v.is_finite() {
        format!("{v:.digits$}")
    } else {
        "–".into()
    }
}

/// The Markdown table.
pub fn accel_markdown(rows: &[AccelRow], opts: &EvalOptions) -> String {
    let s = &opts.accel;
    let mut md = format!(
        "Acceleration compensation on flat ground with the payload: {} trial(s) per profile, seed {}; steps 0 → +1 → −1 → +1 → 0 m/s held {} s each, triangle ±1 m/s of period {} s × {}; measured after {} s. Tilt error = pitch − θ*, θ* = atan({}·ã_x / g) from the 1 Hz-filtered forward acceleration; lag > 0: the tilt follows a_x.\n\n",
        opts.trials,
        opts.seed,
        s.hold_s,
        s.period_s,
        s.cycles,
        s.settle_s,
        locowm_sim::IDEAL_GRAVITY_GAIN
    );
    md.push_str("| Method | Profile | Tilt err. RMS (°) | Peak (°) | Mean (°) | corr(g·tanθ, a_x) | Lag (s) | e_track (m/s) | \\|a_z\\| (m/s²) | Slide (cm) | Kept (%) | Fell |\n");
    md.push_str("|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|\n");
    for r in rows {
        md.push_str(&format!(
            "| {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} |\n",
            r.method,
            r.profile,
            f(r.tilt_error_deg[0], 2),
            f(r.tilt_error_deg[1], 2),
            f(r.tilt_error_deg[2], 2),
            f(r.correlation, 3),
            f(r.lag_s, 2),
            f(r.e_track, 3),
            f(r.az_mean, 2),
            f(r.slide_cm, 2),
            f(r.kept_pct, 1),
            r.fell
        ));
    }
    md
}

/// The CSV table.
pub fn accel_csv(rows: &[AccelRow]) -> String {
    let mut s = String::from(
        "method,profile,trials,tilt_rms_deg,tilt_peak_deg,tilt_mean_deg,correlation,lag_s,e_track,az_mean,slide_cm,kept_pct,fell\n",
    );
    for r in rows {
        s.push_str(&format!(
            "{},{},{},{},{},{},{},{},{},{},{},{},{}\n",
            r.method,
            r.profile,
            r.trials,
            r.tilt_error_deg[0],
            r.tilt_error_deg[1],
            r.tilt_error_deg[2],
            r.correlation,
            r.lag_s,
            r.e_track,
            r.az_mean,
            r.slide_cm,
            r.kept_pct,
            r.fell
        ));
    }
    s
}

/// The LaTeX table.
pub fn accel_latex(rows: &[AccelRow], opts: &EvalOptions) -> String {
    let mut s = String::from(
        "\\begin{tabular}{llrrrrrrrrr}\n\\toprule\nMethod & Profile & RMS (\\textdegree) & Peak (\\textdegree) & Mean (\\textdegree) & corr & Lag (s) & $e_\\text{track}$ & $|a_z|$ & Slide (cm) & Kept (\\%) \\\\\n\\midrule\n",
    );
    for r in rows {
        s.push_str(&format!(
            "{} & {} & {} & {} & {} & {} & {} & {} & {} & {} & {} \\\\\n",
            r.method.replace('_', "\\_"),
            r.profile,
            f(r.tilt_error_deg[0], 2),
            f(r.tilt_error_deg[1], 2),
            f(r.tilt_error_deg[2], 2),
            f(r.correlation, 3),
            f(r.lag_s, 2),
            f(r.e_track, 3),
            f(r.az_mean, 2),
            f(r.slide_cm, 2),
            f(r.kept_pct, 1)
        ));
    }
    s.push_str(&format!(
        "\\bottomrule\n\\end{{tabular}}\n% {} trial(s) per profile, seed {}\n",
        opts.trials, opts.seed
    ));
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn yaw_by_hand() {
        let h = 0.4f32;
        assert!((yaw([0.0, 0.0, h.sin(), h.cos()]) - 0.8).abs() < 1e-6);
        assert_eq!(yaw([0.0, 0.0, 0.0, 1.0]), 0.0);
    }

    #[test]
    fn settings_are_validated_by_field() {
        let mut s = AccelSettings::default();
        assert!(s.validate().is_ok());
        s.hold_s = f32::NAN;
        assert!(format!("{}", s.validate().unwrap_err()).contains("accel.hold_s"));
        let s = AccelSettings {
            settle_s: 5.0,
            ..AccelSettings::default()
        };
        assert!(format!("{}", s.validate().unwrap_err()).contains("accel.settle_s"));
    }

    #[test]
    fn profiles_follow_the_settings() {
        let s = AccelSettings::default();
        let (p, d) = s.profile(AccelProfile::Steps);
        assert_eq!(d, 15.0);
        assert_eq!(p.at(4.0)[0], 1.0);
        assert_eq!(p.at(7.0)[0], -1.0);
        assert_eq!(p.at(14.0)[0], 0.0);
        let (p, d) = s.profile(AccelProfile::Triangle);
        assert_eq!(d, 12.0);
        assert!((p.at(1.0)[0] - 1.0).abs() < 1e-6 && (p.at(3.0)[0] + 1.0).abs() < 1e-6);
    }

    #[test]
    fn rows_average_finite_values_and_count_keeps() {
        let t = |p, rms: f32, kept| AccelTrial {
            profile: p,
            tilt_error_deg: [rms, 2.0 * rms, rms / 2.0],
            correlation: 0.5,
            lag_s: 0.1,
            lag_correlation: 0.6,
            e_track: 0.2,
            az_mean: 1.0,
            slide_m: if kept { 0.01 } else { f32::NAN },
            payload_kept: kept,
            fell: false,
        };
        let r = AccelResult {
            trials: vec![
                t(AccelProfile::Steps, 1.0, true),
                t(AccelProfile::Steps, 3.0, false),
                t(AccelProfile::Triangle, 2.0, true),
            ],
            traces: Vec::new(),
        };
        let rows = accel_rows("m", &r);
        assert_eq!(rows[0].tilt_error_deg, [2.0, 4.0, 1.0]);
        assert_eq!(rows[0].kept_pct, 50.0);
        assert!(
            (rows[0].slide_cm - 1.0).abs() < 1e-5,
            "the tipped trial's NaN slide is left out"
        );
        assert_eq!(rows[1].trials, 1);
    }
}
