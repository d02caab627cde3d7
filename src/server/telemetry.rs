//! Prometheus metrics: one recorder per process, rendered by `/metrics`.
//!
//! Names: `recoil_sessions_active` (gauge), `recoil_sessions_total`, `recoil_events_total`,
//! `recoil_poses_total`, `recoil_errors_total{code}` (counters), `recoil_stage_seconds{stage}`
//! (histogram: motion, classify, predict, locate, retrieve, blend, engine) and `recoil_reaction_seconds`
//! (perturbation received → first continuation frame sent). Overload: `recoil_pushes_shed_total`,
//! `recoil_clients_cut_total`, `recoil_pushes_in_flight` (gauge), `recoil_connections_aged_total`.
//! The database: `recoil_snapshot_info{sha256}` (1 for the one served) and
//! `recoil_snapshot_reloads_total{outcome}` (ok, unchanged, error).

use std::sync::OnceLock;

use metrics_exporter_prometheus::{PrometheusBuilder, PrometheusHandle};

static HANDLE: OnceLock<PrometheusHandle> = OnceLock::new();

/// Histogram buckets, seconds: 10 µs to 1 s.
const BUCKETS: &[f64] = &[
    1e-5, 2.5e-5, 5e-5, 1e-4, 2.5e-4, 5e-4, 1e-3, 2.5e-3, 5e-3, 1e-2, 2.5e-2, 5e-2, 0.1, 0.25, 0.5,
    1.0,
];

/// How often histogram samples are folded into their buckets.
const UPKEEP: std::time::Duration = std::time::Duration::from_secs(5);

/// The process's Prometheus handle, installing the recorder the first time. If another recorder
/// was installed first, metrics go there and this handle renders an empty page.
pub fn handle() -> PrometheusHandle {
    HANDLE
        .get_or_init(|| {
            let recorder = PrometheusBuilder::new()
                .set_buckets(BUCKETS)
                .expect("non-empty buckets")
                .build_recorder();
            let handle = recorder.handle();
            let _ = metrics::set_global_recorder(recorder);
            describe();
            // Histogram samples wait in the recorder until they are folded into their buckets;
            // without this, a server nobody scrapes grows by every sample it records.
            let h = handle.clone();
            let _ = std::thread::Builder::new()
                .name("recoil-metrics-upkeep".into())
                .spawn(move || {
                    loop {
                        std::thread::sleep(UPKEEP);
                        h.run_upkeep();
                    }
                });
            handle
        })
        .clone()
}

fn describe() {
    metrics::describe_gauge!("recoil_sessions_active", "Open Session streams");
    metrics::describe_counter!("recoil_sessions_total", "Session streams opened");
    metrics::describe_counter!("recoil_events_total", "Perturbation events answered");
    metrics::describe_counter!("recoil_poses_total", "Poses received");
    metrics::describe_counter!(
        "recoil_errors_total",
        "Calls ended with an error, by gRPC code"
    );
    metrics::describe_counter!(
        "recoil_pushes_shed_total",
        "Pushes shed because limits.max_pushes_in_flight were in flight"
    );
    metrics::describe_counter!(
        "recoil_pushes_brownout_total",
        "Pushes answered with the nearest capture's future alone because more than \
         limits.brownout_in_flight were in flight"
    );
    metrics::describe_counter!(
        "recoil_clients_cut_total",
        "Sessions cut because their client stopped reading (limits.send_queue full)"
    );
    metrics::describe_gauge!("recoil_pushes_in_flight", "Pushes queued or being computed");
    metrics::describe_counter!(
        "recoil_connections_aged_total",
        "Connections sent GOAWAY at server.max_connection_age"
    );
    metrics::describe_gauge!(
        "recoil_snapshot_info",
        "The database snapshot served (1), by content hash"
    );
    metrics::describe_counter!(
        "recoil_snapshot_reloads_total",
        "Database reloads, by outcome"
    );
    metrics::describe_histogram!(
        "recoil_stage_seconds",
        metrics::Unit::Seconds,
        "Engine time per stage"
    );
    metrics::describe_histogram!(
        "recoil_reaction_seconds",
        metrics::Unit::Seconds,
        "Perturbation received to first continuation frame sent"
    );
}

/// Counts an error status by code.
pub fn error(status: &tonic::Status) {
    metrics::counter!("recoil_errors_total", "code" => format!("{:?}", status.code())).increment(1);
}

/// Marks `sha256` as the snapshot served (and `previous`, if any, as no longer served).
pub fn snapshot_loaded(previous: Option<&str>, sha256: &str) {
    if let Some(p) = previous.filter(|p| *p != sha256) {
        metrics::gauge!("recoil_snapshot_info", "sha256" => p.to_string()).set(0.0);
    }
    metrics::gauge!("recoil_snapshot_info", "sha256" => sha256.to_string()).set(1.0);
}
