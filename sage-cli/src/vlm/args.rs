//! The `--vlm-*` flags shared by the commands that can use a model.

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Duration;

use anyhow::Context as _;

use sage_eval::{Agent, NoPriorAgent, PromptVariant};

use super::ask::{RunLog, Vlm};
use super::client::{ApiKey, VlmClient, VlmConfig};
use super::seams::VlmAgent;

/// Flags of the OpenAI-compatible model backend (`#[command(flatten)]` them).
///
/// Example with a local vLLM server:
/// `vllm serve Qwen/Qwen2.5-VL-7B-Instruct --port 8000` then
/// `--vlm-url http://127.0.0.1:8000/v1 --vlm-model Qwen/Qwen2.5-VL-7B-Instruct`.
#[derive(Debug, Clone, clap::Args)]
#[allow(clippy::struct_field_names)] // the flags are `--vlm-*`; clap names them from the fields
pub struct VlmArgs {
    /// Base URL of an OpenAI-compatible API (`.../v1`) [env: SAGE_VLM_URL].
    #[arg(long, value_name = "URL")]
    pub vlm_url: Option<String>,
    /// Model name as the server knows it [env: SAGE_VLM_MODEL].
    #[arg(long, value_name = "NAME")]
    pub vlm_model: Option<String>,
    /// API key [env: SAGE_VLM_API_KEY]; prefer the environment variable, which stays
    /// out of shell history and process lists. Never written to logs, caches or reports.
    #[arg(long, value_name = "KEY", value_parser = parse_key)]
    pub vlm_api_key: Option<ApiKey>,
    /// Seconds one HTTP attempt may take.
    #[arg(long, default_value_t = 60.0, value_name = "SECONDS")]
    pub vlm_timeout: f64,
    /// Attempts after the first on timeouts, connection errors, 429 and 5xx.
    #[arg(long, default_value_t = 2, value_name = "N")]
    pub vlm_retries: u32,
    /// Response cache directory (reruns are free and repeatable); default
    /// `.sage-cache/vlm` under the output folder.
    #[arg(long, value_name = "DIR")]
    pub vlm_cache: Option<PathBuf>,
    /// Read prompt templates from DIR (same file names as `prompts/`) instead of the
    /// built-in ones.
    #[arg(long, value_name = "DIR")]
    pub vlm_prompts: Option<PathBuf>,
    /// Do not send `response_format: json_object` (for servers that reject it).
    #[arg(long)]
    pub vlm_no_json_mode: bool,
}

/// Wraps the key at once, so that not even a `{:?}` of the arguments shows it.
#[allow(clippy::unnecessary_wraps)] // clap's value-parser signature
fn parse_key(s: &str) -> Result<ApiKey, String> {
    Ok(ApiKey::new(s.trim()))
}

/// `--vlm-variant` value parser.
pub fn parse_variant(s: &str) -> Result<PromptVariant, String> {
    PromptVariant::parse(s)
        .ok_or_else(|| format!("{s:?}: expected direct, nocot, fullcot or partcot"))
}

impl VlmArgs {
    /// A flag's value, else the environment variable's (ignored when empty).
    fn flag_or_env(flag: Option<&String>, var: &str) -> Option<String> {
        flag.cloned()
            .or_else(|| std::env::var(var).ok())
            .filter(|v| !v.trim().is_empty())
    }

    fn url(&self) -> Option<String> {
        Self::flag_or_env(self.vlm_url.as_ref(), "SAGE_VLM_URL")
    }

    /// The backend, its cache under `out` unless `--vlm-cache` says otherwise, and its
    /// run log at `out/vlm_log.jsonl`.
    pub fn build(&self, out: &Path) -> anyhow::Result<Vlm> {
        let url = self
            .url()
            .context("no model endpoint: pass --vlm-url URL or set SAGE_VLM_URL")?;
        let model = Self::flag_or_env(self.vlm_model.as_ref(), "SAGE_VLM_MODEL")
            .context("no model name: pass --vlm-model NAME or set SAGE_VLM_MODEL")?;
        if !(self.vlm_timeout.is_finite() && self.vlm_timeout > 0.0) {
            anyhow::bail!(
                "--vlm-timeout {}: expected a positive number of seconds",
                self.vlm_timeout
            );
        }
        let key = match &self.vlm_api_key {
            Some(k) => k.clone(),
            None => ApiKey::new(std::env::var("SAGE_VLM_API_KEY").unwrap_or_default().trim()),
        };
        let mut cfg = VlmConfig::new(url, model, key);
        cfg.timeout = Duration::from_secs_f64(self.vlm_timeout);
        cfg.retries = self.vlm_retries;
        cfg.json_mode = !self.vlm_no_json_mode;
        cfg.cache_dir = Some(
            self.vlm_cache
                .clone()
                .unwrap_or_else(|| out.join(".sage-cache").join("vlm")),
        );
        Ok(Vlm::new(
            VlmClient::new(cfg),
            RunLog::to_file(&out.join("vlm_log.jsonl")),
        ))
    }

