//! The per-iteration training log: `log.csv` (one row per iteration, numbered from 0 like
//! the runner's `IterationLog::iteration`) and its MCAP mirror `log.mcap`.
//!
//! After a resume from a checkpoint taken after `n` iterations, the rows of iterations
//! `0..n` are kept and the later ones dropped, since those iterations run again: every
//! iteration appears exactly once (`issue_16_resume_between_checkpoints_logs_each_iteration_once`).

use std::io::Write;
use std::path::{Path, PathBuf};

use crate::error::{IoContext, TrainError};
use crate::run_dir::write;

/// An open `log.csv`, appended one row per iteration.
#[derive(Debug)]
pub struct CsvLog {
    path: PathBuf,
    columns: usize,
    file: std::fs::File,
}

impl CsvLog {
    /// Opens `path` with `header` (the first column must be `iteration`). With
    /// `keep_below = Some(n)` (a resume) the rows of iterations `>= n` are dropped first, and
    /// an existing header must equal `header`; without, the file must not exist yet.
    pub fn open(path: &Path, header: &[&str], keep_below: Option<u64>) -> Result<Self, TrainError> {
        assert_eq!(header.first(), Some(&"iteration"), "the first column is the iteration");
        let head = header.join(",");
        match keep_below {
            Some(n) if path.exists() => {
                let text = std::fs::read_to_string(path).at(path)?;
                let mut lines = text.lines();
                if lines.next() != Some(head.as_str()) {
                    return Err(TrainError::run_dir(
                        path,
                        format!("header differs from this run's columns ({head})"),
                    ));
                }
                let mut kept = format!("{head}\n");
                for line in lines {
                    if row_iteration(line).is_some_and(|i| i < n) {
                        kept.push_str(line);
                        kept.push('\n');
                    }
                }
                write(path, kept.as_bytes())?;
            }
            _ => write(path, format!("{head}\n").as_bytes())?,
        }
        let file = std::fs::OpenOptions::new().append(true).open(path).at(path)?;
        Ok(Self {
            path: path.to_path_buf(),
            columns: header.len(),
            file,
        })
    }

    /// Appends one row (`iteration` first).
    pub fn append(&mut self, row: &[Cell]) -> Result<(), TrainError> {
        assert_eq!(row.len(), self.columns, "row width vs header");
        let fields: Vec<String> = row.iter().map(Cell::to_string).collect();
        writeln!(self.file, "{}", fields.join(",")).at(&self.path)
    }

    /// Flushes to disk (before a checkpoint).
    pub fn flush(&mut self) -> Result<(), TrainError> {
        self.file.flush().and_then(|_| self.file.sync_data()).at(&self.path)
    }

    /// The file.
    pub fn path(&self) -> &Path {
        &self.path
    }
}

/// One value of a log row: a count, or an f32 written as Rust prints it (shortest exact
/// form; `NaN` for a value not defined yet).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Cell {
    /// An iteration, a step count, …
    Int(u64),
    /// A loss, a rate, a time …
    Num(f32),
}

impl std::fmt::Display for Cell {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Cell::Int(v) => write!(f, "{v}"),
            Cell::Num(v) if v.is_finite() => write!(f, "{v}"),
            Cell::Num(_) => f.write_str("NaN"),
        }
    }
}

impl From<u64> for Cell {
    fn from(v: u64) -> Self {
        Cell::Int(v)
    }
}

impl From<usize> for Cell {
    fn from(v: usize) -> Self {
        Cell::Int(v as u64)
    }
}

impl From<f32> for Cell {
    fn from(v: f32) -> Self {
        Cell::Num(v)
    }
}

fn row_iteration(line: &str) -> Option<u64> {
    line.split(',').next().and_then(|f| f.parse().ok())
}

/// The rows of a CSV log: header and numbers (NaN where a value is not defined).
#[derive(Clone, Debug, PartialEq)]
pub struct LogTable {
    /// Column names.
    pub header: Vec<String>,
    /// One row per iteration, in order.
    pub rows: Vec<Vec<f64>>,
}

