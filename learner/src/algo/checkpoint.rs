//! Checkpoints (safetensors): every network, target network, temperature, Adam moment, step
//! counter and noise-generator state, so that a restored agent continues bit for bit. And the
//! actors' weights blob: the two policies and nothing else, versioned.

use std::collections::HashMap;
use std::path::Path;

use candle_core::{DType, Device, Tensor};
use rand_chacha::ChaCha8Rng;

use crate::algo::adam::Adam;
use crate::algo::agent::Agent;
use crate::algo::nn::Param;
use crate::algo::sac::Sac;
use crate::error::{LearnerError, Result};

/// The blob's format is defined with its reader, `tgpo_proto::policy`.
pub(crate) use tgpo_proto::policy::POLICY_FORMAT;

fn bytes_tensor(bytes: &[u8], dev: &Device) -> Result<Tensor> {
    Ok(Tensor::from_slice(bytes, bytes.len(), dev)?)
}

fn rng_bytes(rng: &ChaCha8Rng) -> Vec<u8> {
    let mut b = rng.get_seed().to_vec();
    b.extend(rng.get_stream().to_le_bytes());
    b.extend(rng.get_word_pos().to_le_bytes());
    b
}

fn rng_from_bytes(b: &[u8]) -> Option<ChaCha8Rng> {
    use rand::SeedableRng;
    let seed: [u8; 32] = b.get(..32)?.try_into().ok()?;
    let stream = u64::from_le_bytes(b.get(32..40)?.try_into().ok()?);
    let word_pos = u128::from_le_bytes(b.get(40..56)?.try_into().ok()?);
    let mut rng = ChaCha8Rng::from_seed(seed);
    rng.set_stream(stream);
    rng.set_word_pos(word_pos);
    Some(rng)
}

/// Whether the critics normalize their hidden layers: the same weights mean another function
/// without it, so a checkpoint says which (absent: an older checkpoint, without).
const LAYER_NORM_KEY: &str = "config/critic_layer_norm";

fn critic_layer_norm(agent: &Agent) -> bool {
    agent.take_off.q1.net.layer_norm()
}

/// Every parameter of the agent, with its checkpoint name.
fn params(agent: &Agent) -> Vec<Param> {
    let mut out = Vec::new();
    for sac in [&agent.take_off, &agent.flight_landing] {
        for net in [&sac.actor.net, &sac.q1.net, &sac.q2.net, &sac.q1_target.net, &sac.q2_target.net] {
            out.extend(net.params().into_iter().cloned());
        }
        if let Some(avg) = &sac.actor_avg {
            out.extend(avg.net.params().into_iter().cloned());
        }
        out.push(Param { name: format!("{}/log_alpha", sac.name), var: sac.log_alpha.clone() });
    }
    if let Some(icm) = &agent.icm {
        out.extend(icm.forward_model.params().into_iter().cloned());
        out.extend(icm.inverse_model.params().into_iter().cloned());
    }
    out
}

fn optimizers(agent: &mut Agent) -> Vec<(String, &mut Adam)> {
    let mut out: Vec<(String, &mut Adam)> = Vec::new();
    let Agent { take_off, flight_landing, icm, .. } = agent;
    for sac in [take_off, flight_landing] {
        let Sac { name, opt_actor, opt_critic, opt_alpha, .. } = sac;
        out.push((format!("{name}/opt_actor"), opt_actor));
        out.push((format!("{name}/opt_critic"), opt_critic));
        out.push((format!("{name}/opt_alpha"), opt_alpha));
    }
    if let Some(icm) = icm {
        out.push(("icm/opt".to_string(), &mut icm.opt));
    }
    out
}

/// Writes the whole training state to `path` atomically (`tgpo_proto::fsx::write_atomic`).
pub fn save(agent: &mut Agent, path: &Path) -> Result<()> {
    let bytes = agent_bytes(agent)?;
    tgpo_proto::fsx::write_atomic(path, &bytes)
        .map_err(|e| LearnerError::Checkpoint { file: path.to_path_buf(), message: e.to_string() })
}

