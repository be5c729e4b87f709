//! locowm-deploy: running a frozen controller at 50 Hz.
//!
//! It owns what inference on the robot needs and nothing else: loading frozen weights and
//! one allocation-free, single-threaded forward per control tick ([`FrozenPolicy`]). It
//! depends on locowm-nn alone today (the layering allows locowm-wm, locowm-adapter and
//! locowm-spec for the composed controller) — never on the simulator, PPO or evaluation.
//! The deploy message format and the composite (base + world model + adapter) runtime are
//! not here yet.
#![warn(missing_docs)]

use std::path::Path;

use locowm_nn::{Mlp, MlpWorkspace, NnError};

/// A frozen actor network evaluated one observation at a time.
#[derive(Clone, Debug)]
pub struct FrozenPolicy {
    net: Mlp,
    ws: MlpWorkspace,
}

impl FrozenPolicy {
    /// Loads a bare-network safetensors file (see `locowm_nn::Mlp::save`).
    pub fn load(path: &Path) -> Result<Self, NnError> {
        Ok(Self::new(Mlp::load(path)?))
    }

    /// Wraps a network.
    pub fn new(net: Mlp) -> Self {
        Self {
            ws: net.workspace(1),
            net,
        }
    }

    /// One control tick: the action for `obs`. Allocation-free.
    ///
    /// # Panics
    /// If `obs` has the wrong width.
    pub fn act(&mut self, obs: &[f32]) -> &[f32] {
        self.net.forward_one(obs, &mut self.ws)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use locowm_nn::{MlpConfig, Rng, SeedableRng};

    #[test]
    fn a_saved_policy_acts_the_same_after_loading() {
        let net = Mlp::new(&MlpConfig::new(&[5, 7, 2]), &mut Rng::seed_from_u64(3));
        let p = std::env::temp_dir().join(format!("locowm-deploy-{}.safetensors", std::process::id()));
        net.save(&p).unwrap();
        let mut a = FrozenPolicy::new(net);
        let mut b = FrozenPolicy::load(&p).unwrap();
        let obs = [0.1, -0.2, 0.3, 0.0, 1.0];
        assert_eq!(a.act(&obs), b.act(&obs));
        assert!(FrozenPolicy::load(Path::new("/nonexistent.safetensors")).is_err());
    }
}
