//! Episode replay files for Foxglove (issue 18): one MCAP per recorded trial with
//! - `/tf`: a `foxglove.FrameTransform` per link per control step (each link in its URDF
//!   parent's frame, the root in `world`; the payload in `world`);
//! - `/scene`: one `foxglove.SceneUpdate` at the start — every link's collision shapes in its
//!   own frame, the payload, and the terrain patch the trial drives over (triangles in `world`,
//!   blocks as cubes);
//! - `/locowm/state`: the simulator's state (`locowm.Go2wState`, also what `cargo xtask
//!   rollout` writes).
//!
//! JSON messages with JSON schemas. The two Foxglove schemas are named as Foxglove publishes
//! them and list the fields this file writes, so the app draws them and any JSON-schema
//! reader can check them.

use std::collections::BTreeMap;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

use locowm_sim::{Go2wVecEnv, JOINTS, LinkShape, Pose, Rotation, StepOutput, Vector};
use serde_json::{Value, json};

/// The state channel's schema (`locowm.Go2wState`).
pub const STATE_SCHEMA: &str = r#"{
  "type": "object",
  "title": "locowm.Go2wState",
  "properties": {
    "t": {"type": "number", "description": "seconds since the rollout started"},
    "episode": {"type": "integer", "description": "episode index, from 0"},
    "episode_end": {"type": ["string", "null"], "enum": ["terminated", "time_out", null],
      "description": "set on the last step of an episode; the next message is the new episode's first state"},
    "command": {"type": "array", "items": {"type": "number"}},
    "reward": {"type": "number"},
    "base": {"type": "object", "properties": {
      "position": {"type": "array", "items": {"type": "number"}},
      "orientation_xyzw": {"type": "array", "items": {"type": "number"}},
      "linear_velocity": {"type": "array", "items": {"type": "number"}},
      "angular_velocity": {"type": "array", "items": {"type": "number"}},
      "linear_acceleration": {"type": "array", "items": {"type": "number"}}},
      "required": ["position", "orientation_xyzw", "linear_velocity", "angular_velocity", "linear_acceleration"]},
    "joints": {"type": "object", "properties": {
      "names": {"type": "array", "items": {"type": "string"}},
      "position": {"type": "array", "items": {"type": "number"}},
      "velocity": {"type": "array", "items": {"type": "number"}},
      "torque": {"type": "array", "items": {"type": "number"}}},
      "required": ["names", "position", "velocity", "torque"]},
    "wheel_contact_force": {"type": "array", "items": {"type": "array", "items": {"type": "number"}}},
    "payload": {"type": ["object", "null"], "properties": {
      "position": {"type": "array", "items": {"type": "number"}},
      "orientation_xyzw": {"type": "array", "items": {"type": "number"}},
      "tipped": {"type": "boolean"}, "dropped": {"type": "boolean"}},
      "required": ["position", "orientation_xyzw", "tipped", "dropped"]}
  },
  "required": ["t", "episode", "episode_end", "command", "reward", "base", "joints", "wheel_contact_force", "payload"]
}"#;

const TIME: &str = r#"{"type": "object", "properties": {"sec": {"type": "integer", "minimum": 0}, "nsec": {"type": "integer", "minimum": 0, "maximum": 999999999}}, "required": ["sec", "nsec"]}"#;
const VEC3: &str = r#"{"type": "object", "properties": {"x": {"type": "number"}, "y": {"type": "number"}, "z": {"type": "number"}}, "required": ["x", "y", "z"]}"#;
const QUAT: &str = r#"{"type": "object", "properties": {"x": {"type": "number"}, "y": {"type": "number"}, "z": {"type": "number"}, "w": {"type": "number"}}, "required": ["x", "y", "z", "w"]}"#;
const COLOR: &str = r#"{"type": "object", "properties": {"r": {"type": "number"}, "g": {"type": "number"}, "b": {"type": "number"}, "a": {"type": "number"}}, "required": ["r", "g", "b", "a"]}"#;

