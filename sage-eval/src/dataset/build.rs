//! From graphs, perturbed priors and imported episodes to step samples and splits.

use std::collections::{BTreeMap, BTreeSet, HashMap};
use std::io::BufRead;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use rand::Rng;
use rand::seq::SliceRandom;
use sage_graph::{Action, Screen, ScreenId, Transition, UiGraph};
use sage_perturb::{DriftOperator, PERTURBED_FORMAT_VERSION, PerturbedPrior};
use sage_prior::{Prior, PriorStep};

use super::err;
use super::import::ImportedEpisode;
use super::target::{StepAction, action_text, tool_call};
use super::{
    Dataset, DatasetConfig, DatasetResult, NO_PRIOR, ScreenAsset, SplitBy, StepSample, item_rng,
    resolve_inside, slug,
};
use crate::prompt::screen_digest;
use crate::sample::{ModelInput, PromptPrior, ScreenRef, Truth};
use crate::teacher::Checks;

/// Reads `perturbed.jsonl`: one [`PerturbedPrior`] per line (blank lines skipped).
/// Unknown fields are ignored; a bad line is reported with its number and the field.
pub fn read_perturbed(path: &Path) -> DatasetResult<Vec<PerturbedPrior>> {
    // Regular files only: a FIFO or device is refused by name, never opened.
    let file = sage_graph::safe_io::open_regular_io(path).map_err(|e| err::io(path, e))?;
    let mut out = Vec::new();
    for (i, line) in std::io::BufReader::new(file).lines().enumerate() {
        let line = line.map_err(|e| err::io(path, e))?;
        if line.trim().is_empty() {
            continue;
        }
        let bad = |message: String| err::record(path, i + 1, message);
        let r: PerturbedPrior = serde_json::from_str(&line).map_err(|e| bad(e.to_string()))?;
        if r.format_version != PERTURBED_FORMAT_VERSION {
            return Err(bad(format!(
                "field `format_version`: {} is not supported (expected {PERTURBED_FORMAT_VERSION})",
                r.format_version
            )));
        }
        check_record(&r).map_err(bad)?;
        out.push(r);
    }
    Ok(out)
}

/// Field-level consistency of one perturbed record.
fn check_record(r: &PerturbedPrior) -> Result<(), String> {
    if DriftOperator::from_k(r.k) != Some(r.operator) {
        return Err(format!(
            "field `k`: {} does not match operator {:?}",
            r.k, r.operator
        ));
    }
    if let Some(t) = r.trusted.iter().find(|t| **t >= r.prior.steps.len()) {
        return Err(format!(
            "field `trusted`: index {t} is past the prior's {} steps",
            r.prior.steps.len()
        ));
    }
    if r.source.id.is_empty() {
        return Err("field `source.id` is empty".into());
    }
    Ok(())
}

#[derive(Debug)]
struct TaskRecords {
    source: Arc<Prior>,
    by_k: BTreeMap<u8, PerturbedPrior>,
}

/// Collects graphs, perturbed priors and imported episodes, then builds a [`Dataset`].
///
/// ```
/// use sage_eval::{DatasetBuilder, DatasetConfig};
/// let builder = DatasetBuilder::new(DatasetConfig::default());
/// let ds = builder.build().unwrap();
/// assert!(ds.train.is_empty() && ds.test.is_empty());
/// ```
#[derive(Debug)]
pub struct DatasetBuilder<'g> {
    config: DatasetConfig,
    graphs: Vec<(&'g UiGraph, PathBuf)>,
    tasks: BTreeMap<String, TaskRecords>,
    episodes: Vec<ImportedEpisode>,
}

/// One step of a true trajectory before a prior is attached.
struct BaseStep {
    step: usize,
    screen: usize,
    history: Vec<String>,
    action: StepAction,
    edge: Option<u32>,
}

enum UnitKind {
    Graph { graph: usize },
    Imported { episode: usize },
}

struct Unit {
    task: String,
    app: String,
    kind: UnitKind,
}

impl<'g> DatasetBuilder<'g> {
    /// A builder with `config`.
    pub fn new(config: DatasetConfig) -> Self {
        DatasetBuilder {
            config,
            graphs: Vec::new(),
            tasks: BTreeMap::new(),
            episodes: Vec::new(),
        }
    }

