//! `actor export-onnx`: both phases' policies as ONNX graphs, for runtimes outside Rust
//! (onnxruntime, a robot's controller). Each graph is the mean action of docs/METHOD.md §7's
//! tanh-Gaussian actor, with the observation scaling of §3 inside it:
//! `obs [N, 17]` (a fixed-target policy; `[N, 19]` with the target, docs/METHOD.md §10) in physical units → `action [N, 12]` = tanh(μ) in [−1, 1]. The mapping of
//! actions onto eq. (1)'s command (§4) and the phase switch are written beside the graphs, in
//! `policy.json`, with one test jump's observations and actions (`jump.json`) to check a port.

pub(crate) mod proto;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use crate::sim::robot::RobotModel;
use crate::sim::spaces::ActionMap;
use crate::task::env::JumpEnv;
use anyhow::Context;
use prost::Message;
use serde::Serialize;
use tgpo_proto::config::{ActionMapping, Config};
use tgpo_proto::policy::{PolicyNet, PolicySet};
use tgpo_proto::spaces::{Action, Observation, Phase};

use proto::tensor_proto::DataType;
use proto::tensor_shape_proto::{dimension, Dimension};
use proto::type_proto::{self, Tensor as TensorType};
use proto::{
    attribute_proto, AttributeProto, GraphProto, ModelProto, NodeProto, OperatorSetIdProto,
    StringStringEntryProto, TensorProto, TensorShapeProto, TypeProto, ValueInfoProto,
};

/// ONNX IR version 8 and the default domain's opset 13 (onnxruntime ≥ 1.8 reads both).
pub(crate) const IR_VERSION: i64 = 8;
pub(crate) const OPSET: i64 = 13;

fn tensor(name: &str, dims: Vec<i64>, data_type: DataType, raw_data: Vec<u8>) -> TensorProto {
    TensorProto {
        dims,
        data_type: Some(data_type as i32),
        name: Some(name.into()),
        raw_data: Some(raw_data),
        ..Default::default()
    }
}

fn tensor_f32(name: &str, dims: &[usize], data: &[f32]) -> TensorProto {
    let dims = dims.iter().map(|d| *d as i64).collect();
    tensor(name, dims, DataType::Float, data.iter().flat_map(|v| v.to_le_bytes()).collect())
}

fn tensor_i64(name: &str, data: &[i64]) -> TensorProto {
    tensor(
        name,
        vec![data.len() as i64],
        DataType::Int64,
        data.iter().flat_map(|v| v.to_le_bytes()).collect(),
    )
}

fn node(op: &str, name: &str, input: &[&str], output: &str, ints: &[(&str, i64)]) -> NodeProto {
    let int = |(k, v): &(&str, i64)| AttributeProto {
        name: Some(k.to_string()),
        i: Some(*v),
        r#type: Some(attribute_proto::AttributeType::Int as i32),
        ..Default::default()
    };
    NodeProto {
        input: input.iter().map(|s| s.to_string()).collect(),
        output: vec![output.into()],
        name: Some(name.into()),
        op_type: Some(op.into()),
        attribute: ints.iter().map(int).collect(),
        ..Default::default()
    }
}

/// A float matrix `[batch, cols]` with a symbolic batch size.
fn matrix(name: &str, cols: usize, doc: &str) -> ValueInfoProto {
    let dim = |value: dimension::Value| Dimension { value: Some(value), ..Default::default() };
    let shape = TensorShapeProto {
        dim: vec![
            dim(dimension::Value::DimParam("batch".into())),
            dim(dimension::Value::DimValue(cols as i64)),
        ],
    };
    let tensor_type = TensorType { elem_type: Some(DataType::Float as i32), shape: Some(shape) };
    ValueInfoProto {
        name: Some(name.into()),
        r#type: Some(TypeProto {
            value: Some(type_proto::Value::TensorType(tensor_type)),
            ..Default::default()
        }),
        doc_string: Some(doc.into()),
        ..Default::default()
    }
}

