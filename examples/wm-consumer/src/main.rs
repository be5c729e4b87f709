//! Loads a LocoWM world model and reads one forecast, using locowm-wm alone.
//!
//! `cargo run -p wm-consumer -- <world_model.safetensors>`: predicts from a zero
//! observation and zero base action and prints pitch, roll and their rates for each step.

use std::path::Path;

use locowm_wm::{SUBSTATE_DIM, SubstatePredictor, SubstateReading, WorldModel};

fn main() {
    let Some(path) = std::env::args().nth(1) else {
        eprintln!("usage: wm-consumer <world_model.safetensors>");
        std::process::exit(2);
    };
    match forecast(Path::new(&path)) {
        Ok(lines) => lines.iter().for_each(|l| println!("{l}")),
        Err(e) => {
            eprintln!("error: {e}");
            std::process::exit(1);
        }
    }
}

/// One line per forecast step.
fn forecast(path: &Path) -> Result<Vec<String>, Box<dyn std::error::Error>> {
    let mut wm = WorldModel::load(path)?;
    let obs = vec![0.0f32; wm.obs_dim()];
    let action = vec![0.0f32; wm.action_dim()];
    let mut out = vec![0.0f32; wm.horizon() * SUBSTATE_DIM];
    wm.predict(&obs, &action, 1, &mut out);
    Ok(out
        .chunks(SUBSTATE_DIM)
        .enumerate()
        .map(|(k, z)| {
            let r = SubstateReading::from_substate(z);
            format!(
                "t+{}: pitch {:+.4} rad, roll {:+.4} rad, pitch rate {:+.4}, roll rate {:+.4}, a_w {:?}",
                k + 1,
                r.pitch,
                r.roll,
                r.pitch_rate,
                r.roll_rate,
                r.accel_world
            )
        })
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn saves_loads_and_forecasts_with_locowm_wm_only() {
        let wm = WorldModel::init(262, 16, &[64, 32], 5, 7);
        let p = std::env::temp_dir().join(format!("wm-consumer-{}.safetensors", std::process::id()));
        wm.save(&p).unwrap();
        let lines = forecast(&p).unwrap();
        assert_eq!(lines.len(), 5);
        assert!(lines[4].starts_with("t+5"));
        assert!(forecast(Path::new("/nonexistent.safetensors")).is_err());
    }
}
