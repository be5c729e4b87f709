//! locowm-wm: the action-conditioned world model of LocoWM.
//!
//! It owns the [`SubstatePredictor`] interface — (observation o_t, base action a_b) → the
//! forecast ẑ_{t+1..t+H}, H × 9 values (body angular velocity × 0.25, world-frame base
//! acceleration × 0.25, projected gravity) — the MLP [`WorldModel`] that implements it, and
//! the masked-target rule for training it from rollouts ([`forecast_masks`]).
//!
//! It also trains it ([`WorldModelTrainer`]: masked MSE from rollouts, its own Adam, so no
//! gradient reaches the policy), measures it ([`r_squared`]), and converts a 9-vector into
//! pitch, roll, their rates and world acceleration with the paper's appendix-A formulas
//! ([`SubstateReading::from_substate`]).
//!
//! It depends on locowm-nn only: never on the simulator, so another crate can load the
//! weights and predict with this crate as its only locowm dependency.
#![warn(missing_docs)]

mod substate;
mod train;

pub use substate::SubstateReading;
pub use train::{RolloutTargets, WorldModelTrainer, r_squared, r_squared_pooled, recon_targets, rollout_targets};

use std::path::Path;

use locowm_nn::{Mlp, MlpWorkspace, NnError};

/// Values per forecast step: angular velocity (3), acceleration (3), projected gravity (3).
pub const SUBSTATE_DIM: usize = 9;

/// Predicts the next `H` substates from an observation and the base action.
pub trait SubstatePredictor {
    /// Forecast horizon H.
    fn horizon(&self) -> usize;
    /// Observation width.
    fn obs_dim(&self) -> usize;
    /// Action width.
    fn action_dim(&self) -> usize;
    /// Writes `batch × H × 9` forecasts (row-major, step-major within a row) for the rows
    /// of `obs` (`batch × obs_dim`) and `base_action` (`batch × action_dim`).
    fn predict(&mut self, obs: &[f32], base_action: &[f32], batch: usize, out: &mut [f32]);
}

/// The MLP world model `(obs ‖ action) → H·9`. Saved as a bare `Mlp` file (loadable
/// into `torch.nn.Sequential`); the observation width is recorded in the file's metadata.
#[derive(Clone, Debug)]
pub struct WorldModel {
    /// The network; input `obs_dim + action_dim`, output `H·9`.
    pub net: Mlp,
    obs_dim: usize,
    horizon: usize,
    input: Vec<f32>,
    ws: MlpWorkspace,
}

impl WorldModel {
    /// Wraps a network whose input is `obs_dim + action_dim` wide and whose output is a
    /// multiple of 9.
    pub fn new(net: Mlp, obs_dim: usize) -> Result<Self, NnError> {
        let out = net.output_dim();
        if !out.is_multiple_of(SUBSTATE_DIM) || net.input_dim() <= obs_dim {
            return Err(NnError::Config {
                what: "world model".into(),
                reason: format!(
                    "network {:?} cannot map obs_dim {obs_dim} + actions to H × {SUBSTATE_DIM}",
                    net.sizes()
                ),
            });
        }
        Ok(Self {
            ws: net.workspace(1),
            horizon: out / SUBSTATE_DIM,
            obs_dim,
            input: Vec::new(),
            net,
        })
    }

    /// A freshly initialised model `(obs_dim + action_dim) → hidden… → horizon·9` with
    /// PyTorch's default initialisation from `seed` (LocoWM: hidden [512, 256, 128], H = 5).
    pub fn init(obs_dim: usize, action_dim: usize, hidden: &[usize], horizon: usize, seed: u64) -> Self {
        use locowm_nn::SeedableRng;
        let mut sizes = vec![obs_dim + action_dim];
        sizes.extend(hidden);
        sizes.push(horizon * SUBSTATE_DIM);
        let net = Mlp::new(
            &locowm_nn::MlpConfig::new(&sizes),
            &mut locowm_nn::Rng::seed_from_u64(seed),
        );
        Self::new(net, obs_dim).expect("sizes are consistent by construction")
    }

