//! The workspace's layering, checked on the real manifests.

use std::collections::BTreeMap;
use std::path::Path;

use locowm_tests::layering::{RULES, check};

fn manifests() -> BTreeMap<String, toml::Table> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).parent().unwrap();
    let mut out = BTreeMap::new();
    let mut dirs: Vec<_> = std::fs::read_dir(root.join("crates"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    dirs.push(root.join("xtask"));
    dirs.push(root.join("tests"));
    for dir in dirs {
        let path = dir.join("Cargo.toml");
        let text = std::fs::read_to_string(&path).unwrap();
        let t: toml::Table = text.parse().unwrap();
        let name = t["package"]["name"].as_str().unwrap().to_string();
        out.insert(name, t);
    }
    out
}

#[test]
fn the_real_workspace_respects_the_layering() {
    let m = manifests();
    for (name, _, _) in RULES {
        assert!(m.contains_key(*name), "{name} is missing from crates/");
    }
    let errors = check(&m);
    assert!(errors.is_empty(), "layering violations:\n{}", errors.join("\n"));
}

fn add_dep(m: &mut BTreeMap<String, toml::Table>, krate: &str, section: &str, dep: &str) {
    let t = m.get_mut(krate).unwrap();
    let deps = t
        .entry(section)
        .or_insert_with(|| toml::Value::Table(Default::default()));
    deps.as_table_mut()
        .unwrap()
        .insert(dep.into(), toml::Value::String("*".into()));
}

#[test]
fn a_forbidden_edge_fails() {
    for (krate, section, dep) in [
        ("locowm-sim", "dependencies", "locowm-nn"),
        ("locowm-wm", "dependencies", "locowm-sim"),
        ("locowm-deploy", "dependencies", "locowm-sim"),
        ("locowm-deploy", "dev-dependencies", "locowm-ppo"),
        ("locowm-nn", "dependencies", "rapier3d"),
        ("locowm-sim", "dependencies", "faer"),
    ] {
        let mut m = manifests();
        add_dep(&mut m, krate, section, dep);
        let errors = check(&m);
        assert!(
            errors.iter().any(|e| e.contains(krate) && e.contains(dep)),
            "{krate} -> {dep} was not caught: {errors:?}"
        );
    }
}

#[test]
fn a_renamed_dependency_is_still_caught() {
    let mut m = manifests();
    let t = m.get_mut("locowm-nn").unwrap();
    let deps = t.get_mut("dependencies").unwrap().as_table_mut().unwrap();
    let mut spec = toml::Table::new();
    spec.insert("package".into(), toml::Value::String("locowm-sim".into()));
    deps.insert("physics".into(), toml::Value::Table(spec));
    assert!(!check(&m).is_empty());
}

#[test]
fn a_crate_without_a_rule_fails() {
    let mut m = manifests();
    let mut t = toml::Table::new();
    t.insert("package".into(), toml::Value::Table(Default::default()));
    m.insert("locowm-new".into(), t);
    assert!(check(&m).iter().any(|e| e.contains("locowm-new")));
}

/// Another crate can use the world model with locowm-wm as its only locowm dependency.
#[test]
fn the_world_model_consumer_depends_on_locowm_wm_alone() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).parent().unwrap();
    let text = std::fs::read_to_string(root.join("examples/wm-consumer/Cargo.toml")).unwrap();
    let t: toml::Table = text.parse().unwrap();
    let deps = locowm_tests::layering::dependencies(&t);
    assert_eq!(
        deps,
        vec!["locowm-wm".to_string()],
        "wm-consumer must depend on locowm-wm only"
    );
}

/// The widths are spelled once (locowm-spec); locowm-wm keeps its own substate width so it
/// can be used alone, and the simulator re-exports the spec's.
#[test]
fn shared_widths_agree() {
    assert_eq!(locowm_wm::SUBSTATE_DIM, locowm_spec::SUBSTATE);
    assert_eq!(locowm_sim::WM_TARGET, locowm_spec::SUBSTATE);
    assert_eq!(locowm_sim::POLICY_OBS, locowm_spec::POLICY_OBS);
    assert_eq!(locowm_sim::JOINTS, locowm_spec::JOINTS);
}