/// `foxglove.FrameTransform` as a JSON schema.
pub fn frame_transform_schema() -> String {
    format!(
        r#"{{"title": "foxglove.FrameTransform", "description": "A transform between two reference frames in 3D space", "type": "object", "properties": {{"timestamp": {TIME}, "parent_frame_id": {{"type": "string"}}, "child_frame_id": {{"type": "string"}}, "translation": {VEC3}, "rotation": {QUAT}}}, "required": ["timestamp", "parent_frame_id", "child_frame_id", "translation", "rotation"]}}"#
    )
}

/// `foxglove.SceneUpdate` as a JSON schema (the primitives this file writes: cubes,
/// cylinders, spheres, triangle lists).
pub fn scene_update_schema() -> String {
    let pose = format!(
        r#"{{"type": "object", "properties": {{"position": {VEC3}, "orientation": {QUAT}}}, "required": ["position", "orientation"]}}"#
    );
    let sized = |extra: &str| {
        format!(
            r#"{{"type": "array", "items": {{"type": "object", "properties": {{"pose": {pose}, "size": {VEC3}, "color": {COLOR}{extra}}}, "required": ["pose", "size", "color"]}}}}"#
        )
    };
    let cubes = sized("");
    let spheres = sized("");
    let cylinders = sized(r#", "bottom_scale": {"type": "number"}, "top_scale": {"type": "number"}"#);
    let triangles = format!(
        r#"{{"type": "array", "items": {{"type": "object", "properties": {{"pose": {pose}, "points": {{"type": "array", "items": {VEC3}}}, "color": {COLOR}, "colors": {{"type": "array", "items": {COLOR}}}, "indices": {{"type": "array", "items": {{"type": "integer", "minimum": 0}}}}}}, "required": ["pose", "points", "color"]}}}}"#
    );
    format!(
        r#"{{"title": "foxglove.SceneUpdate", "description": "An update to the entities displayed in a 3D scene", "type": "object", "properties": {{"deletions": {{"type": "array", "items": {{"type": "object"}}}}, "entities": {{"type": "array", "items": {{"type": "object", "properties": {{"timestamp": {TIME}, "frame_id": {{"type": "string"}}, "id": {{"type": "string"}}, "lifetime": {TIME}, "frame_locked": {{"type": "boolean"}}, "metadata": {{"type": "array"}}, "arrows": {{"type": "array"}}, "cubes": {cubes}, "spheres": {spheres}, "cylinders": {cylinders}, "lines": {{"type": "array"}}, "triangles": {triangles}, "texts": {{"type": "array"}}, "models": {{"type": "array"}}}}, "required": ["timestamp", "frame_id", "id", "lifetime", "frame_locked"]}}}}}}, "required": ["deletions", "entities"]}}"#
    )
}

/// Why a recording could not be written.
#[derive(Debug, thiserror::Error)]
#[error("{}: {reason}", path.display())]
pub struct RecordError {
    /// The file.
    pub path: PathBuf,
    /// What went wrong.
    pub reason: String,
}

/// The state message of environment `i` after a step.
pub fn state_message(env: &Go2wVecEnv, i: usize, t: f32, episode: usize, end: Option<&str>, reward: f32) -> Value {
    let (pose, v, wv) = env.base_state(i);
    let (q, qd) = env.joint_state(i);
    let wheels: Vec<[f32; 3]> = env.wheel_forces(i).iter().map(|f| f.to_array()).collect();
    let payload = env.payload_status(i).map(|p| {
        json!({"position": p.pose.translation.to_array(), "orientation_xyzw": p.pose.rotation.to_array(),
               "tipped": p.tipped, "dropped": p.dropped})
    });
    json!({
        "t": t,
        "episode": episode,
        "episode_end": end,
        "command": env.command(i),
        "reward": reward,
        "base": {"position": pose.translation.to_array(), "orientation_xyzw": pose.rotation.to_array(),
                 "linear_velocity": v.to_array(), "angular_velocity": wv.to_array(),
                 "linear_acceleration": env.base_acceleration(i).to_array()},
        "joints": {"names": JOINTS, "position": q, "velocity": qd, "torque": env.last_torques(i)},
        "wheel_contact_force": wheels,
        "payload": payload,
    })
}

/// One `/locowm/state` message read back from a recording ([`read_states`]): the typed form
/// of what [`state_message`] writes.
#[derive(Clone, Debug, PartialEq, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StateRecord {
    /// Seconds since the rollout started.
    pub t: f32,
    /// Episode index, from 0.
    pub episode: usize,
    /// `"terminated"` or `"time_out"` on an episode's last step.
    pub episode_end: Option<String>,
    /// The command (v_x, v_y, ω_z).
    pub command: [f32; 3],
    /// The step's reward.
    pub reward: f32,
    /// The base (root) state, world frame.
    pub base: BaseRecord,
    /// The 16 joints in [`JOINTS`] order.
    pub joints: JointsRecord,
    /// Each wheel's contact force, world frame, N (FR, FL, RR, RL).
    pub wheel_contact_force: [[f32; 3]; 4],
    /// The payload, where the trial carries one.
    pub payload: Option<PayloadRecord>,
}