    /// Loads a world model saved by [`WorldModel::save`].
    pub fn load(path: &Path) -> Result<Self, NnError> {
        let f = locowm_nn::TensorFile::load(path)?;
        let od = f.meta(path, "obs_dim")?;
        let obs_dim = od.parse().map_err(|_| NnError::Checkpoint {
            path: path.to_path_buf(),
            field: "obs_dim".into(),
            reason: format!("not an integer: {od:?}"),
        })?;
        Self::new(Mlp::load(path)?, obs_dim).map_err(|e| NnError::Checkpoint {
            path: path.to_path_buf(),
            field: "architecture".into(),
            reason: e.to_string(),
        })
    }

    /// Saves the network with its observation width and horizon in the metadata.
    pub fn save(&self, path: &Path) -> Result<(), NnError> {
        let mut f = locowm_nn::TensorFile {
            metadata: self.net.metadata(),
            ..Default::default()
        };
        f.metadata.insert("obs_dim".into(), self.obs_dim.to_string());
        f.metadata.insert("horizon".into(), self.horizon.to_string());
        f.metadata.insert(
            "substate".into(),
            "ang_vel_b*0.25,lin_acc_w*0.25,projected_gravity_b".into(),
        );
        self.net.write_tensors("", &mut f);
        f.save(path)
    }
}

impl SubstatePredictor for WorldModel {
    fn horizon(&self) -> usize {
        self.horizon
    }
    fn obs_dim(&self) -> usize {
        self.obs_dim
    }
    fn action_dim(&self) -> usize {
        self.net.input_dim() - self.obs_dim
    }
    fn predict(&mut self, obs: &[f32], base_action: &[f32], batch: usize, out: &mut [f32]) {
        let (od, ad) = (self.obs_dim, self.action_dim());
        assert_eq!(obs.len(), batch * od, "predict: obs shape");
        assert_eq!(base_action.len(), batch * ad, "predict: action shape");
        self.input.resize(batch * (od + ad), 0.0);
        for r in 0..batch {
            let row = &mut self.input[r * (od + ad)..(r + 1) * (od + ad)];
            row[..od].copy_from_slice(&obs[r * od..(r + 1) * od]);
            row[od..].copy_from_slice(&base_action[r * ad..(r + 1) * ad]);
        }
        if self.ws.capacity() < batch {
            self.ws = self.net.workspace(batch);
        }
        let par = locowm_nn::Parallelism::from_pool();
        out.copy_from_slice(self.net.forward(&self.input, batch, &mut self.ws, par));
    }
}

/// Validity masks for H-step targets over a `steps`-long rollout of one environment:
/// `mask[t·H + k]` is true iff none of `done[t..=t+k]` is set and `t + k < steps`, so a
/// target never crosses an episode end nor the rollout boundary (see [`rollout_targets`]).
pub fn forecast_masks(done: &[bool], horizon: usize) -> Vec<bool> {
    rollout_targets(&vec![0.0; done.len() * SUBSTATE_DIM], done, 1, horizon).mask
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The reference's unit case: dones [0,1,0,0], H = 3.
    #[test]
    fn masks_match_the_reference_case() {
        let m = forecast_masks(&[false, true, false, false], 3);
        let rows: Vec<&[bool]> = m.chunks(3).collect();
        assert_eq!(rows[0], [true, false, false]);
        assert_eq!(rows[1], [false, false, false]);
        assert_eq!(rows[2], [true, true, false]);
        assert_eq!(rows[3], [true, false, false]);
    }

    #[test]
    fn rejects_a_network_of_the_wrong_shape() {
        use locowm_nn::{MlpConfig, Rng, SeedableRng};
        let net = Mlp::new(&MlpConfig::new(&[10, 8, 10]), &mut Rng::seed_from_u64(0));
        assert!(WorldModel::new(net, 6).is_err());
        let net = Mlp::new(&MlpConfig::new(&[10, 8, 18]), &mut Rng::seed_from_u64(0));
        let wm = WorldModel::new(net, 6).unwrap();
        assert_eq!((wm.horizon(), wm.action_dim()), (2, 4));
    }
}
