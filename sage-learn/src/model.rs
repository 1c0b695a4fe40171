//! The network: a candidate scorer (an MLP over each candidate's features joined with
//! the step's context, softmax over the step's candidates) and a three-way reliability
//! head over the context, built from candle-nn `Linear` layers.

use std::collections::HashMap;
use std::path::Path;

use candle_core::{D, DType, Device, Tensor, Var};
use candle_nn::{Linear, Module};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::error::{LearnError, Result};
use crate::features::{CAND_DIM, CTX_DIM, Featurized, STEP_DIM};
use crate::train::Regime;

/// Version of `model.json`.
pub const MODEL_FORMAT_VERSION: u32 = 3;
/// The weights file of a model folder.
pub const WEIGHTS_FILE: &str = "model.safetensors";
/// The config file of a model folder.
pub const CONFIG_FILE: &str = "model.json";

/// Shape and provenance of a model, saved as `model.json` next to the weights.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ModelConfig {
    /// [`MODEL_FORMAT_VERSION`].
    pub format_version: u32,
    /// The training regime.
    pub regime: Regime,
    /// Width of the candidate features (must match this build's featurizer).
    pub cand_dim: usize,
    /// Width of the context features.
    pub ctx_dim: usize,
    /// Width of a prior step's features (the trust head).
    #[serde(default)]
    pub step_dim: usize,
    /// Hidden width of the candidate scorer.
    pub hidden: usize,
    /// Hidden width of the reliability head and of the per-step trust head.
    pub rel_hidden: usize,
    /// Seed of the initial weights and the batch order.
    pub seed: u64,
    /// Training examples used, and the epochs run (for the record).
    pub trained_on: usize,
    /// Epochs run.
    pub epochs: usize,
    /// Mean training loss of the last epoch.
    pub final_loss: f32,
}

/// Names of the weight tensors, in a fixed order.
const NAMES: [&str; 14] = [
    "cand1.weight",
    "cand1.bias",
    "cand2.weight",
    "cand2.bias",
    "cand_out.weight",
    "cand_out.bias",
    "rel1.weight",
    "rel1.bias",
    "rel_out.weight",
    "rel_out.bias",
    "trust1.weight",
    "trust1.bias",
    "trust_out.weight",
    "trust_out.bias",
];

/// What the network says about one step.
#[derive(Clone, Debug, PartialEq)]
pub struct Prediction {
    /// Index of the best candidate (the first on ties).
    pub best: usize,
    /// FOLLOW, PARTIAL, IGNORE probabilities.
    pub reliability: [f32; 3],
    /// Per step of the shown prior, the probability that it still holds.
    pub trust: Vec<f32>,
}

/// The network and its weights.
#[derive(Debug)]
pub struct Model {
    /// Its config.
    pub config: ModelConfig,
    vars: Vec<Var>,
}

/// A batch of featurized steps, padded to the most candidates in it.
pub(crate) struct Batch {
    /// `[B, K, CAND_DIM]`.
    pub cand: Tensor,
    /// `[B, CTX_DIM]`.
    pub ctx: Tensor,
    /// `[B, K]`: 0 for real candidates, -1e9 for padding.
    pub mask: Tensor,
    /// `[B, L, STEP_DIM]`: the prior steps, padded to the longest prior (L >= 1).
    pub steps: Tensor,
    /// L.
    pub max_steps: usize,
}

impl Batch {
    // b, k, l: batch size, candidates, prior steps, as the tensor shapes name them.
    #[allow(clippy::many_single_char_names)]
    pub(crate) fn new(items: &[&Featurized]) -> Result<(Batch, usize)> {
        let b = items.len();
        let k = items
            .iter()
            .map(|f| f.candidates.len())
            .max()
            .unwrap_or(1)
            .max(1);
        let mut cand = vec![0.0f32; b * k * CAND_DIM];
        let mut ctx = Vec::with_capacity(b * CTX_DIM);
        let mut mask = vec![-1e9f32; b * k];
        let l = items
            .iter()
            .map(|f| f.prior_steps())
            .max()
            .unwrap_or(1)
            .max(1);
        let mut steps = vec![0.0f32; b * l * STEP_DIM];
        for (i, f) in items.iter().enumerate() {
            let n = f.candidates.len();
            cand[i * k * CAND_DIM..i * k * CAND_DIM + n * CAND_DIM].copy_from_slice(&f.cand);
            ctx.extend_from_slice(&f.ctx);
            mask[i * k..i * k + n].fill(0.0);
            let m = f.prior_steps();
            steps[i * l * STEP_DIM..i * l * STEP_DIM + m * STEP_DIM].copy_from_slice(&f.steps);
        }
        let dev = &Device::Cpu;
        Ok((
            Batch {
                cand: Tensor::from_vec(cand, (b, k, CAND_DIM), dev)?,
                ctx: Tensor::from_vec(ctx, (b, CTX_DIM), dev)?,
                mask: Tensor::from_vec(mask, (b, k), dev)?,
                steps: Tensor::from_vec(steps, (b, l, STEP_DIM), dev)?,
                max_steps: l,
            },
            k,
        ))
    }
}

