//! The Kubernetes manifests' recoil configuration (docker/k8s/configmap.yaml) is a valid
//! configuration of this build: every key known (the config denies unknown ones), the values
//! the manifests rely on. (`.ci/run` validates the manifests themselves against the
//! Kubernetes API schemas with kubernetes-validate.)

use recoil::server::config::Config;

/// The block scalar under `recoil.toml: |`, dedented.
fn embedded_toml(yaml: &str) -> String {
    let mut lines = yaml.lines().skip_while(|l| l.trim() != "recoil.toml: |");
    lines.next().expect("a recoil.toml entry");
    let body: Vec<&str> = lines
        .take_while(|l| l.is_empty() || l.starts_with("    "))
        .collect();
    body.iter()
        .map(|l| l.strip_prefix("    ").unwrap_or(l))
        .collect::<Vec<_>>()
        .join("\n")
}

#[test]
fn the_configmap_is_a_valid_recoil_configuration() {
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/docker/k8s");
    let yaml = std::fs::read_to_string(format!("{dir}/configmap.yaml")).unwrap();
    let toml = embedded_toml(&yaml);
    let tmp = tempfile::tempdir().unwrap();
    let file = tmp.path().join("recoil.toml");
    std::fs::write(&file, &toml).unwrap();
    let c =
        Config::load(Some(&file), &toml::Table::new()).unwrap_or_else(|e| panic!("{e}\n{toml}"));
    assert_eq!(c.server.listen.to_string(), "0.0.0.0:50051");
    assert!(
        !c.data.build_if_missing,
        "pods serve the fetched snapshot only"
    );
    assert_eq!(c.data.database.to_str(), Some("/data/recoil.db"));
    // The pod's termination grace covers the drain and the streams' grace.
    let deploy = std::fs::read_to_string(format!("{dir}/deployment.yaml")).unwrap();
    let term: f64 = deploy
        .lines()
        .find_map(|l| l.trim().strip_prefix("terminationGracePeriodSeconds:"))
        .expect("terminationGracePeriodSeconds")
        .trim()
        .parse()
        .unwrap();
    assert!(
        term > c.server.drain_seconds + c.server.shutdown_grace,
        "terminationGracePeriodSeconds {term} <= drain + grace"
    );
    assert!(deploy.contains("path: /readyz") && deploy.contains("path: /healthz"));
}