    /// Adds a graph; `dir` is the folder of its `graph.json` (screenshots are relative to it).
    /// With one graph, every prior is taken from it; with several, by app package.
    pub fn add_graph(&mut self, graph: &'g UiGraph, dir: impl Into<PathBuf>) -> &mut Self {
        self.graphs.push((graph, dir.into()));
        self
    }

    /// Adds perturbed priors. Records are grouped by task (`source.id`); each task may
    /// have at most one record per operator, all with the same source.
    pub fn add_perturbed(
        &mut self,
        records: impl IntoIterator<Item = PerturbedPrior>,
    ) -> DatasetResult<&mut Self> {
        for (i, r) in records.into_iter().enumerate() {
            check_record(&r).map_err(|message| {
                err::task(
                    &r.source.id,
                    format!("perturbed record {}: {message}", i + 1),
                )
            })?;
            let task = r.source.id.clone();
            let entry = self
                .tasks
                .entry(task.clone())
                .or_insert_with(|| TaskRecords {
                    source: r.source.clone(),
                    by_k: BTreeMap::new(),
                });
            if entry.source != r.source {
                return Err(err::task(
                    &task,
                    format!(
                        "perturbed record {} ({}) has a different `source` than earlier records of the task",
                        i + 1,
                        r.id
                    ),
                ));
            }
            if entry.by_k.contains_key(&r.k) {
                return Err(err::task(
                    &task,
                    format!(
                        "perturbed record {} ({}) repeats operator T{}",
                        i + 1,
                        r.id,
                        r.k
                    ),
                ));
            }
            entry.by_k.insert(r.k, r);
        }
        Ok(self)
    }

    /// Adds an imported public episode (it has no prior: condition `none` only).
    pub fn add_episode(&mut self, episode: ImportedEpisode) -> &mut Self {
        self.episodes.push(episode);
        self
    }

    fn graph_for(&self, task: &str, app: &str) -> DatasetResult<usize> {
        match self.graphs.len() {
            0 => Err(err::task(task, "no graph was given")),
            1 => Ok(0),
            _ => self
                .graphs
                .iter()
                .position(|(g, _)| g.app == app)
                .ok_or_else(|| {
                    let apps: Vec<&str> = self.graphs.iter().map(|(g, _)| g.app.as_str()).collect();
                    err::task(
                        task,
                        format!("no graph for app {app:?} (graphs: {})", apps.join(", ")),
                    )
                }),
        }
    }