fn uniform(rng: &mut ChaCha8Rng, out: usize, inp: usize) -> Result<(Tensor, Tensor)> {
    // PyTorch's default for Linear: U(-1/sqrt(in), 1/sqrt(in)) for weights and biases.
    let a = 1.0 / (inp as f32).sqrt();
    let w: Vec<f32> = (0..out * inp).map(|_| rng.random_range(-a..a)).collect();
    let bias: Vec<f32> = (0..out).map(|_| rng.random_range(-a..a)).collect();
    Ok((
        Tensor::from_vec(w, (out, inp), &Device::Cpu)?,
        Tensor::from_vec(bias, out, &Device::Cpu)?,
    ))
}

impl Model {
    /// A fresh model with weights drawn from `config.seed` (candle's CPU generator
    /// cannot be seeded, so the weights are drawn here with ChaCha8).
    pub fn new(config: ModelConfig) -> Result<Model> {
        let mut rng = ChaCha8Rng::seed_from_u64(config.seed ^ 0x5a6e_1ea2_0000_0001);
        let f = config.cand_dim + config.ctx_dim;
        let shapes = [
            (config.hidden, f),
            (config.hidden, config.hidden),
            (1, config.hidden),
            (config.rel_hidden, config.ctx_dim),
            (3, config.rel_hidden),
            (config.rel_hidden, config.step_dim + config.ctx_dim),
            (1, config.rel_hidden),
        ];
        let mut vars = Vec::with_capacity(NAMES.len());
        for (out, inp) in shapes {
            let (w, b) = uniform(&mut rng, out, inp)?;
            vars.push(Var::from_tensor(&w)?);
            vars.push(Var::from_tensor(&b)?);
        }
        Ok(Model { config, vars })
    }

    /// The trainable variables.
    pub(crate) fn vars(&self) -> Vec<Var> {
        self.vars.clone()
    }

    fn linear(&self, i: usize) -> Linear {
        Linear::new(
            self.vars[2 * i].as_tensor().clone(),
            Some(self.vars[2 * i + 1].as_tensor().clone()),
        )
    }

    /// Candidate log-probabilities `[B, K]` (padding at about -1e9), reliability
    /// logits `[B, 3]` (FOLLOW, PARTIAL, IGNORE) and per-step trust logits `[B, L]`.
    pub(crate) fn forward(&self, batch: &Batch) -> Result<(Tensor, Tensor, Tensor)> {
        let (batch_size, candidates, _) = batch.cand.dims3()?;
        let ctx =
            batch
                .ctx
                .unsqueeze(1)?
                .broadcast_as((batch_size, candidates, self.config.ctx_dim))?;
        let input = Tensor::cat(&[&batch.cand, &ctx], 2)?;
        let hidden = self.linear(0).forward(&input)?.relu()?;
        let hidden = self.linear(1).forward(&hidden)?.relu()?;
        let scores = self.linear(2).forward(&hidden)?.squeeze(2)?;
        let scores = (scores + &batch.mask)?;
        let logp = candle_nn::ops::log_softmax(&scores, D::Minus1)?;
        let rel_hidden = self.linear(3).forward(&batch.ctx)?.relu()?;
        let rel = self.linear(4).forward(&rel_hidden)?;
        let l = batch.max_steps;
        let step_ctx =
            batch
                .ctx
                .unsqueeze(1)?
                .broadcast_as((batch_size, l, self.config.ctx_dim))?;
        let step_in = Tensor::cat(&[&batch.steps, &step_ctx], 2)?;
        let trust_hidden = self.linear(5).forward(&step_in)?.relu()?;
        let trust = self.linear(6).forward(&trust_hidden)?.squeeze(2)?;
        Ok((logp, rel, trust))
    }

    /// The best candidate of one step and the reliability probabilities.
    pub fn predict(&self, f: &Featurized) -> Result<(usize, [f32; 3])> {
        let p = self.predict_full(f)?;
        Ok((p.best, p.reliability))
    }

    /// The best candidate, the reliability probabilities and, per prior step, the
    /// probability that the step is still trusted.
    pub fn predict_full(&self, f: &Featurized) -> Result<Prediction> {
        let (batch, _) = Batch::new(&[f])?;
        let (logp, rel, trust) = self.forward(&batch)?;
        let scores: Vec<f32> = logp.squeeze(0)?.to_vec1()?;
        // The first best on ties.
        let mut best = 0;
        for (i, s) in scores.iter().enumerate().take(f.candidates.len()) {
            if *s > scores[best] {
                best = i;
            }
        }
        let p: Vec<f32> = candle_nn::ops::softmax(&rel, D::Minus1)?
            .squeeze(0)?
            .to_vec1()?;
        let trust: Vec<f32> = candle_nn::ops::sigmoid(&trust)?.squeeze(0)?.to_vec1()?;
        Ok(Prediction {
            best,
            reliability: [p[0], p[1], p[2]],
            trust: trust.into_iter().take(f.prior_steps()).collect(),
        })
    }

