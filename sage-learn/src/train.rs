//! The training regimes and the training loop.

use std::fmt;
use std::str::FromStr;

use candle_core::{D, Device, Tensor};
use candle_nn::Optimizer;
use rand::SeedableRng;
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;
use sage_perturb::Reliability;
use serde::{Deserialize, Serialize};

use crate::error::{LearnError, Result};
use crate::example::Record;
use crate::features::{CAND_DIM, CTX_DIM, Featurized, STEP_DIM, featurize, positives};
use crate::model::{Batch, MODEL_FORMAT_VERSION, Model, ModelConfig};

/// What the model is trained on: the paper's three regimes differ only in the data.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Regime {
    /// Every training step with the prior removed from the input; the target is the
    /// action.
    NoPrior,
    /// Only steps whose prior is clean (stated decision FOLLOW, or no decision stated:
    /// a dataset built with T0 only), the target is the action only (the paper's SFT).
    SftClean,
    /// Every step with its prior (the D_Pi mixture), targets the action and the
    /// reliability decision (the paper's method).
    Sage,
}

impl Regime {
    /// All three, in table order.
    pub const ALL: [Regime; 3] = [Regime::NoPrior, Regime::SftClean, Regime::Sage];

    /// `no-prior`, `sft-clean`, `sage`.
    pub fn as_str(self) -> &'static str {
        match self {
            Regime::NoPrior => "no-prior",
            Regime::SftClean => "sft-clean",
            Regime::Sage => "sage",
        }
    }

    /// Whether the model reads the prior.
    pub fn reads_prior(self) -> bool {
        self != Regime::NoPrior
    }

    /// Whether the model states a reliability decision.
    pub fn states_decision(self) -> bool {
        self == Regime::Sage
    }
}

impl fmt::Display for Regime {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

impl FromStr for Regime {
    type Err = String;
    fn from_str(s: &str) -> std::result::Result<Self, Self::Err> {
        Regime::ALL
            .into_iter()
            .find(|r| r.as_str() == s.trim())
            .ok_or_else(|| format!("unknown regime `{s}` (expected no-prior, sft-clean or sage)"))
    }
}

/// Settings of a training run.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TrainConfig {
    /// The regime.
    pub regime: Regime,
    /// Seed of the initial weights and the batch order.
    pub seed: u64,
    /// Passes over the data.
    pub epochs: usize,
    /// Steps per batch.
    pub batch: usize,
    /// AdamW learning rate.
    pub lr: f64,
    /// AdamW weight decay.
    pub weight_decay: f64,
    /// Hidden width of the candidate scorer.
    pub hidden: usize,
    /// Hidden width of the reliability head.
    pub rel_hidden: usize,
    /// Weight of the reliability loss (regime `sage` only).
    pub rel_weight: f32,
    /// Worker threads of the matrix products (results do not depend on it: candle's
    /// CPU matmul splits outputs, not sums, over threads; fixed for the record).
    pub threads: usize,
}

impl Default for TrainConfig {
    fn default() -> Self {
        TrainConfig {
            regime: Regime::Sage,
            seed: 0,
            epochs: 5,
            batch: 32,
            lr: 3e-3,
            weight_decay: 1e-4,
            hidden: 64,
            rel_hidden: 32,
            rel_weight: 1.0,
            threads: 1,
        }
    }
}

impl TrainConfig {
    /// Checks the settings.
    pub fn validate(&self) -> Result<()> {
        let bad = |m: &str| Err(LearnError::Config(m.to_string()));
        if self.epochs == 0 {
            return bad("epochs must be at least 1");
        }
        if self.batch == 0 {
            return bad("batch must be at least 1");
        }
        if !(self.lr.is_finite() && self.lr > 0.0) {
            return bad("learning rate must be positive");
        }
        if self.hidden == 0 || self.rel_hidden == 0 {
            return bad("hidden widths must be positive");
        }
        if self.threads == 0 {
            return bad("threads must be at least 1");
        }
        Ok(())
    }
}

/// One training example after the regime's selection.
#[derive(Clone, Debug)]
pub struct TrainExample {
    /// Features.
    pub features: Featurized,
    /// Indices of the candidates that match the target.
    pub positives: Vec<usize>,
    /// The reliability target (0 FOLLOW, 1 PARTIAL, 2 IGNORE), regime `sage` only.
    pub decision: Option<u32>,
    /// Per prior step, whether the answer lists it as trusted (1) or not (0); with the
    /// decision, regime `sage` only.
    pub trusted: Option<Vec<f32>>,
}