    /// Builds the step samples and the split.
    ///
    /// # Complexity
    /// O(S + E + sum over tasks of (L+1) x (conditions + prior length)) for S screens and
    /// E edges of the graphs.
    pub fn build(self) -> DatasetResult<Dataset> {
        self.config.validate()?;
        let cfg = &self.config;
        let mut units = Vec::new();
        for (task, rec) in &self.tasks {
            units.push(Unit {
                task: task.clone(),
                app: rec.source.app.clone(),
                kind: UnitKind::Graph {
                    graph: self.graph_for(task, &rec.source.app)?,
                },
            });
        }
        let mut seen: BTreeSet<&str> = self.tasks.keys().map(String::as_str).collect();
        for (i, ep) in self.episodes.iter().enumerate() {
            if !seen.insert(ep.task.as_str()) {
                return Err(err::task(&ep.task, "the task id is used twice"));
            }
            units.push(Unit {
                task: ep.task.clone(),
                app: ep.app.clone(),
                kind: UnitKind::Imported { episode: i },
            });
        }
        units.sort_by(|a, b| a.task.cmp(&b.task));
        let test_set = split(&units, cfg);

        let edges: Vec<Vec<(ScreenId, ScreenId, &Transition)>> = self
            .graphs
            .iter()
            .map(|(g, _)| g.transitions().collect())
            .collect();
        let mut screens: Vec<ScreenAsset> = Vec::new();
        let mut screen_index: HashMap<(usize, u32), usize> = HashMap::new();
        let mut ds = Dataset {
            config: cfg.clone(),
            screens: Vec::new(),
            train: Vec::new(),
            test: Vec::new(),
            train_tasks: Vec::new(),
            test_tasks: Vec::new(),
        };
        for unit in &units {
            let is_test = test_set.contains(&unit.task);
            if is_test {
                ds.test_tasks.push(unit.task.clone());
            } else {
                ds.train_tasks.push(unit.task.clone());
            }
            match unit.kind {
                UnitKind::Graph { graph } => {
                    let rec = &self.tasks[&unit.task];
                    let (g, dir) = &self.graphs[graph];
                    let mut source = Prior::clone(&rec.source);
                    source.path = trajectory_path(&source)?;
                    let base = graph_steps(
                        &source,
                        g,
                        dir,
                        &edges[graph],
                        graph,
                        cfg,
                        &mut screens,
                        &mut screen_index,
                    )?;
                    // Each prior is put into prompt form once per task, not once per sample.
                    let shown: BTreeMap<u8, PromptPrior> = rec
                        .by_k
                        .iter()
                        .map(|(k, p)| (*k, prompt_prior(&p.prior)))
                        .collect();
                    for b in &base {
                        let screen = &screens[b.screen].screen_ref;
                        if is_test {
                            for op in DriftOperator::ALL {
                                if let Some(p) = rec.by_k.get(&op.k()) {
                                    ds.test.push(sample(
                                        unit,
                                        &source,
                                        b,
                                        screen,
                                        cfg,
                                        Some((p, &shown[&p.k])),
                                    ));
                                }
                            }
                            ds.test.push(sample(unit, &source, b, screen, cfg, None));
                        } else {
                            let p = draw_prior(cfg, &unit.task, b.step, &rec.by_k);
                            let attached = p.map(|p| (p, &shown[&p.k]));
                            ds.train
                                .push(sample(unit, &source, b, screen, cfg, attached));
                        }
                    }
                }
                UnitKind::Imported { episode } => {
                    let ep = &self.episodes[episode];
                    let base = imported_steps(ep, cfg, &mut screens)?;
                    let source = Prior {
                        format_version: sage_prior::PRIOR_FORMAT_VERSION,
                        id: ep.task.clone(),
                        goal: ep.goal.clone(),
                        steps: Vec::new(),
                        text: String::new(),
                        path: Vec::new(),
                        app: ep.app.clone(),
                        graph: String::new(),
                    };
                    for b in &base {
                        let screen = &screens[b.screen].screen_ref;
                        let s = sample(unit, &source, b, screen, cfg, None);
                        if is_test {
                            ds.test.push(s);
                        } else {
                            ds.train.push(s);
                        }
                    }
                }
            }
        }
        ds.screens = screens;
        Ok(ds)
    }
}

/// The screens of a prior's trajectory: `steps[0].from` then each step's `to`, checked
/// against the stored `path` when there is one.
fn trajectory_path(source: &Prior) -> DatasetResult<Vec<ScreenId>> {
    let fail = |message: String| err::task(&source.id, message);
    let path: Vec<ScreenId> = match source.steps.first() {
        Some(first) => std::iter::once(first.from)
            .chain(source.steps.iter().map(|s| s.to))
            .collect(),
        None => match source.path.first() {
            Some(s) => vec![*s],
            None => return Err(fail("the source prior has neither steps nor a path".into())),
        },
    };
    for (i, w) in source.steps.windows(2).enumerate() {
        if w[0].to != w[1].from {
            return Err(fail(format!(
                "source step {} ends on {} but step {} starts on {}",
                i,
                w[0].to,
                i + 1,
                w[1].from
            )));
        }
    }
    if !source.path.is_empty() && source.path != path {
        return Err(fail(
            "field `path` of the source prior disagrees with its steps".into(),
        ));
    }
    Ok(path)
}

/// Number of test units out of `n` for fraction `f`: rounded, and at least one unit on
/// each side when 0 < f < 1 and n >= 2.
fn test_count(n: usize, f: f64) -> usize {
    if n == 0 {
        return 0;
    }
    let mut k = (f * n as f64).round() as usize;
    if n >= 2 && f > 0.0 && k == 0 {
        k = 1;
    }
    if n >= 2 && f < 1.0 && k >= n {
        k = n - 1;
    }
    k.min(n)
}

/// The test tasks: a seeded shuffle of the sorted tasks (or apps), first `test_count` taken.
fn split(units: &[Unit], cfg: &DatasetConfig) -> BTreeSet<String> {
    let mut rng = item_rng(cfg.seed, &[b"split"]);
    match cfg.split_by {
        SplitBy::Task => {
            let mut tasks: Vec<&str> = units.iter().map(|u| u.task.as_str()).collect();
            tasks.shuffle(&mut rng);
            let k = test_count(tasks.len(), cfg.test_fraction);
            tasks[..k].iter().map(|t| (*t).to_string()).collect()
        }
        SplitBy::App => {
            let apps: BTreeSet<&str> = units.iter().map(|u| u.app.as_str()).collect();
            let mut apps: Vec<&str> = apps.into_iter().collect();
            apps.shuffle(&mut rng);
            let k = test_count(apps.len(), cfg.test_fraction);
            let test_apps: BTreeSet<&str> = apps[..k].iter().copied().collect();
            units
                .iter()
                .filter(|u| test_apps.contains(u.app.as_str()))
                .map(|u| u.task.clone())
                .collect()
        }
    }
}

