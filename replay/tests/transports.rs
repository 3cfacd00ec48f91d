//! Both transports at once, from several processes; bad input from clients that are not ours.

mod common;

use std::collections::HashSet;
use std::process::{Command, Stdio};

use common::start_replay;
use tgpo_proto::pb::{self, replay_client::ReplayClient};
use tgpo_proto::shm::ShmTransition;
use tgpo_proto::writer::GrpcWriter;
use tgpo_replay::bench::synthetic_rows;
use tgpo_replay::{ReplayConfig, Transport};
use tonic::Code;

const BIN: &str = env!("CARGO_BIN_EXE_replay");

fn publisher(
    transport: &str,
    target: &str,
    actor_id: u32,
    batches: usize,
    batch: usize,
    bad_every: usize,
) -> Command {
    let mut c = Command::new(BIN);
    c.args(["publish", "--transport", transport, "--target", target])
        .args(["--actor-id", &actor_id.to_string(), "--batches", &batches.to_string()])
        .args(["--batch", &batch.to_string(), "--bad-every", &bad_every.to_string()])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped());
    c
}

#[test]
fn every_transition_sent_by_six_processes_is_stored_once_or_refused() {
    let server = start_replay("six", ReplayConfig { capacity: 100_000, ..Default::default() });
    let (batches, batch, bad_every) = (12, 300, 41);
    let children: Vec<_> = (0..6u32)
        .map(|a| {
            let (transport, target) =
                if a < 3 { ("shm", server.shm_service.as_str()) } else { ("grpc", server.url.as_str()) };
            (a, transport, publisher(transport, target, a, batches, batch, bad_every).spawn().unwrap())
        })
        .collect();
    let mut sent = 0;
    let mut bad = 0;
    for (a, transport, child) in children {
        let out = child.wait_with_output().unwrap();
        assert!(out.status.success(), "publisher {a}: {}", String::from_utf8_lossy(&out.stderr));
        let rep: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
        let (s, b) = (rep["sent"].as_u64().unwrap(), rep["bad_sent"].as_u64().unwrap());
        // The server answered for every row (both transports), refusing exactly the bad ones.
        assert_eq!(rep["accepted"].as_u64().unwrap() + rep["refused"].as_u64().unwrap(), s, "{transport}");
        assert_eq!(rep["refused"].as_u64().unwrap(), b, "{transport}");
        sent += s;
        bad += b;
    }
    assert_eq!(sent, 6 * (batches * batch) as u64);
    let refused_total = |s: &pb::ReplayStatus| {
        let r = s.refused.unwrap();
        r.not_finite + r.unknown_phase + r.bad_flag + r.wrong_length + r.wrong_layout
    };
    let stored = || server.replay.counts().iter().map(|c| c.inserted).sum::<u64>();
    // Every publisher exited after its last answer: nothing is still on the way.
    let status = server.replay.status();
    assert_eq!(refused_total(&status), bad);
    assert_eq!(stored(), sent - bad);
    let r = status.refused.unwrap();
    assert!(r.not_finite > 0 && r.unknown_phase > 0, "{r:?}");
    assert!(server.replay.inserted_by(Transport::Shm) > 0 && server.replay.inserted_by(Transport::Grpc) > 0);

    // Each good row exactly once, in its phase's table, with its contents intact.
    let mut keys = HashSet::new();
    for (phase, t) in tgpo_replay::PHASES.iter().zip(server.replay.tables()) {
        for row in t.snapshot().0 {
            assert_eq!(row.phase, *phase as u32);
            assert!(keys.insert((row.actor_id, row.episode_id, row.step)), "duplicate {row:?}");
            let expect = synthetic_rows(batch, row.actor_id)[row.step as usize];
            assert_eq!((row.obs, row.action, row.reward), (expect.obs, expect.action, expect.reward));
        }
    }
    assert_eq!(keys.len() as u64, sent - bad);
    let actors: Vec<(u32, String)> =
        status.actors.iter().map(|a| (a.actor_id, a.transport.clone())).collect();
    assert_eq!(actors.len(), 6, "{actors:?}");
    assert!(actors.iter().all(|(id, t)| (*id < 3) == (t == "shm")), "{actors:?}");
}

/// A client that is not ours: raw bytes in a gRPC frame.
mod raw {
    use bytes::{Buf, BufMut};
    use tonic::codec::{Codec, DecodeBuf, Decoder, EncodeBuf, Encoder};
    use tonic::Status;

    #[derive(Clone, Default)]
    pub struct Raw;
    pub struct Enc;
    pub struct Dec;

    impl Encoder for Enc {
        type Item = Vec<u8>;
        type Error = Status;
        fn encode(&mut self, item: Vec<u8>, buf: &mut EncodeBuf<'_>) -> Result<(), Status> {
            buf.put_slice(&item);
            Ok(())
        }
    }

    impl Decoder for Dec {
        type Item = Vec<u8>;
        type Error = Status;
        fn decode(&mut self, buf: &mut DecodeBuf<'_>) -> Result<Option<Vec<u8>>, Status> {
            Ok(Some(buf.copy_to_bytes(buf.remaining()).to_vec()))
        }
    }

