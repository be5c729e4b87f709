//! safetensors files: a named set of f32 tensors plus string metadata, written atomically.
//!
//! An [`Mlp`] is stored the way `torch.nn.Sequential(Linear, ELU, Linear, …)` names its
//! state dict: `0.weight` `[out, in]`, `0.bias`, `2.weight`, … (ELU modules hold no
//! parameters, so linear layers sit at even indices). A file written by [`Mlp::save`]
//! therefore loads with `Sequential(...).load_state_dict(safetensors.torch.load_file(p))`.

use std::collections::BTreeMap;
use std::path::Path;

use safetensors::tensor::{Dtype, SafeTensors};

use crate::error::NnError;
use crate::mlp::{Mlp, MlpConfig};

/// Version of the metadata layout written by this crate.
pub const FORMAT_VERSION: &str = "1";

/// One f32 tensor, row-major.
#[derive(Clone, Debug, PartialEq)]
pub struct Tensor {
    /// Dimensions.
    pub shape: Vec<usize>,
    /// `shape.iter().product()` values.
    pub data: Vec<f32>,
}

/// A set of named tensors with string metadata: the in-memory form of a safetensors file.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct TensorFile {
    /// `__metadata__` of the file.
    pub metadata: BTreeMap<String, String>,
    /// Tensors by name.
    pub tensors: BTreeMap<String, Tensor>,
}

/// Writes `bytes` to `path` through a temporary file in the same folder and a rename, so a
/// crash leaves either the old file or the new one, never half of one.
///
/// Refuses to replace anything but a regular file (a device such as `/dev/full`, a folder, a
/// symlink's target is followed), removes the temporary file when the write fails, and names
/// the path in every error.
pub fn atomic_write(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    use std::io::Write;
    let named = |e: std::io::Error, what: &Path| std::io::Error::new(e.kind(), format!("{}: {e}", what.display()));
    if let Ok(meta) = std::fs::metadata(path)
        && !meta.is_file()
    {
        return Err(std::io::Error::new(
            std::io::ErrorKind::InvalidInput,
            format!(
                "{}: exists and is not a regular file; refusing to replace it",
                path.display()
            ),
        ));
    }
    let dir = path
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    std::fs::create_dir_all(dir).map_err(|e| named(e, dir))?;
    let name = path.file_name().map(|n| n.to_string_lossy()).unwrap_or_default();
    let tmp = dir.join(format!(".{name}.{}.tmp", std::process::id()));
    let written = (|| {
        let mut f = std::fs::File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()
    })();
    if let Err(e) = written {
        let _ = std::fs::remove_file(&tmp);
        return Err(named(e, path));
    }
    std::fs::rename(&tmp, path).map_err(|e| {
        let _ = std::fs::remove_file(&tmp);
        named(e, path)
    })
}

impl TensorFile {
    /// Adds a tensor.
    ///
    /// # Panics
    /// If `data.len()` does not match `shape`.
    pub fn insert(&mut self, name: impl Into<String>, shape: &[usize], data: &[f32]) {
        assert_eq!(shape.iter().product::<usize>(), data.len(), "tensor shape vs data");
        self.tensors.insert(
            name.into(),
            Tensor {
                shape: shape.to_vec(),
                data: data.to_vec(),
            },
        );
    }