    /// The backend for a command that writes the file `out`: its cache and run log go
    /// into `out`'s folder (created when missing), unless `--vlm-cache` says otherwise.
    /// `flag` (such as `--teacher vlm`) names the choice in errors.
    pub fn build_next_to(&self, out: &Path, flag: &str) -> anyhow::Result<Vlm> {
        self.build_in(folder_of(out), flag)
    }

    /// The backend for a command that writes into the folder `dir` (created when
    /// missing): its cache and run log go there, unless `--vlm-cache` says otherwise.
    pub fn build_in(&self, dir: &Path, flag: &str) -> anyhow::Result<Vlm> {
        std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
        self.build(dir).context(flag.to_string())
    }
}

/// The folder holding the file `path` (`.` for a bare file name).
fn folder_of(path: &Path) -> &Path {
    path.parent()
        .filter(|d| !d.as_os_str().is_empty())
        .unwrap_or_else(|| Path::new("."))
}

/// The flags of the model agent (`--agent vlm`): the backend's, and the prompt
/// variant the model answers in.
#[derive(Debug, Clone, clap::Args)]
pub struct AgentVlmArgs {
    #[command(flatten)]
    pub vlm: VlmArgs,
    /// Prompt variant the model agent answers in: direct, nocot, fullcot or partcot
    /// (offline, the one its test set was built for). Read only with the vlm agent.
    #[arg(long, default_value = "fullcot", value_parser = parse_variant, value_name = "VARIANT")]
    pub vlm_variant: PromptVariant,
}

impl AgentVlmArgs {
    /// The backend of an online run when it uses the model agent (`used`), one for all
    /// its episodes: cache and run log in `out`, which such a run must have. `flag`
    /// (`--agent vlm`, `--agents vlm`) names the choice in errors.
    pub fn online_model(
        &self,
        used: bool,
        out: Option<&Path>,
        flag: &str,
    ) -> anyhow::Result<Option<Arc<Vlm>>> {
        if !used {
            return Ok(None);
        }
        let out =
            out.with_context(|| format!("{flag} needs --out DIR (the model's cache and log)"))?;
        Ok(Some(Arc::new(self.vlm.build_in(out, flag)?)))
    }

    /// `sage eval agent --agent vlm`: the model agent for the test set `test`
    /// (`DIR/test_samples.jsonl`), and its backend. The response cache and the run log
    /// (`vlm_log.jsonl`) go next to the predictions file `out` unless `--vlm-cache` says
    /// otherwise; the no-prior reference agent answers the steps the model cannot.
    pub fn offline_agent(
        &self,
        test: &Path,
        out: &Path,
    ) -> anyhow::Result<(Box<dyn Agent>, Arc<Vlm>)> {
        let dataset = folder_of(test);
        let vlm = Arc::new(self.vlm.build_next_to(out, "--agent vlm")?);
        let agent = VlmAgent::new(
            Arc::clone(&vlm),
            self.vlm_variant,
            dataset,
            Box::new(NoPriorAgent),
            self.vlm.vlm_prompts.as_deref(),
        )?;
        Ok((Box::new(agent), vlm))
    }

    /// `sage eval online --agent vlm`: the model agent of one episode (one per episode,
    /// all sharing `vlm`); the no-prior reference agent answers the steps the model
    /// cannot.
    pub fn online_agent(&self, vlm: &Arc<Vlm>) -> anyhow::Result<Box<dyn Agent>> {
        // Online prompts carry the simulator's screenshot, not files of a dataset folder.
        let agent = VlmAgent::new(
            Arc::clone(vlm),
            self.vlm_variant,
            Path::new("."),
            Box::new(NoPriorAgent),
            self.vlm.vlm_prompts.as_deref(),
        )?;
        Ok(Box::new(agent))
    }
}

#[cfg(test)]
mod tests {
    use clap::Parser as _;

    use super::*;

    #[derive(Debug, clap::Parser)]
    struct Cli {
        #[command(flatten)]
        vlm: VlmArgs,
    }

    #[test]
    fn flags_parse_and_the_key_never_prints() {
        let cli = Cli::try_parse_from([
            "t",
            "--vlm-url",
            "http://127.0.0.1:9/v1",
            "--vlm-model",
            "m",
            "--vlm-api-key",
            "sk-flag-SECRET-42",
        ])
        .unwrap();
        assert!(!format!("{cli:?}").contains("sk-flag-SECRET-42"));
        let dir = tempfile::tempdir().unwrap();
        let vlm = cli.vlm.build(dir.path()).unwrap();
        assert!(!format!("{vlm:?}").contains("sk-flag-SECRET-42"));
        assert_eq!(vlm.client.config().model, "m");
        assert!(Cli::try_parse_from(["t", "--vlm-timeout", "soon"]).is_err());
        assert_eq!(parse_variant("partcot"), Ok(PromptVariant::PartCot));
        assert!(parse_variant("fancy").is_err());
    }
}