    impl Codec for Raw {
        type Encode = Vec<u8>;
        type Decode = Vec<u8>;
        type Encoder = Enc;
        type Decoder = Dec;
        fn encoder(&mut self) -> Enc {
            Enc
        }
        fn decoder(&mut self) -> Dec {
            Dec
        }
    }
}

fn request(rows: &[ShmTransition]) -> pb::InsertRequest {
    pb::InsertRequest {
        layout: Some(tgpo_proto::layout()),
        seq: 0,
        transitions: rows.iter().map(ShmTransition::to_pb).collect(),
    }
}

#[test]
fn bad_input_is_refused_counted_and_the_server_lives() {
    let server = start_replay("bad", ReplayConfig { max_message_bytes: 256 << 10, ..Default::default() });
    let url = server.url.clone();
    let replay = server.replay.clone();
    server.rt.block_on(async move {
        let channel = tonic::transport::Channel::from_shared(url.clone()).unwrap().connect().await.unwrap();
        let mut client = ReplayClient::new(channel.clone());
        let rows = synthetic_rows(8, 99);
        let size = || replay.counts().iter().map(|c| c.size).sum::<usize>();

        // A truncated message on a raw stream, and as a unary call.
        let bytes = prost::Message::encode_to_vec(&request(&rows));
        let cut = bytes[..bytes.len() - 10].to_vec();
        let mut raw = tonic::client::Grpc::new(channel.clone());
        for (path, streaming) in [("/tgpo.v1.Replay/Insert", true), ("/tgpo.v1.Replay/InsertBatch", false)] {
            raw.ready().await.unwrap();
            let path = tonic::codegen::http::uri::PathAndQuery::from_static(path);
            let status = if streaming {
                let req = tonic::Request::new(tokio_stream::iter(vec![cut.clone()]));
                match raw.streaming(req, path, raw::Raw).await {
                    Ok(resp) => resp.into_inner().message().await.unwrap_err(),
                    Err(s) => s,
                }
            } else {
                raw.unary(tonic::Request::new(cut.clone()), path, raw::Raw).await.unwrap_err()
            };
            assert_eq!(status.code(), Code::InvalidArgument, "{status:?}");
            assert!(status.message().contains("malformed InsertRequest"), "{}", status.message());
        }
        assert_eq!(size(), 0);

        // Another layout: refused naming the field, counted per transition.
        let mut req = request(&rows);
        req.layout.as_mut().unwrap().obs_dim = 18;
        let s = client.insert_batch(req).await.unwrap_err();
        assert_eq!(s.code(), Code::InvalidArgument);
        assert!(s.message().contains("layout.obs_dim") && s.message().contains("got 18"), "{}", s.message());
        let mut req = request(&rows);
        req.layout = None;
        let s = client.insert_batch(req).await.unwrap_err();
        assert!(s.message().contains("layout"), "{}", s.message());

        // NaN and a short observation in one unary batch: the field is named, the rest stored.
        let mut req = request(&rows);
        req.transitions[1].obs[5] = f32::NAN;
        req.transitions[4].action.pop();
        let s = client.insert_batch(req).await.unwrap_err();
        assert_eq!(s.code(), Code::InvalidArgument);
        assert!(s.message().starts_with("transitions[1].obs[5]: not finite"), "{}", s.message());
        assert!(s.message().contains("6 transitions stored, 2 refused"), "{}", s.message());
        assert_eq!(size(), 6);

        // On a stream: refusals in the ack, and the stream goes on.
        let mut w = GrpcWriter::connect(&url, &tgpo_proto::net::ClientCreds::none(), 1 << 20).await.unwrap();
        let mut bad = rows.clone();
        bad[0].phase = 5;
        w.send(&bad).await.unwrap();
        let ack = w.ack().await.unwrap();
        assert_eq!((ack.accepted, ack.refused), (7, 1));
        assert_eq!(ack.refusals[0].field, "transitions[0].phase");
        assert_eq!(ack.refusals[0].code, Code::InvalidArgument as i32);
        w.send(&rows).await.unwrap();
        assert_eq!(w.ack().await.unwrap().accepted, 8);
        assert_eq!(size(), 21);

        // Oversized (limit 256 KiB): refused by size, server alive.
        let big = synthetic_rows(2000, 1);
        w.send(&big).await.unwrap();
        let s = w.ack().await.unwrap_err();
        assert!(matches!(s.code(), Code::OutOfRange | Code::ResourceExhausted), "{s:?}");

        let st = client.status(pb::StatusRequest {}).await.unwrap().into_inner();
        let r = st.refused.unwrap();
        assert_eq!((r.not_finite, r.wrong_length, r.unknown_phase), (1, 1, 1));
        assert_eq!(r.wrong_layout, 16, "two requests of 8");
        assert!(r.malformed >= 3, "two truncated messages and one oversized: {r:?}");
        assert_eq!(st.tables.iter().map(|t| t.size).sum::<u64>(), 21);
    });
}