/// The whole training state as safetensors bytes (what [`load`] reads).
pub fn agent_bytes(agent: &mut Agent) -> Result<Vec<u8>> {
    let dev = agent.dev.clone();
    let mut map: HashMap<String, Tensor> = HashMap::new();
    for p in params(agent) {
        map.insert(p.name.clone(), p.var.as_detached_tensor());
    }
    let counters = [("updates", agent.updates), ("take_off/updates", agent.take_off.updates)];
    for (name, v) in counters.into_iter().chain([("flight_landing/updates", agent.flight_landing.updates)]) {
        map.insert(format!("counter/{name}"), bytes_tensor(&v.to_le_bytes(), &dev)?);
    }
    for sac in [&agent.take_off, &agent.flight_landing] {
        map.insert(format!("rng/{}", sac.name), bytes_tensor(&rng_bytes(&sac.rng), &dev)?);
    }
    map.insert(LAYER_NORM_KEY.into(), bytes_tensor(&[critic_layer_norm(agent) as u8], &dev)?);
    for (name, opt) in optimizers(agent) {
        map.insert(format!("{name}/t"), bytes_tensor(&opt.t.to_le_bytes(), &dev)?);
        for (i, p) in opt.params.iter().enumerate() {
            map.insert(format!("{name}/m/{}", p.name), opt.m[i].clone());
            map.insert(format!("{name}/v/{}", p.name), opt.v[i].clone());
        }
    }
    safetensors::serialize(&map, None).map_err(|e| LearnerError::Weights(e.to_string()))
}

/// Restores a checkpoint into an agent of the same shapes. A missing tensor or one of another
/// shape is an error naming the tensor (and both shapes); nothing is changed then.
pub fn load(agent: &mut Agent, path: &Path) -> Result<()> {
    let data = std::fs::read(path)
        .map_err(|e| LearnerError::Checkpoint { file: path.to_path_buf(), message: e.to_string() })?;
    load_bytes(agent, &data, path)
}

/// A checkpoint's tensors, read by name with their expected shapes.
struct Saved {
    map: std::collections::HashMap<String, Tensor>,
    file: std::path::PathBuf,
}

impl Saved {
    fn get(&self, name: &str, expected: &[usize]) -> Result<Tensor> {
        let t = self
            .map
            .get(name)
            .ok_or_else(|| LearnerError::Missing { file: self.file.clone(), tensor: name.into() })?;
        if t.dims() != expected {
            return Err(LearnerError::Shape {
                file: self.file.clone(),
                tensor: name.into(),
                expected: expected.to_vec(),
                found: t.dims().to_vec(),
            });
        }
        Ok(t.clone())
    }

    fn get_u64(&self, name: &str) -> Result<u64> {
        let b = self.get(name, &[8])?.to_vec1::<u8>()?;
        let missing = || LearnerError::Missing { file: self.file.clone(), tensor: name.into() };
        Ok(u64::from_le_bytes(b.try_into().map_err(|_| missing())?))
    }

    /// The saved critics' layer norm must be this config's.
    fn check_layer_norm(&self, agent: &Agent) -> Result<()> {
        let saved_ln = match self.map.get(LAYER_NORM_KEY) {
            Some(t) => t.to_vec1::<u8>()?.first().is_some_and(|v| *v != 0),
            None => false,
        };
        if saved_ln == critic_layer_norm(agent) {
            return Ok(());
        }
        Err(LearnerError::Checkpoint {
            file: self.file.clone(),
            message: format!(
                "its critics were trained with sac.critic_layer_norm = {saved_ln}, this config says {}",
                critic_layer_norm(agent)
            ),
        })
    }
}

/// Everything a checkpoint restores, read and checked before anything of the agent changes.
struct Restored {
    values: Vec<Tensor>,
    rngs: Vec<rand_chacha::ChaCha8Rng>,
    counters: [u64; 3],
    /// Per optimizer: its step and each parameter's (m, v).
    moments: Vec<(u64, Vec<(Tensor, Tensor)>)>,
}