/// The base state of a [`StateRecord`].
#[derive(Clone, Debug, PartialEq, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BaseRecord {
    /// Position, m.
    pub position: [f32; 3],
    /// Orientation quaternion (x, y, z, w).
    pub orientation_xyzw: [f32; 4],
    /// Linear velocity, m/s.
    pub linear_velocity: [f32; 3],
    /// Angular velocity, rad/s.
    pub angular_velocity: [f32; 3],
    /// Linear acceleration, m/s².
    pub linear_acceleration: [f32; 3],
}

/// The joint state of a [`StateRecord`].
#[derive(Clone, Debug, PartialEq, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct JointsRecord {
    /// The joint names; must be [`JOINTS`].
    pub names: Vec<String>,
    /// Positions, rad.
    pub position: [f32; 16],
    /// Velocities, rad/s.
    pub velocity: [f32; 16],
    /// The torques last applied, N·m.
    pub torque: [f32; 16],
}

/// The payload of a [`StateRecord`].
#[derive(Clone, Debug, PartialEq, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PayloadRecord {
    /// Position, m.
    pub position: [f32; 3],
    /// Orientation quaternion (x, y, z, w).
    pub orientation_xyzw: [f32; 4],
    /// Tipped over (the success criterion's failure).
    pub tipped: bool,
    /// Fell off the platform.
    pub dropped: bool,
}

/// Every `/locowm/state` message of a recording (`eval --record`, `xtask rollout`), in order.
/// A file that is not MCAP, a message that is not a state, a missing or mistyped field, joint
/// names other than [`JOINTS`], or a non-finite number is an error naming the file, the message
/// and the field.
pub fn read_states(path: &Path) -> Result<Vec<StateRecord>, RecordError> {
    let e = |r: String| RecordError {
        path: path.to_path_buf(),
        reason: r,
    };
    let bytes = std::fs::read(path).map_err(|x| e(x.to_string()))?;
    let stream = mcap::MessageStream::new(&bytes).map_err(|x| e(format!("not readable MCAP: {x}")))?;
    let mut out = Vec::new();
    for (k, m) in stream.enumerate() {
        let m = m.map_err(|x| e(format!("record {k}: not readable MCAP: {x}")))?;
        if m.channel.topic != "/locowm/state" {
            continue;
        }
        let n = out.len();
        let mut de = serde_json::Deserializer::from_slice(&m.data);
        let s: StateRecord = serde_path_to_error::deserialize(&mut de)
            .map_err(|x| e(format!("state message {n}: field `{}`: {}", x.path(), x.inner())))?;
        if s.joints.names.iter().map(String::as_str).ne(JOINTS.iter().copied()) {
            return Err(e(format!(
                "state message {n}: field `joints.names` is not locowm's joint order"
            )));
        }
        let b = &s.base;
        let groups: [(&str, &[f32]); 12] = [
            ("t", std::slice::from_ref(&s.t)),
            ("command", &s.command),
            ("reward", std::slice::from_ref(&s.reward)),
            ("base.position", &b.position),
            ("base.orientation_xyzw", &b.orientation_xyzw),
            ("base.linear_velocity", &b.linear_velocity),
            ("base.angular_velocity", &b.angular_velocity),
            ("base.linear_acceleration", &b.linear_acceleration),
            ("joints.position", &s.joints.position),
            ("joints.velocity", &s.joints.velocity),
            ("joints.torque", &s.joints.torque),
            ("wheel_contact_force", s.wheel_contact_force.as_flattened()),
        ];
        for (field, v) in groups {
            if let Some(i) = v.iter().position(|x| !x.is_finite()) {
                return Err(e(format!("state message {n}: field `{field}[{i}]` is not finite")));
            }
        }
        if let Some(p) = &s.payload
            && p.position.iter().chain(&p.orientation_xyzw).any(|x| !x.is_finite())
        {
            return Err(e(format!("state message {n}: field `payload` has a non-finite number")));
        }
        out.push(s);
    }
    if out.is_empty() {
        return Err(e("no /locowm/state messages".into()));
    }
    Ok(out)
}