    /// Writes `model.safetensors` and `model.json` into `dir` (created).
    pub fn save(&self, dir: &Path) -> Result<()> {
        std::fs::create_dir_all(dir).map_err(|e| LearnError::io(dir, e))?;
        let tensors: HashMap<String, Tensor> = NAMES
            .iter()
            .zip(&self.vars)
            .map(|(n, v)| ((*n).to_string(), v.as_tensor().clone()))
            .collect();
        let path = dir.join(WEIGHTS_FILE);
        // Into a temporary file renamed into place: a kill leaves no cut weights.
        let tmp = dir.join(format!(".{WEIGHTS_FILE}.tmp.{}", std::process::id()));
        candle_core::safetensors::save(&tensors, &tmp)
            .map_err(|e| LearnError::Model {
                path: path.clone(),
                message: format!("writing the weights: {e}"),
            })
            .and_then(|()| std::fs::rename(&tmp, &path).map_err(|e| LearnError::io(&path, e)))
            .inspect_err(|_| {
                let _ = std::fs::remove_file(&tmp);
            })?;
        let cfg = dir.join(CONFIG_FILE);
        let text = serde_json::to_string_pretty(&self.config).map_err(|e| LearnError::Model {
            path: cfg.clone(),
            message: e.to_string(),
        })? + "\n";
        sage_graph::write_atomic(&cfg, text.as_bytes()).map_err(|e| LearnError::Model {
            path: cfg.clone(),
            message: e.to_string(),
        })
    }

    /// Reads a model folder written by [`Model::save`], checking every tensor's shape
    /// against the config and the config against this build's features.
    pub fn load(dir: &Path) -> Result<Model> {
        let cfg_path = dir.join(CONFIG_FILE);
        let text = std::fs::read_to_string(&cfg_path).map_err(|e| LearnError::io(&cfg_path, e))?;
        let config: ModelConfig = serde_json::from_str(&text).map_err(|e| LearnError::Model {
            path: cfg_path.clone(),
            message: format!("not a model config: {e}"),
        })?;
        let bad = |message: String| LearnError::Model {
            path: cfg_path.clone(),
            message,
        };
        if config.format_version != MODEL_FORMAT_VERSION {
            return Err(bad(format!(
                "format_version {} (this build reads {MODEL_FORMAT_VERSION})",
                config.format_version
            )));
        }
        if config.cand_dim != CAND_DIM || config.ctx_dim != CTX_DIM || config.step_dim != STEP_DIM {
            return Err(bad(format!(
                "features {}+{}+{} wide; this build computes {CAND_DIM}+{CTX_DIM}+{STEP_DIM}",
                config.cand_dim, config.ctx_dim, config.step_dim
            )));
        }
        if config.hidden == 0 || config.rel_hidden == 0 {
            return Err(bad("hidden widths must be positive".into()));
        }
        let path = dir.join(WEIGHTS_FILE);
        let bytes = std::fs::read(&path).map_err(|e| LearnError::io(&path, e))?;
        let mut tensors =
            candle_core::safetensors::load_buffer(&bytes, &Device::Cpu).map_err(|e| {
                LearnError::Model {
                    path: path.clone(),
                    message: format!("not a safetensors file: {e}"),
                }
            })?;
        let fresh = Model::new(config.clone())?;
        let mut vars = Vec::with_capacity(NAMES.len());
        for (name, want) in NAMES.iter().zip(&fresh.vars) {
            let t = tensors.remove(*name).ok_or_else(|| LearnError::Model {
                path: path.clone(),
                message: format!("tensor `{name}` is missing"),
            })?;
            if t.dims() != want.dims() || t.dtype() != DType::F32 {
                return Err(LearnError::Model {
                    path: path.clone(),
                    message: format!(
                        "tensor `{name}` is {:?} {:?}, the config asks for {:?} F32",
                        t.dims(),
                        t.dtype(),
                        want.dims()
                    ),
                });
            }
            vars.push(Var::from_tensor(&t)?);
        }
        Ok(Model { config, vars })
    }

    /// All weights as one flat vector (for determinism checks).
    pub fn flat_weights(&self) -> Result<Vec<f32>> {
        let mut out = Vec::new();
        for v in &self.vars {
            out.extend(v.as_tensor().flatten_all()?.to_vec1::<f32>()?);
        }
        Ok(out)
    }
}
