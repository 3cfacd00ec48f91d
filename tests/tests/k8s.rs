//! The Kubernetes manifests (deploy/k8s), checked as far as this machine allows without a
//! cluster: rendered by `kubectl kustomize`, every object validated strictly against the API
//! types, and their references to each other and to the programs checked
//! (deploy/k8s/check.py). A broken copy must fail the same check.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).parent().unwrap().to_path_buf()
}

fn check(dir: &Path) -> Output {
    Command::new("python3").arg(root().join("deploy/k8s/check.py")).arg(dir).output().unwrap()
}

#[test]
#[ignore = "slow tier: needs kubectl (kustomize) and Python's kubernetes-validate (tests/setup.sh)"]
fn the_kubernetes_manifests_render_validate_and_refer_to_what_exists() {
    for (what, cmd) in [
        ("kubectl", "command -v kubectl"),
        ("Python's kubernetes-validate", "python3 -c 'import kubernetes_validate, yaml'"),
    ] {
        let ok = Command::new("sh").args(["-c", cmd]).output().is_ok_and(|o| o.status.success());
        assert!(ok, "this test needs {what}: tests/setup.sh installs it");
    }
    let out = check(&root().join("deploy/k8s"));
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{text}{}", String::from_utf8_lossy(&out.stderr));
    for kind in
        ["StatefulSet/tgpo-learner", "StatefulSet/tgpo-replay", "Deployment/tgpo-actor", "NetworkPolicy/"]
    {
        assert!(text.contains(&format!("strict: {kind}")), "{kind} rendered and validated: {text}");
    }
    assert!(text.contains(": 0 problems"), "{text}");

    // The same manifests with the actors pointed at a name no Service has, and a probe on a
    // port the learner does not open: both caught.
    let dir = tempfile::tempdir().unwrap();
    let copy = dir.path().join("k8s");
    std::fs::create_dir(&copy).unwrap();
    for e in std::fs::read_dir(root().join("deploy/k8s")).unwrap() {
        let p = e.unwrap().path();
        if p.is_file() {
            let text = std::fs::read_to_string(&p).unwrap();
            let broken = text
                .replace(
                    "\"https://learner:50051\", --transport, grpc",
                    "\"https://lerner:50051\", --transport, grpc",
                )
                .replace(
                    "[learner, health, --addr, \"https://127.0.0.1:50051\"]",
                    "[learner, health, --addr, \"https://127.0.0.1:50061\"]",
                );
            std::fs::write(copy.join(p.file_name().unwrap()), broken).unwrap();
        }
    }
    let out = check(&copy);
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(!out.status.success(), "{text}");
    assert!(text.contains("https://lerner:50051: 'lerner' is no Service"), "{text}");
    assert!(text.contains("port 50061 is not opened by the pod"), "{text}");
}