fn time(t: f64) -> Value {
    let ns = (t.max(0.0) * 1e9).round() as u64;
    json!({"sec": ns / 1_000_000_000, "nsec": ns % 1_000_000_000})
}

/// A coordinate for the viewer, to 1 µm (or 1e-6 of a unit quaternion): a third of the bytes
/// of f32's shortest text.
fn r6(v: f32) -> f64 {
    (f64::from(v) * 1e6).round() / 1e6
}

fn vec3(v: Vector) -> Value {
    json!({"x": r6(v.x), "y": r6(v.y), "z": r6(v.z)})
}

fn quat(q: Rotation) -> Value {
    json!({"x": r6(q.x), "y": r6(q.y), "z": r6(q.z), "w": r6(q.w)})
}

fn pose_json(p: &Pose) -> Value {
    json!({"position": vec3(p.translation), "orientation": quat(p.rotation)})
}

fn color(r: f32, g: f32, b: f32, a: f32) -> Value {
    json!({"r": r, "g": g, "b": b, "a": a})
}

/// The frame id of the payload.
pub const PAYLOAD_FRAME: &str = "payload";
/// The fixed frame.
pub const WORLD_FRAME: &str = "world";

/// Half-width of the terrain patch across the driving direction, m.
const PATCH_HALF_Y: f32 = 1.5;
/// Terrain patch behind / ahead of the spawn point, m.
const PATCH_X: [f32; 2] = [-1.5, 18.0];

