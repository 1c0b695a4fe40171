//! Asking the model for a JSON answer: validation, one corrective retry, the
//! deterministic fallback and the run log that records which one was used.

use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::sync::Mutex;

use serde_json::{Value, json};

use super::client::{ChatRequest, VlmClient, json_in};
use super::prompts::Template;

/// What one question ended with.
#[derive(Debug, Clone, PartialEq)]
pub enum Asked<T> {
    /// The model's answer, valid at the first try or after the retry.
    Model(T),
    /// The model could not give a valid answer; the caller uses its deterministic
    /// default. The reason is in the run log.
    Fallback(String),
}

impl<T> Asked<T> {
    /// The answer, or `default()` on fallback.
    pub fn or_else(self, default: impl FnOnce() -> T) -> T {
        match self {
            Asked::Model(t) => t,
            Asked::Fallback(_) => default(),
        }
    }
}

/// Counters of a run log.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct LogCounts {
    /// Answers valid at the first try.
    pub model: u64,
    /// Answers valid after the corrective retry.
    pub retried: u64,
    /// Questions that fell back to the deterministic default.
    pub fallbacks: u64,
}

/// The run log of model calls: one JSON line per question that needed a retry or a
/// fallback (`{"seam", "prompt", "outcome", "reason"}`), plus counters. Never holds
/// the API key, images or whole prompts.
#[derive(Debug, Default)]
pub struct RunLog {
    path: Option<PathBuf>,
    inner: Mutex<(LogCounts, Vec<Value>)>,
}

impl RunLog {
    /// A log kept in memory only.
    #[cfg(test)]
    pub fn memory() -> Self {
        RunLog::default()
    }

    /// A log that also appends its lines to `path`.
    pub fn to_file(path: &Path) -> Self {
        RunLog {
            path: Some(path.to_path_buf()),
            inner: Mutex::default(),
        }
    }

    /// Counters so far.
    pub fn counts(&self) -> LogCounts {
        self.inner
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
            .0
    }

    /// The events so far.
    #[cfg(test)]
    pub fn events(&self) -> Vec<Value> {
        self.inner
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
            .1
            .clone()
    }

    fn record(&self, seam: &str, prompt: &Template, outcome: &str, reason: &str) {
        let mut g = self
            .inner
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner);
        match outcome {
            "model" => g.0.model += 1,
            "retried" => g.0.retried += 1,
            _ => g.0.fallbacks += 1,
        }
        if outcome == "model" {
            return;
        }
        let line = json!({
            "seam": seam,
            "prompt": prompt.id(),
            "outcome": outcome,
            "reason": reason,
        });
        if let Some(p) = &self.path {
            // The log is advisory: a full disk must not stop exploration.
            if let Ok(mut f) = std::fs::OpenOptions::new()
                .create(true)
                .append(true)
                .open(p)
            {
                let _ = writeln!(f, "{line}");
            }
        }
        g.1.push(line);
    }
}

/// A model with its run log: what the seam implementations hold.
#[derive(Debug)]
pub struct Vlm {
    /// The HTTP client.
    pub client: VlmClient,
    /// Where retries and fallbacks are recorded.
    pub log: RunLog,
}

impl Vlm {
    /// A model backend.
    pub fn new(client: VlmClient, log: RunLog) -> Self {
        Vlm { client, log }
    }

    /// What the model did so far, for a command's `--json` summary: `requests`,
    /// `cache_hits`, `http_retries`, `answers` (valid at the first try),
    /// `answers_after_retry` and `fallbacks`.
    pub fn summary(&self) -> Value {
        let (s, c) = (self.client.stats(), self.log.counts());
        serde_json::json!({
            "requests": s.requests,
            "cache_hits": s.cache_hits,
            "http_retries": s.retries,
            "answers": c.model,
            "answers_after_retry": c.retried,
            "fallbacks": c.fallbacks,
        })
    }

    /// [`Vlm::summary`] as one line for a command's text output: `role` names the seam
    /// and `fallback` who answered when the model could not.
    pub fn summary_line(&self, role: &str, fallback: &str) -> String {
        let (s, c) = (self.client.stats(), self.log.counts());
        format!(
            "{role}: {} model requests ({} from the cache, {} HTTP retries); {} answers used, {} after the corrective retry, {} fell back to {fallback} (see vlm_log.jsonl)",
            s.requests, s.cache_hits, s.retries, c.model, c.retried, c.fallbacks
        )
    }

    /// Asks `prompt` (already rendered into `text`) with `images`, and reads the JSON
    /// answer with `parse`. A bad answer (not JSON, a missing field, an out-of-range
    /// value: whatever `parse` rejects) is asked once more, with the reason; a second
    /// bad answer, or a transport failure, is a [`Asked::Fallback`].
    pub fn ask<T>(
        &self,
        seam: &str,
        prompt: &Template,
        text: String,
        images: Vec<Vec<u8>>,
        parse: impl Fn(&Value) -> Result<T, String>,
    ) -> Asked<T> {
        let req = ChatRequest {
            system: prompt.system().map(str::to_string),
            text,
            images,
            history: Vec::new(),
            free_text: false,
        };
        self.ask_with(seam, prompt, req, |answer: &str| -> Result<T, String> {
            let v = json_in(answer).ok_or_else(|| "the answer is not JSON".to_string())?;
            parse(&v)
        })
    }

    /// Like [`Vlm::ask`] for a prepared request whose answer `check` reads as text
    /// (an agent's `Thought:`/`Action:`/`<tool_call>` answer).
    pub fn ask_with<T>(
        &self,
        seam: &str,
        prompt: &Template,
        req: ChatRequest,
        check: impl Fn(&str) -> Result<T, String>,
    ) -> Asked<T> {
        let first = match self.client.chat(&req) {
            Ok(a) => a,
            Err(e) => {
                let reason = e.to_string();
                self.log.record(seam, prompt, "fallback", &reason);
                return Asked::Fallback(reason);
            }
        };
        let reason = match check(&first) {
            Ok(t) => {
                self.log.record(seam, prompt, "model", "");
                return Asked::Model(t);
            }
            Err(r) => r,
        };
        let shown: String = first.chars().take(400).collect();
        let retry = ChatRequest {
            history: vec![
                ("user".into(), req.text.clone()),
                ("assistant".into(), shown),
            ],
            text: format!(
                "Your answer could not be used: {reason}. Answer again in exactly the format the \
                 first message asks for, nothing else."
            ),
            ..req
        };
        match self
            .client
            .chat(&retry)
            .map_err(|e| e.to_string())
            .and_then(|a| check(&a))
        {
            Ok(t) => {
                self.log.record(seam, prompt, "retried", &reason);
                Asked::Model(t)
            }
            Err(second) => {
                let why = format!("{reason}; after a retry: {second}");
                self.log.record(seam, prompt, "fallback", &why);
                Asked::Fallback(why)
            }
        }
    }
}
