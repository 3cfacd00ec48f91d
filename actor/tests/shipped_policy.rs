//! The trained default policy shipped in `assets/policies/` still jumps in this environment:
//! a change to the physics, the actuator, the observation or the action mapping that breaks
//! it fails here (retrain and re-ship it with the README's main command if the change is
//! meant). The bounds sit below what it measured when shipped (docs/RESULTS.md).

use std::path::Path;

use tgpo_actor::eval::{evaluate, table_markdown};
use tgpo_proto::config::{resolve_asset, Config};
use tgpo_proto::policy::PolicySet;

#[test]
fn the_shipped_default_policy_jumps_and_lands() {
    let cfg = Config::load(&resolve_asset(Path::new("assets/configs/default.toml"))).unwrap();
    let blob = std::fs::read(resolve_asset(Path::new("assets/policies/default.safetensors"))).unwrap();
    let policies = PolicySet::from_blob(&blob).unwrap();
    let (r, _) = evaluate(&policies, &cfg, 50, 1_000_000).unwrap();
    let table = table_markdown(&r);
    eprintln!("{table}");
    // The config's bar (0.30 m forward, 0.35 m high, 90 % success); shipped: 0.443 m, 0.409 m, 96 %.
    let bar = cfg.training.bar;
    assert!(
        bar.passes(r.mean_displacement_m as f64, r.mean_height_m as f64, r.success_rate as f64),
        "{:.3} m forward, {:.3} m high, {:.0} % standing: under the bar {bar:?}\n{table}",
        r.mean_displacement_m,
        r.mean_height_m,
        100.0 * r.success_rate
    );
}
