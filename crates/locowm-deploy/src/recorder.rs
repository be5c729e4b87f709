//! The flight recorder: every tick's inputs, observation, action, output and watchdog state to
//! an MCAP file (JSON messages with a JSON schema; Foxglove and Python's `mcap` open it),
//! written by a background thread so the control tick never waits on the disk. A full queue
//! drops the record and counts it; the file is written as `<path>.tmp` and renamed into place
//! when the recorder finishes or is dropped (a process killed mid-run leaves the `.tmp`, whose
//! messages up to the last buffered write an MCAP stream reader still reads).

use std::path::{Path, PathBuf};
use std::sync::mpsc::{Receiver, SyncSender, TrySendError, sync_channel};
use std::thread::JoinHandle;

use locowm_adapter::Trace;
use locowm_spec::{ACTIONS, FORECAST, POLICY_OBS};

use crate::{Fault, SensorFrame, TickOutput};

/// Records a tick holds; the queue has room for this many before it drops.
pub const QUEUE: usize = 1024;

/// One tick, as queued (fixed-size: queueing it allocates nothing).
#[derive(Clone, Copy, Debug)]
pub struct TickRecord {
    /// Tick index.
    pub tick: u64,
    /// The sensor frame used (the last one when none arrived), if any.
    pub frame: Option<SensorFrame>,
    /// Whether a new frame arrived this tick.
    pub fresh: bool,
    /// Whether the runtime built an observation this tick (not when the watchdog held it on
    /// the input: the file then has `null`).
    pub observed: bool,
    /// The observation the controller saw.
    pub observation: [f32; POLICY_OBS],
    /// The output.
    pub out: TickOutput,
    /// The composed controller's parts this tick, when it has them and acted.
    pub parts: Option<TickParts>,
}

/// A composed controller's tick, fixed-size: the base action, what the correction read and the
/// correction (`out.action = base_action + correction`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TickParts {
    /// a_b.
    pub base_action: [f32; ACTIONS],
    /// The forecast's first `forecast_len` values (45 for LocoWM, React and WM-QP; 9 for Recon).
    pub forecast: [f32; FORECAST],
    /// How many of `forecast` are set.
    pub forecast_len: usize,
    /// a_r (or WM-QP's δ).
    pub correction: [f32; ACTIONS],
}

impl TickParts {
    /// Copies a trace; `None` when its widths are not the policy's (16 actions, at most H × 9
    /// forecast values).
    pub fn from_trace(t: &Trace<'_>) -> Option<Self> {
        let mut forecast = [0.0; FORECAST];
        if t.base_action.len() != ACTIONS || t.correction.len() != ACTIONS || t.forecast.len() > forecast.len() {
            return None;
        }
        forecast[..t.forecast.len()].copy_from_slice(t.forecast);
        Some(Self {
            base_action: t.base_action.try_into().ok()?,
            forecast,
            forecast_len: t.forecast.len(),
            correction: t.correction.try_into().ok()?,
        })
    }
}

const SCHEMA: &str = r#"{"title":"locowm.DeployTick","type":"object","properties":{"tick":{"type":"integer"},"t_s":{"type":"number"},"fresh":{"type":"boolean"},"observed":{"type":"boolean"},"command":{"type":["array","null"]},"ang_vel":{"type":["array","null"]},"gravity":{"type":["array","null"]},"q":{"type":["array","null"]},"qd":{"type":["array","null"]},"observation":{"type":["array","null"]},"action":{"type":"array"},"leg_targets":{"type":"array"},"wheel_velocity":{"type":"array"},"fault":{"type":["string","null"]},"base_action":{"type":["array","null"]},"forecast":{"type":["array","null"]},"correction":{"type":["array","null"]}},"required":["tick","t_s","fresh","observed","observation","action","leg_targets","wheel_velocity","fault","base_action","forecast","correction"]}"#;

/// Why the recorder failed.
#[derive(Debug, thiserror::Error)]
#[error("{}: {reason}", path.display())]
pub struct RecorderError {
    /// The file.
    pub path: PathBuf,
    /// What went wrong.
    pub reason: String,
}

/// The flight recorder.
#[derive(Debug)]
pub struct Recorder {
    tx: Option<SyncSender<TickRecord>>,
    writer: Option<JoinHandle<Result<u64, RecorderError>>>,
    dropped: u64,
    path: PathBuf,
}