    /// Serialises to safetensors bytes (little-endian f32). The bytes depend only on the
    /// contents: the header lists `__metadata__` first, then the tensors, each in name order
    /// (BTreeMap), with data in the same order, so a file's sha256 identifies its contents.
    pub fn to_bytes(&self) -> Vec<u8> {
        // written by hand, so the order does not hang on serde_json's map features
        let q = |s: &str| serde_json::to_string(s).expect("a string");
        let mut entries = Vec::with_capacity(self.tensors.len() + 1);
        if !self.metadata.is_empty() {
            let kv: Vec<String> = self
                .metadata
                .iter()
                .map(|(k, v)| format!("{}:{}", q(k), q(v)))
                .collect();
            entries.push(format!("\"__metadata__\":{{{}}}", kv.join(",")));
        }
        let mut offset = 0usize;
        for (name, t) in &self.tensors {
            let end = offset + 4 * t.data.len();
            let shape: Vec<String> = t.shape.iter().map(usize::to_string).collect();
            entries.push(format!(
                "{}:{{\"dtype\":\"F32\",\"shape\":[{}],\"data_offsets\":[{offset},{end}]}}",
                q(name),
                shape.join(",")
            ));
            offset = end;
        }
        // pad the header with spaces to a multiple of 8, as the format allows
        let mut json = format!("{{{}}}", entries.join(",")).into_bytes();
        json.resize(json.len().div_ceil(8) * 8, b' ');
        let mut out = Vec::with_capacity(8 + json.len() + offset);
        out.extend_from_slice(&(json.len() as u64).to_le_bytes());
        out.extend_from_slice(&json);
        for t in self.tensors.values() {
            out.extend(t.data.iter().flat_map(|v| v.to_le_bytes()));
        }
        out
    }

    /// Writes the file atomically.
    pub fn save(&self, path: &Path) -> Result<(), NnError> {
        atomic_write(path, &self.to_bytes()).map_err(|e| NnError::ckpt(path, "file", e.to_string()))
    }

    /// Parses safetensors bytes; `path` is only used in error messages. Every tensor must be
    /// F32; anything malformed (truncated, bad header, other dtype) is an error.
    pub fn from_bytes(path: &Path, bytes: &[u8]) -> Result<Self, NnError> {
        let st = SafeTensors::deserialize(bytes)
            .map_err(|e| NnError::ckpt(path, "file", format!("not a valid safetensors file: {e}")))?;
        let (_, meta) =
            SafeTensors::read_metadata(bytes).map_err(|e| NnError::ckpt(path, "__metadata__", e.to_string()))?;
        let metadata = meta.metadata().clone().unwrap_or_default().into_iter().collect();
        let mut tensors = BTreeMap::new();
        for (name, view) in st.tensors() {
            if view.dtype() != Dtype::F32 {
                return Err(NnError::ckpt(
                    path,
                    &name,
                    format!("dtype {:?}, expected F32", view.dtype()),
                ));
            }
            let data: Vec<f32> = view
                .data()
                .chunks_exact(4)
                .map(|c| f32::from_le_bytes(c.try_into().unwrap()))
                .collect();
            if let Some(i) = data.iter().position(|v| !v.is_finite()) {
                return Err(NnError::ckpt(
                    path,
                    &name,
                    format!("non-finite value {} at flat index {i}", data[i]),
                ));
            }
            tensors.insert(
                name,
                Tensor {
                    shape: view.shape().to_vec(),
                    data,
                },
            );
        }
        Ok(Self { metadata, tensors })
    }

    /// Reads and parses a file.
    pub fn load(path: &Path) -> Result<Self, NnError> {
        let bytes = std::fs::read(path).map_err(|e| NnError::ckpt(path, "file", e.to_string()))?;
        Self::from_bytes(path, &bytes)
    }

    /// Removes and returns tensor `name`, checking its shape.
    pub fn take(&mut self, path: &Path, name: &str, shape: &[usize]) -> Result<Vec<f32>, NnError> {
        let t = self
            .tensors
            .remove(name)
            .ok_or_else(|| NnError::ckpt(path, name, format!("missing tensor, expected shape {shape:?}")))?;
        if t.shape != shape {
            return Err(NnError::ckpt(
                path,
                name,
                format!("shape {:?}, expected {shape:?}", t.shape),
            ));
        }
        Ok(t.data)
    }

    /// A metadata value, or an error naming the key.
    pub fn meta(&self, path: &Path, key: &str) -> Result<&str, NnError> {
        self.metadata
            .get(key)
            .map(String::as_str)
            .ok_or_else(|| NnError::ckpt(path, key, "missing metadata key"))
    }