/// The scene: links' shapes (each in its link frame), the payload, the terrain around `i`'s
/// spawn point.
fn scene(env: &Go2wVecEnv, i: usize) -> Value {
    let w = env.world(i);
    let grey = color(0.75, 0.75, 0.78, 1.0);
    let mut entities: Vec<Value> = Vec::new();
    let entity = |frame: &str,
                  id: &str,
                  cubes: Vec<Value>,
                  cylinders: Vec<Value>,
                  spheres: Vec<Value>,
                  triangles: Vec<Value>| {
        json!({"timestamp": time(0.0), "frame_id": frame, "id": id, "lifetime": time(0.0), "frame_locked": true,
               "metadata": [], "arrows": [], "cubes": cubes, "spheres": spheres, "cylinders": cylinders,
               "lines": [], "triangles": triangles, "texts": [], "models": []})
    };
    // parry cylinders stand along y, Foxglove's along z
    let y_up = Rotation::from_rotation_x(-std::f32::consts::FRAC_PI_2);
    for link in w.links() {
        let (mut cubes, mut cylinders, mut spheres) = (Vec::new(), Vec::new(), Vec::new());
        for (p, shape) in &link.shapes {
            match *shape {
                LinkShape::Cuboid { half } => cubes.push(json!({"pose": pose_json(p),
                    "size": {"x": 2.0 * half[0], "y": 2.0 * half[1], "z": 2.0 * half[2]}, "color": grey})),
                LinkShape::Cylinder { radius, half_height } => {
                    let q = Pose::from_parts(p.translation, p.rotation * y_up);
                    cylinders.push(json!({"pose": pose_json(&q), "size": {"x": 2.0 * radius, "y": 2.0 * radius, "z": 2.0 * half_height},
                        "bottom_scale": 1.0, "top_scale": 1.0, "color": color(0.2, 0.2, 0.22, 1.0)}));
                }
                LinkShape::Ball { radius } => spheres.push(json!({"pose": pose_json(p),
                    "size": {"x": 2.0 * radius, "y": 2.0 * radius, "z": 2.0 * radius}, "color": grey})),
                LinkShape::Other => {}
            }
        }
        entities.push(entity(
            &link.name,
            &format!("link/{}", link.name),
            cubes,
            cylinders,
            spheres,
            Vec::new(),
        ));
    }
    if let Some(c) = env.payload_config(i) {
        let cyl = json!({"pose": pose_json(&Pose::IDENTITY), "size": {"x": 2.0 * c.radius, "y": 2.0 * c.radius, "z": c.height},
            "bottom_scale": 1.0, "top_scale": 1.0, "color": color(0.9, 0.45, 0.1, 1.0)});
        entities.push(entity(
            PAYLOAD_FRAME,
            "payload",
            Vec::new(),
            vec![cyl],
            Vec::new(),
            Vec::new(),
        ));
    }
    // the terrain patch: the height field's triangles, blocks as boxes
    let map = env.height_map();
    let o = env.origin(i);
    let (x_lo, x_hi) = (o[0] + PATCH_X[0], o[0] + PATCH_X[1]);
    let (y_lo, y_hi) = (o[1] - PATCH_HALF_Y, o[1] + PATCH_HALF_Y);
    let ix = |x: f32| (((x - map.x0) / map.res).floor().max(0.0) as usize).min(map.nx - 1);
    let iy = |y: f32| (((y - map.y0) / map.res).floor().max(0.0) as usize).min(map.ny - 1);
    let (i0, i1, j0, j1) = (ix(x_lo), ix(x_hi), iy(y_lo), iy(y_hi));
    let mut points = Vec::new();
    let vert = |a: usize, b: usize| json!({"x": map.x0 + a as f32 * map.res, "y": map.y0 + b as f32 * map.res, "z": map.at(a, b)});
    for a in i0..i1 {
        for b in j0..j1 {
            for (p, q) in [(a, b), (a + 1, b), (a, b + 1), (a + 1, b), (a + 1, b + 1), (a, b + 1)] {
                points.push(vert(p, q));
            }
        }
    }
    let mut cubes = Vec::new();
    if points.is_empty() {
        // no height field under the patch (flat ground): a thin slab at z = 0
        cubes.push(
            json!({"pose": pose_json(&Pose::from_translation(Vector::new((x_lo + x_hi) / 2.0, o[1], -0.005))),
            "size": {"x": x_hi - x_lo, "y": 2.0 * PATCH_HALF_Y, "z": 0.01}, "color": color(0.45, 0.5, 0.45, 1.0)}),
        );
    }
    for b in map.blocks() {
        if b.x[1] < x_lo || b.x[0] > x_hi || b.y[1] < y_lo || b.y[0] > y_hi {
            continue;
        }
        let centre = Vector::new((b.x[0] + b.x[1]) / 2.0, (b.y[0] + b.y[1]) / 2.0, b.top / 2.0);
        cubes.push(json!({"pose": pose_json(&Pose::from_translation(centre)),
            "size": {"x": b.x[1] - b.x[0], "y": b.y[1] - b.y[0], "z": b.top}, "color": color(0.55, 0.5, 0.42, 1.0)}));
    }
    let tri = if points.is_empty() {
        Vec::new()
    } else {
        vec![
            json!({"pose": pose_json(&Pose::IDENTITY), "points": points, "color": color(0.45, 0.5, 0.45, 1.0), "colors": [], "indices": []}),
        ]
    };
    entities.push(entity(WORLD_FRAME, "terrain", cubes, Vec::new(), Vec::new(), tri));
    json!({"deletions": [], "entities": entities})
}

