//! Who and where this process is: the host identity that decides whether shared memory can
//! work between two processes, and the peak memory every `bench` line reports.

/// This host's identity: `TGPO_HOST_ID` where set (processes of one machine that should count
/// as separate hosts, as the tests' relay does), else /etc/machine-id, else the hostname. Two
/// processes with the same id can meet over shared memory.
pub fn host_id() -> String {
    if let Some(id) = std::env::var("TGPO_HOST_ID").ok().filter(|s| !s.is_empty()) {
        return id;
    }
    std::fs::read_to_string("/etc/machine-id")
        .ok()
        .map(|s| s.trim().to_string())
        .filter(|s| !s.is_empty())
        .unwrap_or_else(hostname)
}

pub fn hostname() -> String {
    std::fs::read_to_string("/proc/sys/kernel/hostname").map(|s| s.trim().to_string()).unwrap_or_default()
}

/// This process's peak resident memory (VmHWM), bytes; 0 where /proc is not available.
pub fn peak_rss_bytes() -> u64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("VmHWM:"))
                .and_then(|l| l.split_whitespace().nth(1))
                .and_then(|kb| kb.parse::<u64>().ok())
        })
        .map_or(0, |kb| kb * 1024)
}

/// Resolves on SIGINT (Ctrl-C) or SIGTERM: every binary's one stop signal, which it turns into
/// the cancellation of its `CancellationToken`.
pub async fn shutdown_signal() {
    use tokio::signal::unix::{signal, SignalKind};
    match signal(SignalKind::terminate()) {
        Ok(mut term) => {
            tokio::select! {
                _ = tokio::signal::ctrl_c() => {}
                _ = term.recv() => {}
            }
        }
        Err(_) => {
            let _ = tokio::signal::ctrl_c().await;
        }
    }
}

/// Every binary's log: `tracing` to stderr, filtered by `RUST_LOG` (default `info`).
pub fn init_logging() {
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| "info".into()),
        )
        .with_writer(std::io::stderr)
        .init();
}

/// The environment variable in which a process that starts another with `--exit-with-parent`
/// names itself (its pid).
pub const PARENT_PID_ENV: &str = "TGPO_PARENT_PID";

/// Cancels `cancel` once the parent process has exited: this process is then handed to
/// another parent (init or a subreaper), which is checked for every 0.5 s.
#[cfg(unix)]
pub fn cancel_when_parent_exits(cancel: tokio_util::sync::CancellationToken) -> std::io::Result<()> {
    // The parent as its starter named it: a learner killed before this process first looked
    // has already left it to init, and the parent seen now would never change.
    let parent = std::env::var(PARENT_PID_ENV)
        .ok()
        .and_then(|p| p.parse().ok())
        .unwrap_or_else(std::os::unix::process::parent_id);
    std::thread::Builder::new().name("parent-watch".into()).spawn(move || {
        while !cancel.is_cancelled() {
            if std::os::unix::process::parent_id() != parent {
                tracing::warn!(parent, "the process that started this one has exited: stopping");
                cancel.cancel();
                return;
            }
            std::thread::sleep(std::time::Duration::from_millis(500));
        }
    })?;
    Ok(())
}

/// A token cancelled on SIGINT or SIGTERM, watched by a thread of its own: every binary's one
/// way to stop, handed to its long-running `run`.
pub fn cancel_on_signal() -> std::io::Result<tokio_util::sync::CancellationToken> {
    let cancel = tokio_util::sync::CancellationToken::new();
    let rt = tokio::runtime::Builder::new_current_thread().enable_all().build()?;
    let c = cancel.clone();
    std::thread::Builder::new().name("signals".into()).spawn(move || {
        rt.block_on(shutdown_signal());
        tracing::info!("signal: stopping");
        c.cancel();
    })?;
    Ok(cancel)
}