impl LogTable {
    /// Reads `path`; a row of the wrong width or a field that is not a number is an error
    /// naming the row and column, and so are repeated or decreasing iterations.
    pub fn read(path: &Path) -> Result<Self, TrainError> {
        let text = std::fs::read_to_string(path).at(path)?;
        let mut lines = text.lines();
        let header: Vec<String> = lines
            .next()
            .ok_or_else(|| TrainError::run_dir(path, "empty log"))?
            .split(',')
            .map(str::to_string)
            .collect();
        let mut rows = Vec::new();
        for (k, line) in lines.enumerate() {
            let fields: Vec<&str> = line.split(',').collect();
            if fields.len() != header.len() {
                return Err(TrainError::run_dir(
                    path,
                    format!("row {}: {} fields, header has {}", k + 2, fields.len(), header.len()),
                ));
            }
            let mut row = Vec::with_capacity(fields.len());
            for (h, f) in header.iter().zip(&fields) {
                let v: f64 = f
                    .parse()
                    .map_err(|_| TrainError::run_dir(path, format!("row {}: field {h}: not a number: {f:?}", k + 2)))?;
                row.push(v);
            }
            if let Some(prev) = rows.last().map(|r: &Vec<f64>| r[0])
                && !(row[0] > prev)
            {
                return Err(TrainError::run_dir(
                    path,
                    format!(
                        "row {}: iteration {} after {prev}: iterations must increase",
                        k + 2,
                        row[0]
                    ),
                ));
            }
            rows.push(row);
        }
        Ok(Self { header, rows })
    }

    /// The values of column `name`, if there is one.
    pub fn column(&self, name: &str) -> Option<Vec<f64>> {
        let c = self.header.iter().position(|h| h == name)?;
        Some(self.rows.iter().map(|r| r[c]).collect())
    }
}

/// Writes `table` as MCAP: topic `/locowm/train`, one JSON message per iteration with log
/// time = iteration seconds, under a JSON schema that requires every column and allows
/// `null` for a value not defined yet (the mean return before the first episode ends).
/// Returns the number of messages.
pub fn write_log_mcap(table: &LogTable, out: &Path) -> Result<usize, TrainError> {
    let props: serde_json::Map<String, serde_json::Value> = table
        .header
        .iter()
        .map(|h| (h.clone(), serde_json::json!({"type": ["number", "null"]})))
        .collect();
    let schema = serde_json::json!({
        "title": "locowm.TrainIteration",
        "description": "One PPO iteration; null marks a value not defined at that iteration (NaN in log.csv).",
        "type": "object",
        "properties": props,
        "required": table.header,
    });
    let mcap_err = |e: mcap::McapError| TrainError::run_dir(out, format!("writing MCAP: {e}"));
    let mut buf = std::io::Cursor::new(Vec::new());
    let mut w = mcap::WriteOptions::new()
        .compression(None)
        .create(&mut buf)
        .map_err(mcap_err)?;
    let sid = w
        .add_schema("locowm.TrainIteration", "jsonschema", schema.to_string().as_bytes())
        .map_err(mcap_err)?;
    let cid = w
        .add_channel(sid, "/locowm/train", "json", &std::collections::BTreeMap::new())
        .map_err(mcap_err)?;
    for (k, row) in table.rows.iter().enumerate() {
        let msg: serde_json::Map<String, serde_json::Value> = table
            .header
            .iter()
            .zip(row)
            .map(|(h, &v)| {
                (
                    h.clone(),
                    if v.is_finite() {
                        serde_json::json!(v)
                    } else {
                        serde_json::Value::Null
                    },
                )
            })
            .collect();
        let ns = (row[0] * 1e9) as u64;
        w.write_to_known_channel(
            &mcap::records::MessageHeader {
                channel_id: cid,
                sequence: k as u32,
                log_time: ns,
                publish_time: ns,
            },
            serde_json::Value::Object(msg).to_string().as_bytes(),
        )
        .map_err(mcap_err)?;
    }
    w.finish().map_err(mcap_err)?;
    drop(w);
    write(out, buf.get_ref())?;
    Ok(table.rows.len())
}