/// One phase's mean-action graph: Mul (the observation scale), then Gemm (+ Relu between
/// layers) per layer, the first 12 outputs (μ) sliced off, Tanh.
pub(crate) fn policy_graph(net: &PolicyNet, phase: Phase, version: u64) -> ModelProto {
    let n = net.inputs();
    let names = Observation::NAMES[..n].join(",");
    let mut init = vec![tensor_f32("obs_scale", &[n], &Observation::SCALE[..n])];
    let mut nodes = vec![node("Mul", "scale", &["obs", "obs_scale"], "x0", &[])];
    let layers: Vec<_> = net.layers().collect();
    let mut x = "x0".to_string();
    for (i, (w, b)) in layers.iter().enumerate() {
        let (wn, bn, y) = (format!("l{i}.weight"), format!("l{i}.bias"), format!("l{i}.out"));
        init.push(tensor_f32(&wn, &[b.len(), w.len() / b.len()], w));
        init.push(tensor_f32(&bn, &[b.len()], b));
        nodes.push(node(
            "Gemm",
            &format!("l{i}"),
            &[x.as_str(), wn.as_str(), bn.as_str()],
            &y,
            &[("transB", 1)],
        ));
        x = y;
        if i + 1 < layers.len() {
            let r = format!("l{i}.relu");
            nodes.push(node("Relu", &r, &[x.as_str()], &r, &[]));
            x = r;
        }
    }
    init.push(tensor_i64("mu_starts", &[0]));
    init.push(tensor_i64("mu_ends", &[Action::DIM as i64]));
    init.push(tensor_i64("mu_axes", &[1]));
    nodes.push(node("Slice", "mu", &[x.as_str(), "mu_starts", "mu_ends", "mu_axes"], "mu", &[]));
    nodes.push(node("Tanh", "squash", &["mu"], "action", &[]));
    let meta = |k: &str, v: String| StringStringEntryProto { key: Some(k.into()), value: Some(v) };
    let graph = GraphProto {
        node: nodes,
        name: Some(phase.name().into()),
        initializer: init,
        input: vec![matrix("obs", n, &names)],
        output: vec![matrix("action", Action::DIM, &Action::NAMES.join(","))],
        ..Default::default()
    };
    ModelProto {
        ir_version: Some(IR_VERSION),
        producer_name: Some("tgpo".into()),
        producer_version: Some(env!("CARGO_PKG_VERSION").into()),
        domain: Some("tgpo".into()),
        model_version: Some(version as i64),
        doc_string: Some(format!(
            "tgpo {} policy (version {version}): mean action tanh(μ) of the tanh-Gaussian actor",
            phase.name()
        )),
        graph: Some(graph),
        opset_import: vec![OperatorSetIdProto { domain: None, version: Some(OPSET) }],
        metadata_props: vec![
            meta("phase", phase.name().into()),
            meta("policy_version", version.to_string()),
            meta("observation", names.clone()),
            meta("action", Action::NAMES.join(",")),
        ],
        ..Default::default()
    }
}

/// `policy.json`: how to feed the graphs and use their output.
#[derive(Serialize)]
struct Interface {
    format: &'static str,
    policy_version: u64,
    graphs: BTreeMap<&'static str, String>,
    observation: ObservationInfo,
    action: ActionInfo,
    phases: &'static str,
    control_dt_s: f32,
}

#[derive(Serialize)]
struct ObservationInfo {
    names: &'static [&'static str],
    units: &'static str,
    /// Multiplied in the graph's first node.
    scale_in_graph: &'static [f32],
}

