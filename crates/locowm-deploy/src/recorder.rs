//! The flight recorder: every tick's inputs, observation, action, output and watchdog state to
//! an MCAP file (JSON messages with a JSON schema; Foxglove and Python's `mcap` open it),
//! written by a background thread so the control tick never waits on the disk. A full queue
//! drops the record and counts it; the file is written as `<path>.tmp` and renamed into place
//! when the recorder finishes.

use std::path::{Path, PathBuf};
use std::sync::mpsc::{Receiver, SyncSender, TrySendError, sync_channel};
use std::thread::JoinHandle;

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
    /// The observation the controller saw.
    pub observation: [f32; 262],
    /// The output.
    pub out: TickOutput,
}

const SCHEMA: &str = r#"{"title":"locowm.DeployTick","type":"object","properties":{"tick":{"type":"integer"},"t_s":{"type":"number"},"fresh":{"type":"boolean"},"command":{"type":["array","null"]},"ang_vel":{"type":["array","null"]},"gravity":{"type":["array","null"]},"q":{"type":["array","null"]},"qd":{"type":["array","null"]},"observation":{"type":"array"},"action":{"type":"array"},"leg_targets":{"type":"array"},"wheel_velocity":{"type":"array"},"fault":{"type":["string","null"]}},"required":["tick","t_s","fresh","observation","action","leg_targets","wheel_velocity","fault"]}"#;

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
            "command": fr.map(|s| arr(&s.command)),
            "ang_vel": fr.map(|s| arr(&s.ang_vel)),
            "gravity": fr.map(|s| arr(&s.gravity.unwrap_or_else(|| crate::projected_gravity(s.orientation_xyzw)))),
            "q": fr.map(|s| arr(&s.q)),
            "qd": fr.map(|s| arr(&s.qd)),
            "observation": arr(&r.observation),
            "action": arr(&r.out.action),
            "leg_targets": arr(&r.out.leg_targets),
            "wheel_velocity": arr(&r.out.wheel_velocity),
            "fault": r.out.fault.map(|x: Fault| format!("{x:?}")),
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
                observation: [0.5; 262],
                out,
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
        let _ = std::fs::remove_file(&path);
    }
}
