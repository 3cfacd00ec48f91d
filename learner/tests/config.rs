//! The learner's part of the config file: shipped presets and clear errors.

use std::path::Path;

use tgpo_actor::config::{resolve_asset, EnvConfig};
use tgpo_learner::config::LearnerConfig;

#[test]
fn shipped_configs_are_the_presets_for_both_env_and_learner() {
    let default = resolve_asset(Path::new("assets/configs/default.toml"));
    let paper = resolve_asset(Path::new("assets/configs/paper.toml"));
    assert_eq!(LearnerConfig::load(&default).unwrap(), LearnerConfig::default());
    assert_eq!(LearnerConfig::load(&paper).unwrap(), LearnerConfig::paper());
    // The same files are valid environment configs.
    assert_eq!(EnvConfig::load(&default).unwrap(), EnvConfig::default());
    assert_eq!(EnvConfig::load(&paper).unwrap(), EnvConfig::paper());
}

#[test]
fn bad_learner_values_name_the_file_and_key() {
    let f = Path::new("run.toml");
    let msg = LearnerConfig::from_toml("[sac]\nbatchsize = 3\n", f).unwrap_err().to_string();
    assert!(msg.contains("run.toml") && msg.contains("batchsize"), "{msg}");
    let msg = LearnerConfig::from_toml("[sac]\ngamma = 1.5\n", f).unwrap_err().to_string();
    assert!(msg.contains("sac.gamma") && msg.contains("0..=1"), "{msg}");
    let msg = LearnerConfig::from_toml("[sac]\nhidden = []\n", f).unwrap_err().to_string();
    assert!(msg.contains("sac.hidden"), "{msg}");
    let msg = LearnerConfig::from_toml("[replay_buffer]\nx = 1\n", f).unwrap_err().to_string();
    assert!(msg.contains("replay_buffer"), "{msg}");
    let msg = LearnerConfig::from_toml("[icm]\nenabled = \"yes\"\n", f).unwrap_err().to_string();
    assert!(msg.contains("enabled"), "{msg}");
}
