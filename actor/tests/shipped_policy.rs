//! The trained policies shipped in `assets/policies/` still jump in this environment:
//! a change to the physics, the actuator, the observation or the action mapping that breaks
//! it fails here (retrain and re-ship it with the README's main command if the change is
//! meant). The bounds sit below what it measured when shipped (docs/RESULTS.md).

mod common;

use std::path::Path;

use common::shipped;

use tgpo_actor::tools::eval::{evaluate, table_markdown};
use tgpo_proto::config::{resolve_asset, Config};
use tgpo_proto::policy::PolicySet;

#[test]
fn the_shipped_default_policy_jumps_and_lands() {
    let (cfg, policies) = shipped();
    let (r, _) = evaluate(&policies, &cfg, 50, 1_000_000).unwrap();
    let table = table_markdown(&r);
    eprintln!("{table}");
    // The config's bar (0.30 m forward, 0.35 m high, 90 % success); shipped: 0.558 m, 0.427 m, 100 %.
    let bar = cfg.training.bar;
    assert!(
        bar.passes(r.mean_displacement_m as f64, r.mean_height_m as f64, r.success_rate as f64),
        "{:.3} m forward, {:.3} m high, {:.0} % standing: under the bar {bar:?}\n{table}",
        r.mean_displacement_m,
        r.mean_height_m,
        100.0 * r.success_rate
    );
}

/// Trained in drawn worlds (docs/METHOD.md §9), the shipped default policy still lands and
/// stands at the ends of the ranges where a policy trained on the nominal model fell: soft
/// ground (the feet sink 5 cm), low friction, two control steps of latency, the strongest
/// motors and the heaviest payload. 10 test jumps each; shipped: 98–100 % at every level of
/// `actor eval --perturb all --jumps 50` (docs/RESULTS.md).
#[test]
fn the_shipped_default_policy_stands_at_the_ends_of_the_ranges() {
    use tgpo_actor::tools::eval::{evaluate_perturbed, World};
    let (cfg, policies) = shipped();
    let p = &cfg.perturb;
    let ends = [
        ("contact_hz", p.contact_hz[0]),
        ("friction", p.friction[0]),
        ("latency_steps", p.latency_steps[1]),
        ("motor_strength", p.motor_strength[1]),
        ("payload_kg", p.payload_kg[1]),
    ];
    for (name, value) in ends {
        let (r, _) = evaluate_perturbed(&policies, &cfg, 10, 1_000_000, World::One(name, value)).unwrap();
        eprintln!(
            "{name} {value}: {:.3} m, {:.3} m, {:.0} % ({:?})",
            r.mean_displacement_m,
            r.mean_height_m,
            100.0 * r.success_rate,
            r.failures
        );
        assert!(
            r.success_rate >= 0.9,
            "{name} = {value}: {:.0} % standing, {:?}",
            100.0 * r.success_rate,
            r.failures
        );
    }
}

/// Issue 18's bar for one policy over a range of targets: over the 5 × 5 grid of
/// `targets.toml`'s range, 10 test jumps per target, mean |x_i − x_d| and |z_i − z_d| at most
/// 0.05 m and at least 90 % landed and standing.
#[test]
fn the_shipped_targets_policy_hits_the_grid_of_targets() {
    let cfg = Config::load(&resolve_asset(Path::new("assets/configs/targets.toml"))).unwrap();
    let blob = std::fs::read(resolve_asset(Path::new("assets/policies/targets.safetensors"))).unwrap();
    let policies = PolicySet::from_blob(&blob).unwrap();
    assert!(policies.target_conditioned(), "the targets policy reads the target");
    let r = tgpo_actor::tools::grid::run(&policies, &cfg, 5, 10, 1_000_000, &|_, _| {}).unwrap();
    let table = tgpo_actor::tools::grid::table_markdown(&r);
    eprintln!("{table}");
    assert!(
        r.mean_abs_error_x_m <= 0.05 && r.mean_abs_error_z_m <= 0.05 && r.success_rate >= 0.9,
        "errors {:.3} m, {:.3} m, {:.0} % standing: under the bar\n{table}",
        r.mean_abs_error_x_m,
        r.mean_abs_error_z_m,
        100.0 * r.success_rate
    );
    // The same policy at the paper's target passes the fixed-target bar too.
    let mut at = cfg.clone();
    at.task.fix_target([0.4, 0.4]);
    let (e, _) = evaluate(&policies, &at, 50, 1_000_000).unwrap();
    assert!(
        at.training.bar.passes(e.mean_displacement_m as f64, e.mean_height_m as f64, e.success_rate as f64),
        "at (0.40, 0.40): {:.3} m, {:.3} m, {:.0} %\n{}",
        e.mean_displacement_m,
        e.mean_height_m,
        100.0 * e.success_rate,
        table_markdown(&e)
    );
}