/// One trial's replay file, written as `<path>.tmp` and renamed when finished.
pub struct EpisodeRecorder {
    w: mcap::Writer<BufWriter<std::fs::File>>,
    path: PathBuf,
    tmp: PathBuf,
    robot: usize,
    channels: [u16; 3],
    seq: u32,
    episode: usize,
    poses: Vec<Pose>,
}

impl std::fmt::Debug for EpisodeRecorder {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("EpisodeRecorder")
            .field("path", &self.path)
            .field("robot", &self.robot)
            .finish_non_exhaustive()
    }
}

impl EpisodeRecorder {
    /// Starts `path` for environment `robot` of `env` (after its reset): the channels and
    /// the scene at t = 0, then the first transforms and state.
    pub fn create(path: &Path, env: &Go2wVecEnv, robot: usize) -> Result<Self, RecordError> {
        let e = |r: String| RecordError {
            path: path.to_path_buf(),
            reason: r,
        };
        let tmp = path.with_extension("mcap.tmp");
        let file = std::fs::File::create(&tmp).map_err(|x| e(x.to_string()))?;
        let mut w = mcap::WriteOptions::new()
            .compression(None)
            .create(BufWriter::new(file))
            .map_err(|x| e(x.to_string()))?;
        let none = BTreeMap::new();
        let mut channel = |schema: &str, text: &str, topic: &str| -> Result<u16, RecordError> {
            let sid = w
                .add_schema(schema, "jsonschema", text.as_bytes())
                .map_err(|x| e(x.to_string()))?;
            w.add_channel(sid, topic, "json", &none).map_err(|x| e(x.to_string()))
        };
        let channels = [
            channel("foxglove.FrameTransform", &frame_transform_schema(), "/tf")?,
            channel("foxglove.SceneUpdate", &scene_update_schema(), "/scene")?,
            channel("locowm.Go2wState", STATE_SCHEMA, "/locowm/state")?,
        ];
        let mut r = Self {
            w,
            path: path.to_path_buf(),
            tmp,
            robot,
            channels,
            seq: 0,
            episode: 0,
            poses: Vec::new(),
        };
        r.write(1, 0.0, &scene(env, robot))?;
        r.transforms(env, 0.0)?;
        r.write(2, 0.0, &state_message(env, robot, 0.0, 0, None, 0.0))?;
        Ok(r)
    }

    fn write(&mut self, channel: usize, t: f64, msg: &Value) -> Result<(), RecordError> {
        let ns = (t * 1e9).round() as u64;
        self.w
            .write_to_known_channel(
                &mcap::records::MessageHeader {
                    channel_id: self.channels[channel],
                    sequence: self.seq,
                    log_time: ns,
                    publish_time: ns,
                },
                msg.to_string().as_bytes(),
            )
            .map_err(|x| RecordError {
                path: self.path.clone(),
                reason: x.to_string(),
            })?;
        self.seq += 1;
        Ok(())
    }

    fn transforms(&mut self, env: &Go2wVecEnv, t: f64) -> Result<(), RecordError> {
        let w = env.world(self.robot);
        let mut poses = std::mem::take(&mut self.poses);
        w.link_poses(&mut poses);
        for (k, link) in w.links().iter().enumerate() {
            let (parent, rel) = match link.parent {
                Some(p) => (w.links()[p].name.as_str(), poses[p].inverse() * poses[k]),
                None => (WORLD_FRAME, poses[k]),
            };
            let msg = transform(t, parent, &link.name, &rel);
            self.write(0, t, &msg)?;
        }
        self.poses = poses;
        if let Some(p) = env.payload_status(self.robot) {
            self.write(0, t, &transform(t, WORLD_FRAME, PAYLOAD_FRAME, &p.pose))?;
        }
        Ok(())
    }

