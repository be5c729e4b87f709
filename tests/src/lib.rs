//! Workspace-level checks. [`layering`] parses every crate manifest and reports dependency
//! edges that break the layering written in `docs/ARCHITECTURE.md`.

/// The allowed dependency graph and its checker.
pub mod layering {
    use std::collections::BTreeMap;

    /// For each locowm crate: the locowm crates it may depend on, and external crates it
    /// must never depend on (the learning stack for sim, the robot stack for nn, …).
    pub const RULES: &[(&str, &[&str], &[&str])] = &[
        (
            "locowm-spec",
            &[],
            &[
                "rapier3d",
                "rapier3d-urdf",
                "urdf-rs",
                "faer",
                "safetensors",
                "pulp",
                "mcap",
                "clarabel",
            ],
        ),
        ("locowm-sim", &["locowm-spec"], &["faer", "safetensors", "pulp"]),
        (
            "locowm-nn",
            &[],
            &["rapier3d", "rapier3d-urdf", "urdf-rs", "mcap", "clarabel"],
        ),
        (
            "locowm-ppo",
            &["locowm-nn"],
            &["rapier3d", "rapier3d-urdf", "urdf-rs", "faer"],
        ),
        (
            "locowm-wm",
            &["locowm-nn"],
            &["rapier3d", "rapier3d-urdf", "urdf-rs", "faer"],
        ),
        (
            "locowm-adapter",
            &["locowm-nn", "locowm-wm", "locowm-spec"],
            &["rapier3d", "rapier3d-urdf", "urdf-rs", "faer"],
        ),
        (
            "locowm-eval",
            &[
                "locowm-sim",
                "locowm-adapter",
                "locowm-wm",
                "locowm-nn",
                "locowm-spec",
                "locowm-deploy",
            ],
            &["faer"],
        ),
        (
            "locowm-bench",
            &[
                "locowm-nn",
                "locowm-ppo",
                "locowm-sim",
                "locowm-wm",
                "locowm-adapter",
                "locowm-eval",
                "locowm-deploy",
                "locowm-train",
            ],
            &[],
        ),
        (
            "locowm-train",
            &[
                "locowm-sim",
                "locowm-nn",
                "locowm-ppo",
                "locowm-wm",
                "locowm-adapter",
                "locowm-eval",
                "locowm-spec",
            ],
            &["faer"],
        ),
        (
            "locowm-deploy",
            &["locowm-nn", "locowm-wm", "locowm-adapter", "locowm-spec"],
            &["rapier3d", "rapier3d-urdf", "urdf-rs", "faer"],
        ),
    ];

    /// Crates exempt from the rules: automation and workspace tests may use anything.
    pub const FREE: &[&str] = &["xtask", "locowm-tests"];

    /// Dependencies (normal, dev and build) of one manifest, by name.
    pub fn dependencies(manifest: &toml::Table) -> Vec<String> {
        let mut out = Vec::new();
        for section in ["dependencies", "dev-dependencies", "build-dependencies"] {
            if let Some(t) = manifest.get(section).and_then(|v| v.as_table()) {
                for (name, spec) in t {
                    // `foo = { package = "bar" }` depends on bar
                    let real = spec.get("package").and_then(|p| p.as_str()).unwrap_or(name);
                    out.push(real.to_string());
                }
            }
        }
        out
    }

    /// Checks every manifest (`package name → parsed Cargo.toml`) and returns one line per
    /// violation; empty means the layering holds. A locowm crate with no rule is itself a
    /// violation, so a new crate must be placed in the graph deliberately.
    pub fn check(manifests: &BTreeMap<String, toml::Table>) -> Vec<String> {
        let mut errors = Vec::new();
        for (name, manifest) in manifests {
            if FREE.contains(&name.as_str()) {
                continue;
            }
            let Some((_, allowed, banned)) = RULES.iter().find(|(n, _, _)| n == name) else {
                errors.push(format!(
                    "{name}: no layering rule; add it to RULES and docs/ARCHITECTURE.md"
                ));
                continue;
            };
            for dep in dependencies(manifest) {
                if dep.starts_with("locowm-") && !allowed.contains(&dep.as_str()) {
                    errors.push(format!("{name} -> {dep}: forbidden edge (allowed: {allowed:?})"));
                }
                if banned.contains(&dep.as_str()) {
                    errors.push(format!("{name} -> {dep}: this crate must not depend on {dep}"));
                }
            }
        }
        errors
    }
}