/// Draws k ~ Cat(w) over the operators the task has records for (seeded by task and step).
fn draw_prior<'a>(
    cfg: &DatasetConfig,
    task: &str,
    step: usize,
    by_k: &'a BTreeMap<u8, PerturbedPrior>,
) -> Option<&'a PerturbedPrior> {
    let total: f64 = by_k.keys().map(|k| cfg.weights[*k as usize]).sum();
    if total <= 0.0 {
        return None;
    }
    let mut rng = item_rng(
        cfg.seed,
        &[b"train", task.as_bytes(), &(step as u64).to_le_bytes()],
    );
    let mut r = rng.random::<f64>() * total;
    let mut last = None;
    for (k, p) in by_k {
        let w = cfg.weights[*k as usize];
        if w <= 0.0 {
            continue;
        }
        last = Some(p);
        if r < w {
            return Some(p);
        }
        r -= w;
    }
    last
}

/// A prior step as the prompt shows it: `pre; act; post` (empty parts left out).
pub(crate) fn step_text(s: &PriorStep) -> String {
    [s.pre.trim(), s.act.trim(), s.post.trim()]
        .iter()
        .filter(|p| !p.is_empty())
        .copied()
        .collect::<Vec<_>>()
        .join("; ")
}

fn prompt_prior(p: &Prior) -> PromptPrior {
    PromptPrior {
        goal: p.goal.clone(),
        steps: p.steps.iter().map(step_text).collect(),
    }
}

fn sample(
    unit: &Unit,
    source: &Prior,
    b: &BaseStep,
    screen: &ScreenRef,
    cfg: &DatasetConfig,
    attached: Option<(&PerturbedPrior, &PromptPrior)>,
) -> StepSample {
    let prior = attached.map(|(p, _)| p);
    let action_bounds = match &b.action {
        StepAction::Act(a) => match a {
            Action::Tap { target }
            | Action::LongPress { target }
            | Action::TypeText { target, .. } => Some(target.bounds),
            Action::Swipe { target, .. } => target.as_ref().map(|t| t.bounds),
            Action::Back | Action::Home | Action::Launch { .. } => None,
        },
        _ => None,
    };
    let checks = prior.map(|p| Checks::compute(source, p, b.step));
    StepSample {
        task: unit.task.clone(),
        app: unit.app.clone(),
        step: b.step,
        condition: prior.map_or(NO_PRIOR, |p| p.operator.condition()),
        operator: prior.map(|p| p.operator),
        prior_id: prior.map(|p| p.id.clone()),
        checks,
        edge: b.edge,
        screen: b.screen,
        input: ModelInput {
            goal: source.goal.clone(),
            history: b.history.clone(),
            prior: attached.map(|(_, shown)| shown.clone()),
            screen: screen.clone(),
            coords: cfg.coords,
        },
        truth: Truth {
            tool: tool_call(&b.action, screen, cfg.coords),
            action_text: action_text(&b.action),
            bounds: action_bounds,
            label: prior.map(|p| p.label),
            trusted: prior.map(|p| p.trusted.clone()).unwrap_or_default(),
        },
    }
}

/// Qwen2-VL processors' `min_pixels` (qwen-vl-utils `MIN_PIXELS = 4 * 28 * 28`).
pub const QWEN_MIN_PIXELS: u64 = 4 * 28 * 28;

/// qwen-vl-utils' `MAX_RATIO`: longer side over shorter side above which it raises.
const MAX_ASPECT_RATIO: u32 = 200;

/// Device size of a screen: the largest right and bottom edges of its window roots (or
/// of all nodes when the roots have no bounds).
pub(crate) fn device_size(screen: &Screen) -> (u32, u32) {
    let max = |it: &mut dyn Iterator<Item = &sage_graph::Node>| {
        it.fold((0i32, 0i32), |(w, h), n| {
            (w.max(n.bounds.right), h.max(n.bounds.bottom))
        })
    };
    let (mut w, mut h) = max(&mut screen
        .roots
        .iter()
        .filter_map(|r| screen.nodes.get(*r as usize)));
    if w <= 0 || h <= 0 {
        (w, h) = max(&mut screen.nodes.iter());
    }
    (w.max(0) as u32, h.max(0) as u32)
}

