//! Compiles `proto/tgpo/v1/*.proto` with protox (pure Rust: no system protoc) into prost and
//! tonic code, and writes the file descriptor set that server reflection serves.

use std::path::PathBuf;

use prost::Message;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let files = ["proto/tgpo/v1/replay.proto", "proto/tgpo/v1/learner.proto"];
    for f in files {
        println!("cargo:rerun-if-changed={f}");
    }
    let fds = protox::compile(files, ["proto"])?;
    let out = PathBuf::from(std::env::var("OUT_DIR")?);
    std::fs::write(out.join("tgpo_descriptor.bin"), fds.encode_to_vec())?;
    // Every message serializes with serde too: the learner's dashboard sends its status as JSON.
    tonic_prost_build::configure()
        .codec_path("crate::codec::TgpoCodec")
        .type_attribute(".tgpo.v1", "#[derive(serde::Serialize)]")
        // The weights as one shared allocation: every Hello and WatchPolicy stream refers to
        // the published blob instead of copying it (not in any JSON).
        .bytes(".tgpo.v1.PolicyUpdate.policy_blob")
        .bytes(".tgpo.v1.HelloReply.policy_blob")
        .field_attribute(".tgpo.v1.PolicyUpdate.policy_blob", "#[serde(skip)]")
        .field_attribute(".tgpo.v1.HelloReply.policy_blob", "#[serde(skip)]")
        .compile_fds(fds)?;
    Ok(())
}
