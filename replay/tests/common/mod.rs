//! Helpers shared by the transport tests: an in-process replay server on 127.0.0.1:0.
#![allow(dead_code)]

use std::sync::Arc;
use std::time::{Duration, Instant};

use tgpo_replay::shm::ShmIngest;
use tgpo_replay::{grpc, Replay, ReplayConfig};

pub struct Server {
    pub replay: Arc<Replay>,
    pub url: String,
    pub shm_service: String,
    pub rt: tokio::runtime::Runtime,
    stop: Option<tokio::sync::oneshot::Sender<()>>,
    ingest: Option<ShmIngest>,
}

/// Starts the replay (gRPC on a free port, iceoryx2 on a service name unique to this test).
pub fn start_replay(name: &str, cfg: ReplayConfig) -> Server {
    let shm_service = format!("tgpo/test/{}/{name}", std::process::id());
    let replay = Arc::new(Replay::new(ReplayConfig { shm_service: shm_service.clone(), ..cfg }).unwrap());
    let ingest = ShmIngest::spawn(replay.clone(), &shm_service).unwrap();
    let rt = tokio::runtime::Builder::new_multi_thread().worker_threads(2).enable_all().build().unwrap();
    let listener = rt.block_on(tokio::net::TcpListener::bind("127.0.0.1:0")).unwrap();
    let url = format!("http://{}", listener.local_addr().unwrap());
    let (tx, rx) = tokio::sync::oneshot::channel::<()>();
    rt.spawn(grpc::serve(replay.clone(), tgpo_proto::net::ServerSecurity::open(), listener, async {
        let _ = rx.await;
    }));
    Server { replay, url, shm_service, rt, stop: Some(tx), ingest: Some(ingest) }
}

impl Drop for Server {
    fn drop(&mut self) {
        self.replay.close();
        if let Some(s) = self.stop.take() {
            let _ = s.send(());
        }
        if let Some(i) = self.ingest.take() {
            let _ = i.stop();
        }
    }
}

/// Waits for a condition that another thread or process will make true (a deadline, not a
/// sleep standing in for it).
pub fn wait_until(what: &str, timeout: Duration, mut cond: impl FnMut() -> bool) {
    let end = Instant::now() + timeout;
    while !cond() {
        assert!(Instant::now() < end, "timed out waiting for {what}");
        std::thread::sleep(Duration::from_millis(5));
    }
}