fn f(v: f32) -> serde_json::Value {
    if v.is_finite() {
        serde_json::json!(v)
    } else {
        serde_json::Value::Null
    }
}

fn arr(v: &[f32]) -> serde_json::Value {
    serde_json::Value::Array(v.iter().map(|&x| f(x)).collect())
}

fn write_all(path: &Path, rx: Receiver<TickRecord>, control_dt: f32) -> Result<u64, RecorderError> {
    let e = |reason: String| RecorderError {
        path: path.to_path_buf(),
        reason,
    };
    let tmp = path.with_extension("mcap.tmp");
    let file = std::fs::File::create(&tmp).map_err(|x| e(x.to_string()))?;
    let mut w = mcap::WriteOptions::new()
        .compression(None)
        .create(std::io::BufWriter::new(file))
        .map_err(|x| e(x.to_string()))?;
    let sid = w
        .add_schema("locowm.DeployTick", "jsonschema", SCHEMA.as_bytes())
        .map_err(|x| e(x.to_string()))?;
    let cid = w
        .add_channel(sid, "/locowm/deploy", "json", &std::collections::BTreeMap::new())
        .map_err(|x| e(x.to_string()))?;
    let mut n = 0u64;
    for r in rx {
        let fr = r.frame;
        let msg = serde_json::json!({
            "tick": r.tick,
            "t_s": r.tick as f64 * f64::from(control_dt),
            "fresh": r.fresh,
            "observed": r.observed,
            "command": fr.map(|s| arr(&s.command)),
            "ang_vel": fr.map(|s| arr(&s.ang_vel)),
            "gravity": fr.map(|s| arr(&s.gravity.unwrap_or_else(|| crate::projected_gravity(s.orientation_xyzw)))),
            "q": fr.map(|s| arr(&s.q)),
            "qd": fr.map(|s| arr(&s.qd)),
            "observation": r.observed.then(|| arr(&r.observation)),
            "action": arr(&r.out.action),
            "leg_targets": arr(&r.out.leg_targets),
            "wheel_velocity": arr(&r.out.wheel_velocity),
            "fault": r.out.fault.map(|x: Fault| format!("{x:?}")),
            "base_action": r.parts.map(|p| arr(&p.base_action)),
            "forecast": r.parts.map(|p| arr(&p.forecast[..p.forecast_len])),
            "correction": r.parts.map(|p| arr(&p.correction)),
        });
        let ns = (r.tick as f64 * f64::from(control_dt) * 1e9) as u64;
        w.write_to_known_channel(
            &mcap::records::MessageHeader {
                channel_id: cid,
                sequence: r.tick as u32,
                log_time: ns,
                publish_time: ns,
            },
            msg.to_string().as_bytes(),
        )
        .map_err(|x| e(x.to_string()))?;
        n += 1;
    }
    w.finish().map_err(|x| e(x.to_string()))?;
    drop(w);
    std::fs::rename(&tmp, path).map_err(|x| e(x.to_string()))?;
    Ok(n)
}

impl Recorder {
    /// Starts recording to `path` at control period `control_dt`.
    pub fn create(path: &Path, control_dt: f32) -> Result<Self, RecorderError> {
        let (tx, rx) = sync_channel(QUEUE);
        let p = path.to_path_buf();
        let writer = std::thread::Builder::new()
            .name("flight-recorder".into())
            .spawn(move || write_all(&p, rx, control_dt))
            .map_err(|x| RecorderError {
                path: path.to_path_buf(),
                reason: x.to_string(),
            })?;
        Ok(Self {
            tx: Some(tx),
            writer: Some(writer),
            dropped: 0,
            path: path.to_path_buf(),
        })
    }

    /// Queues one tick without waiting; a full queue drops it (counted).
    pub fn record(&mut self, r: TickRecord) {
        if let Some(tx) = &self.tx {
            match tx.try_send(r) {
                Ok(()) => {}
                Err(TrySendError::Full(_)) | Err(TrySendError::Disconnected(_)) => self.dropped += 1,
            }
        }
    }

    /// Records dropped so far.
    pub fn dropped(&self) -> u64 {
        self.dropped
    }

    /// Flushes, closes and renames the file into place; returns the records written.
    pub fn finish(mut self) -> Result<u64, RecorderError> {
        self.close()
    }