fn read_all(agent: &mut Agent, saved: &Saved) -> Result<Restored> {
    saved.check_layer_norm(agent)?;
    let values =
        params(agent).iter().map(|p| saved.get(&p.name, p.var.dims())).collect::<Result<Vec<_>>>()?;
    let mut rngs = Vec::new();
    for sac in [&agent.take_off, &agent.flight_landing] {
        let name = format!("rng/{}", sac.name);
        let b = saved.get(&name, &[56])?.to_vec1::<u8>()?;
        rngs.push(
            rng_from_bytes(&b)
                .ok_or_else(|| LearnerError::Missing { file: saved.file.clone(), tensor: name })?,
        );
    }
    let counters = [
        saved.get_u64("counter/updates")?,
        saved.get_u64("counter/take_off/updates")?,
        saved.get_u64("counter/flight_landing/updates")?,
    ];
    let mut moments = Vec::new();
    for (name, opt) in optimizers(agent) {
        let t = saved.get_u64(&format!("{name}/t"))?;
        let mut mv = Vec::new();
        for p in &opt.params {
            mv.push((
                saved.get(&format!("{name}/m/{}", p.name), p.var.dims())?,
                saved.get(&format!("{name}/v/{}", p.name), p.var.dims())?,
            ));
        }
        moments.push((t, mv));
    }
    Ok(Restored { values, rngs, counters, moments })
}

/// [`load`] of a checkpoint's bytes (`path` names it in errors). Any bytes restore the agent
/// or give an error, never a panic (the `agent_checkpoint` fuzz target).
pub fn load_bytes(agent: &mut Agent, data: &[u8], path: &Path) -> Result<()> {
    let file = path.to_path_buf();
    let map = candle_core::safetensors::load_buffer(data, &agent.dev)
        .map_err(|e| LearnerError::Checkpoint { file: file.clone(), message: e.to_string() })?;
    // Check everything before changing anything.
    let r = read_all(agent, &Saved { map, file })?;
    for (p, v) in params(agent).iter().zip(r.values) {
        p.var.set(&v.to_dtype(DType::F32)?)?;
    }
    for ((_, opt), (t, mv)) in optimizers(agent).into_iter().zip(r.moments) {
        opt.t = t;
        for (i, (m, v)) in mv.into_iter().enumerate() {
            opt.m[i] = m.to_dtype(DType::F32)?;
            opt.v[i] = v.to_dtype(DType::F32)?;
        }
    }
    let mut rngs = r.rngs.into_iter();
    agent.take_off.rng = rngs.next().expect("two generators were read");
    agent.flight_landing.rng = rngs.next().expect("two generators were read");
    [agent.updates, agent.take_off.updates, agent.flight_landing.updates] = r.counters;
    Ok(())
}

/// The actors' weights blob: safetensors bytes of the two policies, with the version and
/// format, the run's start and the run's id in its metadata (read by
/// `tgpo_proto::policy::PolicySet::from_blob`).
pub fn policy_blob(agent: &Agent, version: u64, incarnation: u32, run_id: &str) -> Result<Vec<u8>> {
    let mut tensors: Vec<(String, Vec<u8>, Vec<usize>)> = Vec::new();
    for sac in [&agent.take_off, &agent.flight_landing] {
        // The policy's values under the actor's names: the layout actors read.
        for (p, v) in sac.actor.net.params().into_iter().zip(sac.policy().net.params()) {
            let t = v.var.as_detached_tensor();
            let v = t.flatten_all()?.to_vec1::<f32>()?;
            let bytes: Vec<u8> = v.iter().flat_map(|x| x.to_le_bytes()).collect();
            tensors.push((p.name.clone(), bytes, t.dims().to_vec()));
        }
    }
    let views: Vec<(String, safetensors::tensor::TensorView)> = tensors
        .iter()
        .map(|(n, b, s)| {
            let view = safetensors::tensor::TensorView::new(safetensors::Dtype::F32, s.clone(), b)
                .map_err(|e| LearnerError::Weights(e.to_string()))?;
            Ok((n.clone(), view))
        })
        .collect::<Result<_>>()?;
    let meta = HashMap::from([
        ("format".to_string(), POLICY_FORMAT.to_string()),
        ("version".to_string(), version.to_string()),
        ("incarnation".to_string(), incarnation.to_string()),
        ("run_id".to_string(), run_id.to_string()),
    ]);
    safetensors::serialize(views, Some(meta)).map_err(|e| LearnerError::Weights(e.to_string()))
}