/// Qwen2-VL's `smart_resize` (qwen-vl-utils, QwenLM/Qwen2.5-VL
/// `qwen-vl-utils/src/qwen_vl_utils/vision_process.py` at f0af299, the rule ms-swift's
/// Qwen2-VL templates call through `fetch_image` and Hugging Face's Qwen2-VL image
/// processor repeats): each side rounded to the nearest multiple of 28 (Python's `round`,
/// ties to even), at least 28; when that area exceeds `max_pixels`, both sides are divided
/// by `beta = sqrt(w * h / max_pixels)` and floored to multiples of 28; when it is under
/// `min_pixels`, multiplied by `sqrt(min_pixels / (w * h))` and ceiled.
///
/// An image whose sides are multiples of 28 and whose area lies in
/// `min_pixels..=max_pixels` is a fixed point: the processor keeps it unchanged.
pub fn smart_resize(width: u32, height: u32, min_pixels: u64, max_pixels: u64) -> (u32, u32) {
    const F: f64 = 28.0;
    let (w, h) = (f64::from(width.max(1)), f64::from(height.max(1)));
    let mut wb = ((w / F).round_ties_even() * F).max(F);
    let mut hb = ((h / F).round_ties_even() * F).max(F);
    if wb * hb > max_pixels as f64 {
        let beta = (w * h / max_pixels as f64).sqrt();
        wb = ((w / beta / F).floor() * F).max(F);
        hb = ((h / beta / F).floor() * F).max(F);
    } else if wb * hb < min_pixels as f64 {
        let beta = (min_pixels as f64 / (w * h)).sqrt();
        wb = (w * beta / F).ceil() * F;
        hb = (h * beta / F).ceil() * F;
    }
    (wb as u32, hb as u32)
}

/// The exported screenshot's name extension: the source's when it is a usual image
/// extension and no resize happens, else `png`.
fn image_ext(src: &Path, resized: bool) -> &'static str {
    if resized {
        return "png";
    }
    match src
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase)
        .as_deref()
    {
        Some("jpg") => "jpg",
        Some("jpeg") => "jpeg",
        Some("webp") => "webp",
        _ => "png",
    }
}

/// Makes the asset of one screen (XML, digest, checked screenshot source and sizes).
pub(crate) fn make_asset(
    key: String,
    screen: &Screen,
    image: Option<PathBuf>,
    cfg: &DatasetConfig,
) -> DatasetResult<ScreenAsset> {
    // The device size is read off the dump. A screenshot shows the whole screen, maybe
    // downscaled: when its aspect ratio disagrees with the dump's (a dump of a dialog
    // window alone understates the screen), the screenshot's size is the device's.
    let (mut dw, mut dh) = device_size(screen);
    let (mut width, mut height) = (dw, dh);
    let mut image_rel = None;
    if let Some(src) = &image {
        let meta = std::fs::symlink_metadata(src).map_err(|e| err::io(src, e))?;
        if !meta.is_file() {
            return Err(err::unsafe_path(
                &src.display().to_string(),
                "a screenshot must be a regular file",
            ));
        }
        let (iw, ih) = image::image_dimensions(src).map_err(|e| err::image(src, e))?;
        let aspect = |w: u32, h: u32| f64::from(w) / f64::from(h.max(1));
        if dw == 0 || dh == 0 || (aspect(dw, dh) / aspect(iw, ih) - 1.0).abs() > 0.02 {
            (dw, dh) = (iw, ih);
        }
        let (tw, th) = match cfg.max_pixels {
            Some(m) => {
                if iw.max(ih) > ih.min(iw).max(1).saturating_mul(MAX_ASPECT_RATIO) {
                    return Err(err::image(
                        src,
                        format!(
                            "{iw}x{ih} is more than {MAX_ASPECT_RATIO} times as long as it is wide; \
                             Qwen2-VL processors refuse such images"
                        ),
                    ));
                }
                smart_resize(iw, ih, QWEN_MIN_PIXELS, m)
            }
            None => (iw, ih),
        };
        (width, height) = (tw, th);
        image_rel = Some(format!(
            "images/{key}.{}",
            image_ext(src, (tw, th) != (iw, ih))
        ));
    }
    // A screen without bounds (and without a screenshot) still gets a usable size.
    let (dw, dh) = if dw == 0 || dh == 0 {
        (width.max(1), height.max(1))
    } else {
        (dw, dh)
    };
    if width == 0 || height == 0 {
        (width, height) = (dw, dh);
    }
    let screen_ref = ScreenRef {
        xml: format!("screens/{key}.xml"),
        image: image_rel,
        width,
        height,
        device_width: dw,
        device_height: dh,
    };
    Ok(ScreenAsset {
        digest: screen_digest(screen, &screen_ref, cfg.coords),
        xml_text: screen.to_xml(),
        key,
        screen_ref,
        image_source: image,
    })
}