    /// Errors if any tensor was not consumed by [`TensorFile::take`].
    pub fn expect_empty(&self, path: &Path) -> Result<(), NnError> {
        match self.tensors.keys().next() {
            None => Ok(()),
            Some(extra) => Err(NnError::ckpt(path, extra, "unexpected tensor")),
        }
    }
}

fn parse_sizes(path: &Path, s: &str) -> Result<Vec<usize>, NnError> {
    let v: Vec<usize> = serde_json::from_str(s).map_err(|e| {
        NnError::ckpt(
            path,
            "architecture",
            format!("expected a JSON list of widths, got {s:?}: {e}"),
        )
    })?;
    MlpConfig::new(&v)
        .validate("architecture")
        .map_err(|e| NnError::ckpt(path, "architecture", e.to_string()))?;
    Ok(v)
}

impl Mlp {
    /// Adds this network's tensors under `prefix` (e.g. `"actor."`), Sequential-style.
    pub fn write_tensors(&self, prefix: &str, file: &mut TensorFile) {
        for l in 0..self.num_layers() {
            let (w, b) = self.layer(l);
            let (i, o) = (self.sizes()[l], self.sizes()[l + 1]);
            file.insert(format!("{prefix}{}.weight", 2 * l), &[o, i], w);
            file.insert(format!("{prefix}{}.bias", 2 * l), &[o], b);
        }
    }

    /// Takes a network with layer `sizes` from `file` under `prefix`.
    pub fn read_tensors(path: &Path, file: &mut TensorFile, prefix: &str, sizes: &[usize]) -> Result<Self, NnError> {
        let mut params = Vec::new();
        for (l, w) in sizes.windows(2).enumerate() {
            let (i, o) = (w[0], w[1]);
            params.extend(file.take(path, &format!("{prefix}{}.weight", 2 * l), &[o, i])?);
            params.extend(file.take(path, &format!("{prefix}{}.bias", 2 * l), &[o])?);
        }
        Mlp::from_params(sizes, params).map_err(|e| NnError::ckpt(path, "architecture", e.to_string()))
    }

    /// The metadata this crate writes for a bare network.
    pub fn metadata(&self) -> BTreeMap<String, String> {
        BTreeMap::from([
            ("format".into(), "locowm-mlp".into()),
            ("format_version".into(), FORMAT_VERSION.into()),
            ("architecture".into(), serde_json::to_string(self.sizes()).unwrap()),
            ("activation".into(), "elu".into()),
        ])
    }

    /// Saves the network alone as a `torch.nn.Sequential`-compatible safetensors file.
    pub fn save(&self, path: &Path) -> Result<(), NnError> {
        let mut f = TensorFile {
            metadata: self.metadata(),
            ..Default::default()
        };
        self.write_tensors("", &mut f);
        f.save(path)
    }

    /// Loads a file written by [`Mlp::save`], checking format, version, activation, every
    /// name, shape and dtype, and that no tensor is left over.
    pub fn load(path: &Path) -> Result<Self, NnError> {
        let mut f = TensorFile::load(path)?;
        let m = Mlp::take_from(path, &mut f)?;
        f.expect_empty(path)?;
        Ok(m)
    }

    /// The network of a file written the way [`Mlp::save`] writes one (format, version,
    /// activation, architecture, every name and shape checked), its tensors taken out of `f`;
    /// whatever else the file holds stays there for the caller.
    pub fn take_from(path: &Path, f: &mut TensorFile) -> Result<Self, NnError> {
        check_meta(path, f, "format", "locowm-mlp")?;
        check_meta(path, f, "format_version", FORMAT_VERSION)?;
        check_meta(path, f, "activation", "elu")?;
        let sizes = parse_sizes(path, f.meta(path, "architecture")?)?;
        Mlp::read_tensors(path, f, "", &sizes)
    }
}

/// Errors unless metadata `key` equals `want`.
pub fn check_meta(path: &Path, f: &TensorFile, key: &str, want: &str) -> Result<(), NnError> {
    let got = f.meta(path, key)?;
    if got != want {
        return Err(NnError::ckpt(path, key, format!("{got:?}, expected {want:?}")));
    }
    Ok(())
}