/// What [`prepare`] kept and why the rest was left out.
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize)]
pub struct Prepared {
    /// Records read.
    pub records: usize,
    /// Kept for training.
    pub kept: usize,
    /// Left out by the regime (sft-clean: a prior that is not clean).
    pub not_in_regime: usize,
    /// Left out because no candidate action carries out the target (e.g. `open`).
    pub no_candidate: usize,
}

fn class(r: Reliability) -> u32 {
    match r {
        Reliability::Follow => 0,
        Reliability::Partial => 1,
        Reliability::Ignore => 2,
    }
}

/// Selects and featurizes the training records for `regime`.
pub fn prepare(records: &[Record], regime: Regime) -> (Vec<TrainExample>, Prepared) {
    let mut out = Vec::with_capacity(records.len());
    let mut st = Prepared {
        records: records.len(),
        ..Prepared::default()
    };
    for r in records {
        let mut ex = r.example.clone();
        match regime {
            Regime::NoPrior => ex.prior = None,
            Regime::SftClean => {
                if r.answer.decision.is_some_and(|d| d != Reliability::Follow) {
                    st.not_in_regime += 1;
                    continue;
                }
            }
            Regime::Sage => {}
        }
        let f = featurize(&ex);
        let pos = positives(&ex, &f.candidates, &r.answer.tool);
        if pos.is_empty() {
            st.no_candidate += 1;
            continue;
        }
        let decision = if regime == Regime::Sage && ex.prior.is_some() {
            r.answer.decision.map(class)
        } else {
            None
        };
        let trusted = decision.map(|_| {
            (0..f.prior_steps())
                .map(|j| f32::from(u8::from(r.answer.trusted.contains(&j))))
                .collect()
        });
        out.push(TrainExample {
            features: f,
            positives: pos,
            decision,
            trusted,
        });
    }
    st.kept = out.len();
    (out, st)
}

/// Progress of training, reported after every batch.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Progress {
    /// Epoch, from 1.
    pub epoch: usize,
    /// Batches done in all epochs.
    pub batches_done: usize,
    /// Batches in all epochs.
    pub batches_total: usize,
    /// Mean loss of this epoch so far.
    pub loss: f32,
}

/// The losses of a run.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct TrainReport {
    /// Mean loss per epoch.
    pub epoch_loss: Vec<f32>,
    /// Examples trained on.
    pub examples: usize,
}

// b, k, l, m, n: batch size, candidates, prior steps and the counts of targets.
#[allow(clippy::many_single_char_names)]
fn batch_loss(model: &Model, items: &[&TrainExample], rel_weight: f32) -> Result<Tensor> {
    let feats: Vec<&Featurized> = items.iter().map(|e| &e.features).collect();
    let (batch, k) = Batch::new(&feats)?;
    let (logp, rel, trust) = model.forward(&batch)?;
    let b = items.len();
    let mut pos = vec![-1e9f32; b * k];
    for (i, e) in items.iter().enumerate() {
        for &p in &e.positives {
            pos[i * k + p] = 0.0;
        }
    }
    let pos = Tensor::from_vec(pos, (b, k), &Device::Cpu)?;
    // -log of the probability mass on the candidates that match the target.
    let action = (logp + pos)?.log_sum_exp(D::Minus1)?.neg()?.mean_all()?;
    let mut onehot = vec![0.0f32; b * 3];
    let mut n = 0usize;
    for (i, e) in items.iter().enumerate() {
        if let Some(c) = e.decision {
            onehot[i * 3 + c as usize] = 1.0;
            n += 1;
        }
    }
    if n == 0 || rel_weight == 0.0 {
        return Ok(action);
    }
    let onehot = Tensor::from_vec(onehot, (b, 3), &Device::Cpu)?;
    let lr = candle_nn::ops::log_softmax(&rel, D::Minus1)?;
    let rel_loss = ((lr * onehot)?.sum_all()?.neg()? / n as f64)?;
    // Per-step trust: binary cross-entropy on the logits over the real steps of the
    // examples that carry the target, softplus(x) - t x written stably.
    let l = batch.max_steps;
    let mut target = vec![0.0f32; b * l];
    let mut weight = vec![0.0f32; b * l];
    let mut m = 0usize;
    for (i, e) in items.iter().enumerate() {
        if let Some(t) = &e.trusted {
            target[i * l..i * l + t.len()].copy_from_slice(t);
            weight[i * l..i * l + t.len()].fill(1.0);
            m += t.len();
        }
    }
    let mut loss = (action + (rel_loss * f64::from(rel_weight))?)?;
    if m > 0 {
        let target = Tensor::from_vec(target, (b, l), &Device::Cpu)?;
        let weight = Tensor::from_vec(weight, (b, l), &Device::Cpu)?;
        let softplus = (trust.relu()? + ((trust.abs()?.neg()?.exp()? + 1.0)?.log()?))?;
        let bce = (softplus - (&trust * &target)?)?;
        let trust_loss = ((bce * weight)?.sum_all()? / m as f64)?;
        loss = (loss + (trust_loss * f64::from(rel_weight))?)?;
    }
    Ok(loss)
}