    fn close(&mut self) -> Result<u64, RecorderError> {
        self.tx.take();
        match self.writer.take() {
            Some(h) => h.join().map_err(|_| RecorderError {
                path: self.path.clone(),
                reason: "the writer thread panicked".into(),
            })?,
            None => Ok(0),
        }
    }
}

impl Drop for Recorder {
    /// Finishes the file as [`Recorder::finish`] does; an error (which `finish` would return)
    /// is printed to stderr, since a drop cannot return it.
    fn drop(&mut self) {
        if let Err(e) = self.close() {
            eprintln!("flight recorder: {e}");
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_tick_reaches_the_file() {
        let path = std::env::temp_dir().join(format!("locowm-recorder-{}.mcap", std::process::id()));
        let mut r = Recorder::create(&path, 0.02).unwrap();
        for tick in 0..30u64 {
            let mut out = TickOutput::safe(Fault::Stale(1));
            if tick % 2 == 0 {
                out.fault = None;
                out.action = [tick as f32; 16];
            }
            r.record(TickRecord {
                tick,
                frame: (tick > 0).then(SensorFrame::default),
                fresh: tick > 0,
                observed: tick != 5,
                observation: [0.5; 262],
                out,
                parts: (tick % 2 == 0).then(|| {
                    let z = [0.25f32; 9];
                    let t = Trace {
                        base_action: &[1.0; 16],
                        forecast: &z,
                        correction: &[tick as f32 - 1.0; 16],
                    };
                    TickParts::from_trace(&t).unwrap()
                }),
            });
        }
        assert_eq!(r.dropped(), 0);
        assert_eq!(r.finish().unwrap(), 30);
        assert!(!path.with_extension("mcap.tmp").exists(), "renamed into place");
        let bytes = std::fs::read(&path).unwrap();
        let msgs: Vec<serde_json::Value> = mcap::MessageStream::new(&bytes)
            .unwrap()
            .map(|m| serde_json::from_slice(&m.unwrap().data).unwrap())
            .collect();
        assert_eq!(msgs.len(), 30);
        assert_eq!(msgs[4]["action"][0], 4.0);
        assert_eq!(msgs[3]["fault"], "Stale(1)");
        assert!(msgs[0]["q"].is_null() && msgs[1]["q"].is_array());
        assert_eq!(msgs[7]["observation"].as_array().unwrap().len(), 262);
        assert!(msgs[5]["observation"].is_null() && msgs[5]["observed"] == false);
        // the parts: present on the ticks that acted, the forecast at its own width
        assert!(msgs[3]["base_action"].is_null() && msgs[3]["correction"].is_null());
        assert_eq!(msgs[4]["base_action"][0], 1.0);
        assert_eq!(msgs[4]["correction"][15], 3.0);
        assert_eq!(msgs[4]["forecast"].as_array().unwrap().len(), 9);
        let _ = std::fs::remove_file(&path);
    }

    #[test]
    fn a_dropped_recorder_finishes_its_file() {
        let path = std::env::temp_dir().join(format!("locowm-recorder-drop-{}.mcap", std::process::id()));
        {
            let mut r = Recorder::create(&path, 0.02).unwrap();
            for tick in 0..3u64 {
                r.record(TickRecord {
                    tick,
                    frame: None,
                    fresh: false,
                    observed: false,
                    observation: [0.0; 262],
                    out: TickOutput::safe(Fault::Stale(1)),
                    parts: None,
                });
            }
        }
        let bytes = std::fs::read(&path).unwrap();
        assert_eq!(mcap::MessageStream::new(&bytes).unwrap().count(), 3);
        assert!(!path.with_extension("mcap.tmp").exists());
        let _ = std::fs::remove_file(&path);
    }

    #[test]
    fn parts_refuse_foreign_widths() {
        let (short, base, long, full) = ([0.0f32; 15], [0.0f32; 16], [0.0f32; 46], [0.0f32; 45]);
        let t = |b, f| Trace {
            base_action: b,
            forecast: f,
            correction: &base,
        };
        assert!(TickParts::from_trace(&t(&short, &full)).is_none());
        assert!(TickParts::from_trace(&t(&base, &long)).is_none());
        assert_eq!(TickParts::from_trace(&t(&base, &full)).unwrap().forecast_len, 45);
    }
}