#[allow(clippy::too_many_arguments)]
fn graph_steps(
    source: &Prior,
    g: &UiGraph,
    dir: &Path,
    edges: &[(ScreenId, ScreenId, &Transition)],
    graph: usize,
    cfg: &DatasetConfig,
    screens: &mut Vec<ScreenAsset>,
    index: &mut HashMap<(usize, u32), usize>,
) -> DatasetResult<Vec<BaseStep>> {
    let fail = |message: String| err::task(&source.id, message);
    let mut out = Vec::with_capacity(source.path.len());
    let mut history = Vec::new();
    for (t, sid) in source.path.iter().enumerate() {
        let screen = if let Some(i) = index.get(&(graph, sid.0)) {
            *i
        } else {
            let node = g
                .screen(*sid)
                .ok_or_else(|| fail(format!("step {t}: screen {sid} is not in the graph")))?;
            let image = match &node.screenshot {
                Some(rel) => Some(resolve_inside(dir, rel)?),
                None => None,
            };
            let key = format!(
                "{}/s{}",
                slug(if g.app.is_empty() {
                    &source.app
                } else {
                    &g.app
                }),
                sid.0
            );
            screens.push(make_asset(key, &node.screen, image, cfg)?);
            index.insert((graph, sid.0), screens.len() - 1);
            screens.len() - 1
        };
        let (action, edge) = match source.steps.get(t) {
            Some(step) => {
                let (from, to, tr) = edges.get(step.edge as usize).ok_or_else(|| {
                    fail(format!(
                        "step {t}: edge {} is not in the graph ({} edges)",
                        step.edge,
                        edges.len()
                    ))
                })?;
                if *from != step.from || *to != step.edge_target() {
                    return Err(fail(format!(
                        "step {t}: edge {} goes {from} -> {to} in the graph, the prior says {} -> {}",
                        step.edge,
                        step.from,
                        step.edge_target()
                    )));
                }
                // A step through overlays: each dismissal is a recorded transition from
                // its overlay to the next one, the last to the step's target.
                for (k, o) in step.overlays.iter().enumerate() {
                    let next = step.overlays.get(k + 1).map_or(step.to, |n| n.screen);
                    let ok = edges
                        .get(o.transition as usize)
                        .is_some_and(|(a, b, _)| *a == o.screen && *b == next && o.to == next);
                    if !ok {
                        return Err(fail(format!(
                            "step {t}: overlay {k} ({} {}): transition {} is not a recorded \
                             dismissal from {} to {next}",
                            o.kind, o.screen, o.transition, o.screen
                        )));
                    }
                }
                (StepAction::Act(tr.action.clone()), Some(step.edge))
            }
            None => (StepAction::Stop { success: true }, None),
        };
        let text = action_text(&action);
        out.push(BaseStep {
            step: t,
            screen,
            history: history.clone(),
            action,
            edge,
        });
        history.push(text);
    }
    Ok(out)
}