#[derive(Serialize)]
struct ActionInfo {
    names: [&'static str; Action::DIM],
    range: [f32; 2],
    mapping: &'static str,
    formula: &'static str,
    map: MapInfo,
    /// Eq. (1)'s gains on the thigh and calf joints; the hips hold their stance angle.
    kp: f32,
    kd: f32,
    kp_hip: f32,
    kd_hip: f32,
}

#[derive(Serialize)]
struct MapInfo {
    groups: [&'static str; 4],
    lower_rad: [f32; 4],
    upper_rad: [f32; 4],
    qd_max_rad_s: [f32; 4],
    tau_max_nm: [f32; 4],
    stance_rad: [f32; 4],
    delta_q_rad: f32,
    s_v: f32,
    s_tau: f32,
}

/// One step of `jump.json`.
#[derive(Serialize)]
struct JumpStep {
    phase: &'static str,
    obs: Vec<f32>,
    action: [f32; Action::DIM],
}

const PHASES: &str = "take_off.onnx acts from the reset until lift-off (all four feet off the \
ground, with the trunk's COM above its stance height and rising, under task.lift_off = \
\"rising\"); flight_landing.onnx acts from then until the episode ends";

const FORMULA_STANCE: &str = "per joint group g: q_d = clamp(stance[g] + a[g] * delta_q, \
lower[g], upper[g]); qd_d = a[4+g] * qd_max[g] * s_v; tau_ff = a[8+g] * tau_max[g] * s_tau; \
then eq. (1): tau = K_p (q_d - q) + K_d (qd_d - qd) + tau_ff on both joints of the group";
const FORMULA_PAPER: &str = "per joint group g: q_d = lower[g] + (a[g] + 1)/2 * (upper[g] - \
lower[g]); qd_d = a[4+g] * qd_max[g]; tau_ff = a[8+g] * tau_max[g]; then eq. (1): tau = K_p \
(q_d - q) + K_d (qd_d - qd) + tau_ff on both joints of the group";

/// What `export` wrote.
pub struct Exported {
    pub files: Vec<PathBuf>,
    pub version: u64,
    pub jump_steps: usize,
}

/// Writes `take_off.onnx`, `flight_landing.onnx`, `policy.json` and `jump.json` (test seed
/// 1,000,000's jump, as `actor eval`'s first) into `out`.
pub fn export(blob_path: &Path, cfg: &Config, out: &Path) -> anyhow::Result<Exported> {
    let blob = std::fs::read(blob_path).with_context(|| format!("reading {}", blob_path.display()))?;
    let policies = PolicySet::from_blob(&blob).with_context(|| {
        format!(
            "{}: not a policy weights file (an agent checkpoint is turned into one by `learner \
             export-policy`)",
            blob_path.display()
        )
    })?;
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let mut files = Vec::new();
    for phase in Phase::ALL {
        let path = out.join(format!("{}.onnx", phase.name()));
        let model = policy_graph(policies.get(phase), phase, policies.version);
        tgpo_proto::fsx::write_atomic(&path, &model.encode_to_vec())?;
        files.push(path);
    }
    let model = Arc::new(RobotModel::load(&cfg.urdf_path())?);
    let map = ActionMap::new(&cfg.task, &model);
    let (mapping, formula) = match map.mapping {
        ActionMapping::Paper => ("paper", FORMULA_PAPER),
        ActionMapping::Stance => ("stance", FORMULA_STANCE),
    };
    let a = &cfg.actuator;
    let interface = Interface {
        format: "tgpo-onnx-v1",
        policy_version: policies.version,
        graphs: Phase::ALL.iter().map(|p| (p.name(), format!("{}.onnx", p.name()))).collect(),
        observation: ObservationInfo {
            names: &Observation::NAMES[..policies.take_off.inputs()],
            units: "m, m/s, rad, N (sums over a pair of feet), rad/s; joint values are the mean of a \
                    group's two joints; the target (x_d, z_d) in m",
            scale_in_graph: &Observation::SCALE[..policies.take_off.inputs()],
        },
        action: ActionInfo {
            names: Action::NAMES,
            range: [-1.0, 1.0],
            mapping,
            formula,
            map: MapInfo {
                groups: ["fore_thigh", "fore_calf", "rear_thigh", "rear_calf"],
                lower_rad: map.lower,
                upper_rad: map.upper,
                qd_max_rad_s: map.qd_max,
                tau_max_nm: map.tau_max,
                stance_rad: map.stance,
                delta_q_rad: map.delta_q,
                s_v: map.s_v,
                s_tau: map.s_tau,
            },
            kp: a.kp,
            kd: a.kd,
            kp_hip: a.kp_hip,
            kd_hip: a.kd_hip,
        },
        phases: PHASES,
        control_dt_s: cfg.sim.control_dt,
    };
    let path = out.join("policy.json");
    tgpo_proto::fsx::write_atomic(&path, serde_json::to_string_pretty(&interface)?.as_bytes())?;
    files.push(path);
    let steps = one_jump(&policies, cfg, model)?;
    let path = out.join("jump.json");
    tgpo_proto::fsx::write_atomic(&path, serde_json::to_string(&steps)?.as_bytes())?;
    files.push(path);
    Ok(Exported { files, version: policies.version, jump_steps: steps.len() })
}

/// The observations (physical units) and mean actions of one test jump.
fn one_jump(policies: &PolicySet, cfg: &Config, model: Arc<RobotModel>) -> anyhow::Result<Vec<JumpStep>> {
    let mut env = JumpEnv::new(cfg, model, true);
    let mut obs = env.reset(1_000_000);
    let mut steps = Vec::new();
    while let Some(phase) = env.phase() {
        let action = policies.get(phase).mean_action(&obs.scaled());
        let n = policies.get(phase).inputs();
        steps.push(JumpStep { phase: phase.name(), obs: obs.to_array()[..n].to_vec(), action });
        obs = env.step(&action).obs;
    }
    Ok(steps)
}
