//! ONNX's messages, compiled from ONNX's own `onnx.proto` (`actor/proto/onnx/`, vendored under
//! its licence) by `actor/build.rs`: the field numbers are ONNX's, not copied by hand.
#![allow(clippy::all, missing_docs)]

include!(concat!(env!("OUT_DIR"), "/onnx.rs"));
