//! Compiles ONNX's `onnx.proto` (vendored in `proto/onnx/`, Apache-2.0) with protox (pure
//! Rust: no system protoc) into prost messages for `actor export-onnx`.

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let file = "proto/onnx/onnx.proto";
    println!("cargo:rerun-if-changed={file}");
    let fds = protox::compile([file], ["proto/onnx"])?;
    prost_build::Config::new().compile_fds(fds)?;
    Ok(())
}