    /// Records the state after a control step at time `t` (s from the start), with the step's
    /// reward and how the episode ended, if it did (the next step starts a new episode).
    pub fn step(&mut self, env: &Go2wVecEnv, t: f32, reward: f32, end: Option<&str>) -> Result<(), RecordError> {
        self.transforms(env, f64::from(t))?;
        let msg = state_message(env, self.robot, t, self.episode, end, reward);
        self.write(2, f64::from(t), &msg)?;
        self.episode += usize::from(end.is_some());
        Ok(())
    }

    /// Closes the file and renames it into place.
    pub fn finish(self) -> Result<PathBuf, RecordError> {
        let Self { mut w, path, tmp, .. } = self;
        let e = |r: String| RecordError {
            path: path.clone(),
            reason: r,
        };
        w.finish().map_err(|x| e(x.to_string()))?;
        drop(w);
        std::fs::rename(&tmp, &path).map_err(|x| e(x.to_string()))?;
        Ok(path)
    }
}

fn transform(t: f64, parent: &str, child: &str, p: &Pose) -> Value {
    json!({"timestamp": time(t), "parent_frame_id": parent, "child_frame_id": child,
           "translation": vec3(p.translation), "rotation": quat(p.rotation)})
}

/// What `eval --record` asks of every protocol: the directory, how many trials of each
/// condition to record, and the method's label (set per method by the suite).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct RecordOptions {
    /// Where the files go.
    pub dir: PathBuf,
    /// Trials recorded per condition (the first ones).
    pub trials: usize,
    /// The method, for file names.
    pub label: String,
}

/// A protocol's recordings: the first `trials` robots of each condition tag.
#[derive(Debug, Default)]
pub struct Recording {
    list: Vec<EpisodeRecorder>,
    pending: Vec<(f32, Option<&'static str>)>,
}

impl Recording {
    /// Starts recording the robots of `env` (just reset) that `opts` asks for; `tag(i)` names
    /// robot i's condition (e.g. `slope-2`). Nothing when `opts` is `None`.
    pub fn start(
        opts: Option<&RecordOptions>,
        suite: &str,
        env: &Go2wVecEnv,
        tag: impl Fn(usize) -> String,
    ) -> Result<Self, RecordError> {
        let Some(o) = opts else { return Ok(Self::default()) };
        std::fs::create_dir_all(&o.dir).map_err(|x| RecordError {
            path: o.dir.clone(),
            reason: x.to_string(),
        })?;
        let mut seen: BTreeMap<String, usize> = BTreeMap::new();
        let mut list = Vec::new();
        for i in 0..env.num_envs() {
            let t = tag(i);
            let k = seen.entry(t.clone()).or_insert(0);
            if *k < o.trials {
                let name = format!("{suite}-{}-{t}-trial{k}.mcap", crate::suite::file_label(&o.label));
                list.push(EpisodeRecorder::create(&o.dir.join(name), env, i)?);
            }
            *k += 1;
        }
        Ok(Self {
            list,
            pending: Vec::new(),
        })
    }

    /// Copies what the recorded robots' files need from a step's output (call it while `out`
    /// is alive, then [`Recording::step`] once the environment can be read again).
    pub fn capture(&mut self, out: &StepOutput<'_>) {
        self.pending.clear();
        for r in &self.list {
            let i = r.robot;
            let end = if out.terminated[i] {
                Some("terminated")
            } else if out.truncated[i] {
                Some("time_out")
            } else {
                None
            };
            self.pending.push((out.reward[i], end));
        }
    }

    /// Records every recorded robot after the step last [`Recording::capture`]d, which ended
    /// at `t` s.
    pub fn step(&mut self, env: &Go2wVecEnv, t: f32) -> Result<(), RecordError> {
        for (r, &(reward, end)) in self.list.iter_mut().zip(&self.pending) {
            r.step(env, t, reward, end)?;
        }
        Ok(())
    }

    /// Whether anything is recorded.
    pub fn is_empty(&self) -> bool {
        self.list.is_empty()
    }

    /// Finishes every file; returns their paths.
    pub fn finish(self) -> Result<Vec<PathBuf>, RecordError> {
        self.list.into_iter().map(EpisodeRecorder::finish).collect()
    }
}
