//! Generalised advantage estimation with terminations and truncations kept apart.

/// rsl_rl's time-out bootstrap, applied at collection time: for every environment whose
/// episode was *truncated* (not terminated) this step, `reward += γ·V(s_t)`, where `V(s_t)`
/// is the value stored when the action was chosen.
pub fn bootstrap_truncations(reward: &mut [f32], truncated: &[bool], terminated: &[bool], value: &[f32], gamma: f32) {
    for i in 0..reward.len() {
        if truncated[i] && !terminated[i] {
            reward[i] += gamma * value[i];
        }
    }
}

/// GAE over a `steps × envs` rollout (row-major by step). `done = terminated || truncated`
/// cuts the recursion; truncations were already bootstrapped into `reward` by
/// [`bootstrap_truncations`]. Writes advantages and returns (`A + V`).
#[allow(clippy::too_many_arguments)]
pub fn compute_gae(
    reward: &[f32],
    done: &[bool],
    value: &[f32],
    last_value: &[f32],
    envs: usize,
    gamma: f32,
    lambda: f32,
    advantage: &mut [f32],
    returns: &mut [f32],
) {
    let steps = reward.len() / envs;
    let mut running = vec![0.0f32; envs];
    for t in (0..steps).rev() {
        for e in 0..envs {
            let i = t * envs + e;
            let next_value = if t + 1 == steps { last_value[e] } else { value[i + envs] };
            let not_done = if done[i] { 0.0 } else { 1.0 };
            let delta = reward[i] + not_done * gamma * next_value - value[i];
            running[e] = delta + not_done * gamma * lambda * running[e];
            advantage[i] = running[e];
            returns[i] = running[e] + value[i];
        }
    }
}

/// `(A − mean) / (std + 1e-8)` with torch's unbiased std, over the whole slice.
pub fn normalize(adv: &mut [f32]) {
    let n = adv.len() as f64;
    if n < 2.0 {
        return;
    }
    let mean = adv.iter().map(|&a| a as f64).sum::<f64>() / n;
    let var = adv.iter().map(|&a| (a as f64 - mean).powi(2)).sum::<f64>() / (n - 1.0);
    let std = var.sqrt();
    for a in adv.iter_mut() {
        *a = ((*a as f64 - mean) / (std + 1e-8)) as f32;
    }
}