/// Trains a fresh model on `examples`. Same examples and config give the same weights.
pub fn train(
    examples: &[TrainExample],
    cfg: &TrainConfig,
    mut progress: impl FnMut(Progress) + Send,
) -> Result<(Model, TrainReport)> {
    cfg.validate()?;
    if examples.is_empty() {
        return Err(LearnError::Empty(format!(
            "regime {} kept no training step",
            cfg.regime
        )));
    }
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(cfg.threads)
        .build()
        .map_err(|e| LearnError::Config(format!("thread pool: {e}")))?;
    pool.install(|| train_in_pool(examples, cfg, &mut progress))
}

fn train_in_pool(
    examples: &[TrainExample],
    cfg: &TrainConfig,
    progress: &mut dyn FnMut(Progress),
) -> Result<(Model, TrainReport)> {
    let mut model = Model::new(ModelConfig {
        format_version: MODEL_FORMAT_VERSION,
        regime: cfg.regime,
        cand_dim: CAND_DIM,
        ctx_dim: CTX_DIM,
        step_dim: STEP_DIM,
        hidden: cfg.hidden,
        rel_hidden: cfg.rel_hidden,
        seed: cfg.seed,
        trained_on: examples.len(),
        epochs: cfg.epochs,
        final_loss: f32::NAN,
    })?;
    let mut opt = candle_nn::AdamW::new(
        model.vars(),
        candle_nn::ParamsAdamW {
            lr: cfg.lr,
            weight_decay: cfg.weight_decay,
            ..candle_nn::ParamsAdamW::default()
        },
    )?;
    let rel_weight = if cfg.regime == Regime::Sage {
        cfg.rel_weight
    } else {
        0.0
    };
    let per_epoch = examples.len().div_ceil(cfg.batch);
    let total = per_epoch * cfg.epochs;
    let mut order: Vec<usize> = (0..examples.len()).collect();
    let mut rng = ChaCha8Rng::seed_from_u64(cfg.seed ^ 0x0b47_c4e5_0000_0002);
    let mut epoch_loss = Vec::with_capacity(cfg.epochs);
    let mut done = 0usize;
    for epoch in 1..=cfg.epochs {
        order.shuffle(&mut rng);
        let mut sum = 0.0f64;
        for (j, chunk) in order.chunks(cfg.batch).enumerate() {
            let items: Vec<&TrainExample> = chunk.iter().map(|&i| &examples[i]).collect();
            let loss = batch_loss(&model, &items, rel_weight)?;
            opt.backward_step(&loss)?;
            sum += f64::from(loss.to_scalar::<f32>()?);
            done += 1;
            progress(Progress {
                epoch,
                batches_done: done,
                batches_total: total,
                loss: (sum / (j + 1) as f64) as f32,
            });
        }
        epoch_loss.push((sum / per_epoch as f64) as f32);
    }
    model.config.final_loss = epoch_loss.last().copied().unwrap_or(f32::NAN);
    Ok((
        model,
        TrainReport {
            epoch_loss,
            examples: examples.len(),
        },
    ))
}

/// Mean loss of `model` on `examples` (no update): what a test compares before and
/// after training.
pub fn mean_loss(model: &Model, examples: &[TrainExample], rel_weight: f32) -> Result<f32> {
    let mut sum = 0.0f64;
    let mut n = 0usize;
    for chunk in examples.chunks(64) {
        let items: Vec<&TrainExample> = chunk.iter().collect();
        sum += f64::from(batch_loss(model, &items, rel_weight)?.to_scalar::<f32>()?)
            * chunk.len() as f64;
        n += chunk.len();
    }
    Ok((sum / n.max(1) as f64) as f32)
}