fn imported_steps(
    ep: &ImportedEpisode,
    cfg: &DatasetConfig,
    screens: &mut Vec<ScreenAsset>,
) -> DatasetResult<Vec<BaseStep>> {
    let mut out = Vec::with_capacity(ep.steps.len());
    let mut history = Vec::new();
    for (t, st) in ep.steps.iter().enumerate() {
        let key = format!("{}/{}_{t}", slug(&ep.app), slug(&ep.task));
        screens.push(make_asset(key, &st.screen, st.image.clone(), cfg)?);
        let text = action_text(&st.action);
        out.push(BaseStep {
            step: t,
            screen: screens.len() - 1,
            history: history.clone(),
            action: st.action.clone(),
            edge: None,
        });
        history.push(text);
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn test_counts_keep_both_sides() {
        assert_eq!(test_count(0, 0.5), 0);
        assert_eq!(test_count(10, 0.2), 2);
        assert_eq!(test_count(10, 0.01), 1);
        assert_eq!(test_count(10, 0.99), 9);
        assert_eq!(test_count(10, 1.0), 10);
        assert_eq!(test_count(10, 0.0), 0);
        assert_eq!(test_count(1, 0.2), 0);
    }

    #[test]
    fn training_draws_follow_cat_w() {
        let mut by_k = BTreeMap::new();
        for op in DriftOperator::ALL {
            let p = Prior {
                format_version: sage_prior::PRIOR_FORMAT_VERSION,
                id: "t".into(),
                goal: "g".into(),
                steps: Vec::new(),
                text: String::new(),
                path: vec![ScreenId(0)],
                app: "a".into(),
                graph: String::new(),
            };
            by_k.insert(
                op.k(),
                PerturbedPrior {
                    format_version: PERTURBED_FORMAT_VERSION,
                    id: format!("t/t{}", op.k()),
                    k: op.k(),
                    operator: op,
                    label: op.label(),
                    trusted: Vec::new(),
                    prior: Arc::new(p.clone()),
                    source: Arc::new(p),
                    donor: None,
                    seed: 0,
                },
            );
        }
        let cfg = DatasetConfig {
            weights: [1.0, 2.0, 0.0, 1.0, 1.0, 1.0],
            ..DatasetConfig::default()
        };
        let mut counts = [0usize; 6];
        let n = 12_000;
        for task in 0..(n / 6) {
            for step in 0..6 {
                let p = draw_prior(&cfg, &format!("task{task}"), step, &by_k).unwrap();
                counts[p.k as usize] += 1;
            }
        }
        assert_eq!(counts[2], 0);
        for (k, w) in cfg.weights.iter().enumerate() {
            let expected = n as f64 * w / 6.0;
            let got = counts[k] as f64;
            assert!(
                (got - expected).abs() <= 0.1 * expected + 1.0,
                "k={k}: {got} vs {expected} ({counts:?})"
            );
        }
    }

    #[test]
    fn smart_resize_bounds_area() {
        let (w, h) = smart_resize(1080, 2400, QWEN_MIN_PIXELS, 1_000_000);
        assert!(u64::from(w) * u64::from(h) <= 1_000_000);
        assert_eq!(w % 28, 0);
        assert_eq!(h % 28, 0);
        assert_eq!(
            smart_resize(280, 560, QWEN_MIN_PIXELS, 10_000_000),
            (280, 560)
        );
    }

    #[test]
    fn smart_resize_matches_qwen_vl_utils() {
        // Values computed by qwen_vl_utils.smart_resize (height, width order there).
        let max = crate::dataset::DEFAULT_MAX_PIXELS;
        assert_eq!(smart_resize(1080, 1920, QWEN_MIN_PIXELS, max), (560, 1008));
        assert_eq!(smart_resize(1080, 2400, QWEN_MIN_PIXELS, max), (504, 1120));
        assert_eq!(smart_resize(1440, 3120, QWEN_MIN_PIXELS, max), (504, 1120));
        // Without a resize the sides round to the nearest multiple of 28.
        assert_eq!(
            smart_resize(1080, 1920, QWEN_MIN_PIXELS, 16384 * 784),
            (1092, 1932)
        );
        // Ties go to even, like Python's round: 42 / 28 = 1.5 -> 2, 70 / 28 = 2.5 -> 2.
        assert_eq!(smart_resize(42, 70, 0, 16384 * 784), (56, 56));
        // Small images grow to min_pixels.
        assert_eq!(smart_resize(20, 20, QWEN_MIN_PIXELS, max), (56, 56));
    }

    #[test]
    fn exported_sizes_are_fixed_points() {
        let max = crate::dataset::DEFAULT_MAX_PIXELS;
        for (w, h) in [
            (1080, 1920),
            (720, 1280),
            (1080, 2400),
            (1440, 3200),
            (2560, 1600),
        ] {
            let (tw, th) = smart_resize(w, h, QWEN_MIN_PIXELS, max);
            assert_eq!(smart_resize(tw, th, QWEN_MIN_PIXELS, max), (tw, th));
            assert_eq!(smart_resize(tw, th, QWEN_MIN_PIXELS, 16384 * 784), (tw, th));
        }
    }
}
