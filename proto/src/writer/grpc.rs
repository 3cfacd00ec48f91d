//! The gRPC writer actors on other hosts use: one `Insert` stream to the replay, batches out,
//! acknowledgements back.

use crate::net::{AuthChannel, ClientCreds};
use crate::pb::{self, replay_client::ReplayClient};
use crate::shm::ShmTransition;
use tokio::sync::mpsc;
use tokio_stream::wrappers::ReceiverStream;
use tonic::{Status, Streaming};

/// HTTP/2 flow-control windows of the transitions stream (server and client alike): large
/// enough that a batch of episodes is not held up by window updates.
pub const STREAM_WINDOW: u32 = 4 << 20;
pub const CONNECTION_WINDOW: u32 = 16 << 20;

pub struct GrpcWriter {
    tx: mpsc::Sender<pb::InsertRequest>,
    acks: Streaming<pb::InsertAck>,
    seq: u64,
}

impl GrpcWriter {
    /// Opens an `Insert` stream on `url` (e.g. `http://127.0.0.1:50052`) with `creds`.
    pub async fn connect(url: &str, creds: &ClientCreds, max_message_bytes: usize) -> Result<Self, Status> {
        let ep = crate::net::endpoint(url, creds)?
            .initial_stream_window_size(STREAM_WINDOW)
            .initial_connection_window_size(CONNECTION_WINDOW);
        let channel = crate::net::connect_endpoint(ep, &format!("replay {url}"), creds).await?;
        // Opening the stream is one round trip; bounded like a connection.
        match tokio::time::timeout(crate::net::CONNECT_TIMEOUT, Self::on(channel, max_message_bytes)).await {
            Ok(r) => r,
            Err(_) => Err(Status::unavailable(format!("replay {url}: the insert stream did not open"))),
        }
    }

    pub async fn on(channel: AuthChannel, max_message_bytes: usize) -> Result<Self, Status> {
        let mut client = ReplayClient::new(channel)
            .max_encoding_message_size(max_message_bytes)
            .max_decoding_message_size(max_message_bytes);
        let (tx, rx) = mpsc::channel(16);
        let acks = client.insert(ReceiverStream::new(rx)).await?.into_inner();
        Ok(Self { tx, acks, seq: 0 })
    }

    /// Queues one batch of already-built transitions; returns its sequence number. The first
    /// batch carries the layout.
    pub async fn send_pb(&mut self, transitions: Vec<pb::Transition>) -> Result<u64, Status> {
        let seq = self.seq;
        let layout = (seq == 0).then(crate::layout);
        self.tx
            .send(pb::InsertRequest { layout, seq, transitions })
            .await
            .map_err(|_| Status::unavailable("insert stream closed"))?;
        self.seq += 1;
        Ok(seq)
    }

    pub async fn send(&mut self, rows: &[ShmTransition]) -> Result<u64, Status> {
        self.send_pb(rows.iter().map(ShmTransition::to_pb).collect()).await
    }

    /// The next acknowledgement (in send order); the stream's error status if it ended.
    pub async fn ack(&mut self) -> Result<pb::InsertAck, Status> {
        match self.acks.message().await? {
            Some(a) => Ok(a),
            None => Err(Status::unavailable("insert stream ended")),
        }
    }

    /// Ends the stream (the server sees end-of-stream after the queued batches).
    pub fn finish(self) -> Streaming<pb::InsertAck> {
        drop(self.tx);
        self.acks
    }
}
