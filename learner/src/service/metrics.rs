//! The learner's figures in the OpenMetrics text format on `GET /metrics` (prometheus-client),
//! rendered at each scrape from the status and the one table of figures (`figures.rs`), plus a
//! build-info metric. Names follow Prometheus conventions: `tgpo_` prefix, base units, `_total`
//! on counters.

use std::sync::Arc;

use axum::http::StatusCode;
use prometheus_client::collector::Collector;
use prometheus_client::encoding::{DescriptorEncoder, EncodeMetric, MetricEncoder};
use prometheus_client::metrics::counter::ConstCounter;
use prometheus_client::metrics::gauge::ConstGauge;
use prometheus_client::metrics::info::Info;
use prometheus_client::metrics::MetricType;
use prometheus_client::registry::Registry;
use tgpo_proto::pb;
use tokio_util::sync::CancellationToken;

use super::figures::{Kind, FIGURES};

/// The status as it is now.
pub(crate) type StatusFn = Arc<dyn Fn() -> pb::LearnerStatus + Send + Sync>;

/// The figures of one status, for the registry.
struct StatusCollector(StatusFn);

impl std::fmt::Debug for StatusCollector {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("StatusCollector")
    }
}

impl Collector for StatusCollector {
    fn encode(&self, mut encoder: DescriptorEncoder) -> Result<(), std::fmt::Error> {
        let s = (self.0)();
        for f in FIGURES {
            let samples = f.samples(&s);
            if samples.is_empty() {
                continue;
            }
            let kind = match f.kind {
                Kind::Counter => MetricType::Counter,
                Kind::Gauge => MetricType::Gauge,
            };
            let mut family = encoder.encode_descriptor(f.name, f.help, None, kind)?;
            match samples.as_slice() {
                [(labels, v)] if labels.is_empty() => sample(f.kind, *v, family)?,
                _ => {
                    for (labels, v) in &samples {
                        sample(f.kind, *v, family.encode_family(labels)?)?;
                    }
                }
            }
        }
        Ok(())
    }
}

/// One value, written as an integer when it is one (counts stay counts).
fn sample(kind: Kind, v: f64, to: MetricEncoder) -> Result<(), std::fmt::Error> {
    let whole = v.fract() == 0.0 && v.abs() < 2f64.powi(53);
    match (kind, whole) {
        (Kind::Counter, true) if v >= 0.0 => ConstCounter::new(v as u64).encode(to),
        (Kind::Counter, _) => ConstCounter::new(v).encode(to),
        (Kind::Gauge, true) => ConstGauge::new(v as i64).encode(to),
        (Kind::Gauge, false) => ConstGauge::new(v).encode(to),
    }
}

/// The registry of one learner: its build and its status's figures (read at each scrape).
fn registry(status: StatusFn) -> Registry {
    let mut r = Registry::with_prefix("tgpo");
    r.register("build", "The learner's version", Info::new(vec![("version", env!("CARGO_PKG_VERSION"))]));
    r.register_collector(Box::new(StatusCollector(status)));
    r
}

/// The text of one scrape.
fn render(registry: &Registry) -> Result<String, std::fmt::Error> {
    let mut out = String::new();
    prometheus_client::encoding::text::encode(&mut out, registry)?;
    Ok(out)
}

/// Metrics connections served at once, and from one address (each closed after 10 s).
pub(crate) const CONNECTIONS: usize = 16;
const PER_ADDRESS: usize = 8;

/// Serves the metrics on `listener` (any path answers) until `stop`. Read-only and open
/// (Prometheus scrapes without a token: bind it to loopback or a private network), but bounded.
pub(crate) fn serve(
    listener: tokio::net::TcpListener,
    status: StatusFn,
    sec: &tgpo_proto::net::ServerSecurity,
    stop: CancellationToken,
) -> impl std::future::Future<Output = ()> + Send + 'static {
    let registry = Arc::new(registry(status));
    let scrape = move || {
        let registry = registry.clone();
        async move {
            match render(&registry) {
                Ok(text) => tgpo_proto::http::bytes(
                    "application/openmetrics-text; version=1.0.0; charset=utf-8",
                    text,
                ),
                Err(e) => tgpo_proto::http::text(StatusCode::INTERNAL_SERVER_ERROR, e.to_string()),
            }
        }
    };
    let app = axum::Router::new().fallback(scrape);
    let policy = sec.http_policy(CONNECTIONS, PER_ADDRESS, Some(std::time::Duration::from_secs(10)));
    tgpo_proto::http::serve(listener, app, policy, stop)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_scrape_has_every_known_figure_once_and_no_absent_one() {
        let s = pb::LearnerStatus {
            updates: 12,
            replay: Some(pb::ReplayStatus {
                tables: vec![pb::TableStatus { name: "take_off".into(), size: 5, ..Default::default() }],
                ..Default::default()
            }),
            ..Default::default()
        };
        let text = render(&registry(Arc::new(move || s.clone()))).unwrap();
        assert!(
            text.contains("# TYPE tgpo_updates counter\n") && text.contains("\ntgpo_updates_total 12\n"),
            "{text}"
        );
        assert!(text.contains("tgpo_replay_rows{table=\"take_off\"} 5"), "{text}");
        assert!(text.contains("tgpo_build_info{version=\""), "{text}");
        assert!(!text.contains("tgpo_seconds_since_checkpoint"), "absent, not -1: {text}");
        assert!(text.ends_with("# EOF\n"), "{text}");
    }
}
