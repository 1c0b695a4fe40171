//! Dataset building end to end: a generated app (a graph built in code with
//! screenshots), priors along its paths, the six drift operators' records, and the
//! written dataset checked sample by sample.

use std::collections::{BTreeMap, BTreeSet};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use sage_eval::{
    CoordSystem, DatasetBuilder, DatasetConfig, ExportFormat, IMAGE_PLACEHOLDER, PromptVariant,
    SplitBy, TemplateTeacher, TestSample, ToolAction, build_prompt, import_aitz, read_perturbed,
    screen_digest_from_file, write_dataset,
};
use sage_graph::{Action, Screen, ScreenId, ScreenNode, Target, Transition, UiGraph};
use sage_perturb::{DriftOperator, PERTURBED_FORMAT_VERSION, PerturbedPrior, Reliability};
use sage_prior::{PRIOR_FORMAT_VERSION, Prior, PriorStep};
use serde_json::Value;

const DEVICE: (u32, u32) = (1080, 1920);
const SHOT: (u32, u32) = (540, 960);

fn screen_xml(title: &str, buttons: &[String]) -> String {
    let mut xml = format!(
        "<hierarchy rotation=\"0\"><node class=\"android.widget.FrameLayout\" package=\"com.example.gen\" \
         resource-id=\"\" bounds=\"[0,0][{},{}]\"><node class=\"android.widget.TextView\" text=\"{title}\" \
         package=\"com.example.gen\" resource-id=\"com.example.gen:id/title\" bounds=\"[0,0][1080,150]\"/>",
        DEVICE.0, DEVICE.1
    );
    for (i, b) in buttons.iter().enumerate() {
        let top = 200 + i as i32 * 200;
        let _ = write!(
            xml,
            "<node class=\"android.widget.Button\" text=\"{b}\" clickable=\"true\" package=\"com.example.gen\" \
             resource-id=\"com.example.gen:id/b{i}\" bounds=\"[100,{top}][980,{}]\"/>",
            top + 150
        );
    }
    xml.push_str("</node></hierarchy>");
    xml
}

/// A generated app: root -> 3 sections -> 2 items each -> 1 detail each (6 paths of 3
/// steps), plus an "Ad" screen reachable from the root (for irrelevant insertions).
struct App {
    graph: UiGraph,
    dir: tempfile::TempDir,
    /// (screen, label of the button) per edge index.
    leaves: Vec<Vec<(ScreenId, ScreenId, u32)>>,
    ad_edge: (ScreenId, ScreenId, u32),
}

fn add(g: &mut UiGraph, title: &str, buttons: &[String], shot: Option<&str>) -> ScreenId {
    let screen = Screen::parse(&screen_xml(title, buttons), "<test>").unwrap();
    g.add_screen(ScreenNode::new(screen, None, shot.map(str::to_string)))
}

fn tap(g: &UiGraph, from: ScreenId, label: &str) -> Transition {
    let screen = &g.screen(from).unwrap().screen;
    let node = screen.nodes.iter().find(|n| n.text == label).unwrap();
    Transition {
        action: Action::Tap {
            target: Target::of(screen, node),
        },
        region: None,
        seen: 1,
        executed: true,
        verified: true,
    }
}

fn generated_app() -> App {
    let dir = tempfile::tempdir().unwrap();
    std::fs::create_dir_all(dir.path().join("shots")).unwrap();
    let mut g = UiGraph::new("com.example.gen");
    let mut edge = 0u32;
    let mut shot_no = 0;
    let mut shot = |dir: &Path| {
        let name = format!("shots/{shot_no}.png");
        let img =
            image::RgbImage::from_pixel(SHOT.0, SHOT.1, image::Rgb([shot_no as u8 * 10, 80, 160]));
        img.save(dir.join(&name)).unwrap();
        shot_no += 1;
        name
    };
    let sections: Vec<String> = ["Alpha", "Beta", "Gamma"]
        .iter()
        .map(|s| format!("Section {s}"))
        .collect();
    let mut root_buttons = sections.clone();
    root_buttons.push("Sponsored".into());
    let root = add(&mut g, "Home", &root_buttons, Some(&shot(dir.path())));
    let mut leaves = Vec::new();
    for s in &sections {
        let items: Vec<String> = (1..=2).map(|i| format!("{s} item {i}")).collect();
        let sid = add(&mut g, s, &items, Some(&shot(dir.path())));
        let t = tap(&g, root, s);
        g.add_transition(root, sid, t);
        let e_sec = edge;
        edge += 1;
        for it in &items {
            let iid = add(
                &mut g,
                it,
                &["Open details".to_string()],
                Some(&shot(dir.path())),
            );
            let t = tap(&g, sid, it);
            g.add_transition(sid, iid, t);
            let e_item = edge;
            edge += 1;
            let did = add(
                &mut g,
                &format!("{it} details"),
                &[],
                Some(&shot(dir.path())),
            );
            let t = tap(&g, iid, "Open details");
            g.add_transition(iid, did, t);
            leaves.push(vec![
                (root, sid, e_sec),
                (sid, iid, e_item),
                (iid, did, edge),
            ]);
            edge += 1;
        }
    }
    let ad = add(&mut g, "Ad", &[], None);
    let t = tap(&g, root, "Sponsored");
    g.add_transition(root, ad, t);
    let ad_edge = (root, ad, edge);
    App {
        graph: g,
        dir,
        leaves,
        ad_edge,
    }
}

fn step(g: &UiGraph, (from, to, edge): (ScreenId, ScreenId, u32), reworded: bool) -> PriorStep {
    let (_, _, t) = g.transitions().nth(edge as usize).unwrap();
    let label = t.action.target().unwrap().label();
    PriorStep {
        edge,
        from,
        to,
        action: t.action.clone(),
        pre: format!("On screen {from}"),
        act: if reworded {
            format!("press the \"{label}\" control")
        } else {
            format!("tap \"{label}\"")
        },
        post: format!("screen {to} opens"),
        overlays: Vec::new(),
    }
}

fn prior(id: &str, goal: &str, steps: Vec<PriorStep>) -> Prior {
    let mut path = vec![steps[0].from];
    path.extend(steps.iter().map(|s| s.to));
    Prior {
        format_version: PRIOR_FORMAT_VERSION,
        id: id.into(),
        goal: goal.into(),
        text: steps
            .iter()
            .map(|s| s.act.clone())
            .collect::<Vec<_>>()
            .join("\n"),
        steps,
        path,
        app: "com.example.gen".into(),
        graph: "graph.json".into(),
    }
}

/// The six operators' records for each task, built to the operators' definitions (the
/// label is the operator's r*).
fn perturbed(app: &App) -> Vec<PerturbedPrior> {
    let g = &app.graph;
    let mut out = Vec::new();
    let sources: Vec<Prior> = app
        .leaves
        .iter()
        .enumerate()
        .map(|(i, path)| {
            let steps = path.iter().map(|e| step(g, *e, false)).collect();
            prior(
                &format!("task{i}"),
                &format!("Open the details of leaf {i}"),
                steps,
            )
        })
        .collect();
    for (i, src) in sources.iter().enumerate() {
        let other = &sources[(i + 3) % sources.len()];
        let sibling = &sources[i ^ 1];
        for op in DriftOperator::ALL {
            let (p, trusted, donor) = match op {
                DriftOperator::Identity => (src.clone(), vec![0, 1, 2], None),
                DriftOperator::Rephrase => {
                    let steps = app.leaves[i].iter().map(|e| step(g, *e, true)).collect();
                    (prior(&src.id, &src.goal, steps), vec![0, 1, 2], None)
                }
                DriftOperator::SubPathDeletion => {
                    let steps = vec![src.steps[0].clone(), src.steps[2].clone()];
                    (prior(&src.id, &src.goal, steps), vec![0], None)
                }
                DriftOperator::SuffixBranchReplacement => {
                    let steps = vec![
                        src.steps[0].clone(),
                        sibling.steps[1].clone(),
                        sibling.steps[2].clone(),
                    ];
                    (
                        prior(&src.id, &src.goal, steps),
                        vec![0],
                        Some(sibling.id.clone()),
                    )
                }
                DriftOperator::IrrelevantInsertion => {
                    let mut steps = src.steps.clone();
                    steps.insert(0, step(g, app.ad_edge, false));
                    (
                        prior(&src.id, &src.goal, steps),
                        vec![1, 2, 3],
                        Some("ad".into()),
                    )
                }
                DriftOperator::OtherGoal => (other.clone(), vec![], Some(other.id.clone())),
            };
            out.push(PerturbedPrior {
                format_version: PERTURBED_FORMAT_VERSION,
                id: format!("{}/t{}", src.id, op.k()),
                k: op.k(),
                operator: op,
                label: op.label(),
                trusted,
                prior: p.into(),
                source: src.clone().into(),
                donor,
                seed: 7,
            });
        }
    }
    out
}

fn config(
    variant: PromptVariant,
    format: ExportFormat,
    coords: CoordSystem,
    seed: u64,
) -> DatasetConfig {
    DatasetConfig {
        variant,
        format,
        coords,
        test_fraction: 0.34,
        seed,
        split_by: SplitBy::Task,
        weights: [1.0; 6],
        max_pixels: None,
        tool_format: sage_eval::ToolFormat::Text,
    }
}

fn build_into(
    app: &App,
    records: &[PerturbedPrior],
    cfg: DatasetConfig,
    out: &Path,
) -> sage_eval::DatasetStats {
    let mut b = DatasetBuilder::new(cfg);
    b.add_graph(&app.graph, app.dir.path());
    b.add_perturbed(records.to_vec()).unwrap();
    let ds = b.build().unwrap();
    write_dataset(&ds, out, &TemplateTeacher).unwrap()
}

fn records_of(path: &Path) -> Vec<Value> {
    let text = std::fs::read_to_string(path).unwrap();
    if path.extension().is_some_and(|e| e == "json") {
        serde_json::from_str::<Vec<Value>>(&text).unwrap()
    } else {
        text.lines()
            .map(|l| serde_json::from_str(l).unwrap())
            .collect()
    }
}

/// The record of every (task, step, condition), read from the records' `meta`; panics
/// when a condition appears in two records of one step.
fn record_per_condition(records: &[Value]) -> BTreeMap<(String, usize, String), &Value> {
    let mut out = BTreeMap::new();
    for rec in records {
        let meta = &rec["meta"];
        let task = meta["task"].as_str().unwrap().to_string();
        let step = meta["step"].as_u64().unwrap() as usize;
        for c in meta["conditions"].as_array().unwrap() {
            let key = (task.clone(), step, c.as_str().unwrap().to_string());
            assert!(out.insert(key, rec).is_none(), "{rec}");
        }
    }
    out
}

fn test_samples(out: &Path) -> Vec<TestSample> {
    std::fs::read_to_string(out.join("test_samples.jsonl"))
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect()
}

fn files(dir: &Path) -> BTreeMap<PathBuf, Vec<u8>> {
    let mut out = BTreeMap::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
            } else {
                out.insert(
                    p.strip_prefix(dir).unwrap().to_path_buf(),
                    std::fs::read(&p).unwrap(),
                );
            }
        }
    }
    out
}

fn check_placeholders(rec: &Value) {
    let images = rec["images"].as_array().unwrap();
    let msgs = rec["messages"].as_array().unwrap();
    let roles: Vec<&str> = msgs.iter().map(|m| m["role"].as_str().unwrap()).collect();
    assert_eq!(roles, ["system", "user", "assistant"]);
    let n: usize = msgs
        .iter()
        .map(|m| {
            m["content"]
                .as_str()
                .unwrap()
                .matches(IMAGE_PLACEHOLDER)
                .count()
        })
        .sum();
    assert_eq!(n, images.len(), "placeholders vs images in {rec}");
}

/// Labels and trusted steps of a test sample are those of the operator's record.
fn check_label(s: &TestSample, by_id: &BTreeMap<&str, &PerturbedPrior>) {
    if s.condition == "none" {
        assert!(s.truth.label.is_none() && s.input.prior.is_none());
        return;
    }
    let op = DriftOperator::ALL
        .iter()
        .find(|o| o.condition() == s.condition)
        .unwrap();
    let r = by_id[format!("{}/t{}", s.task, op.k()).as_str()];
    assert_eq!(s.truth.label, Some(op.label()), "{}", s.id);
    assert_eq!(s.truth.label, Some(r.label), "{}", s.id);
    assert_eq!(s.truth.trusted, r.trusted, "{}", s.id);
    assert_eq!(
        s.input.prior.as_ref().unwrap().steps.len(),
        r.prior.steps.len(),
        "{}",
        s.id
    );
}

#[test]
fn generated_app_dataset_is_correct_sample_by_sample() {
    let app = generated_app();
    let records = perturbed(&app);
    let out = tempfile::tempdir().unwrap();
    let stats = build_into(
        &app,
        &records,
        config(
            PromptVariant::FullCot,
            ExportFormat::Sharegpt,
            CoordSystem::Abs,
            3,
        ),
        out.path(),
    );
    let by_id: BTreeMap<&str, &PerturbedPrior> =
        records.iter().map(|r| (r.id.as_str(), r)).collect();
    let edges: Vec<_> = app.graph.transitions().collect();

    // Splits: by task, no task in both, every task somewhere.
    let train = records_of(&out.path().join("train.json"));
    let test = records_of(&out.path().join("test.json"));
    let samples = test_samples(out.path());
    // One test record per distinct (step, prompt, answer); its conditions in meta.
    let test_of = record_per_condition(&test);
    assert_eq!(test_of.len(), samples.len());
    assert_eq!(stats.test.records, test.len());
    assert_eq!(stats.train.samples, train.len());
    assert_eq!(stats.test.tasks, 2, "0.34 of 6 tasks");
    assert_eq!(stats.train.tasks, 4);
    let test_tasks: BTreeSet<&str> = samples.iter().map(|s| s.task.as_str()).collect();
    assert_eq!(test_tasks.len(), 2);
    // L+1 = 4 steps per task; 7 conditions per test step; 1 sample per training step.
    assert_eq!(samples.len(), 2 * 4 * 7);
    assert_eq!(train.len(), 4 * 4);
    assert_eq!(stats.train.steps, 16);
    assert_eq!(stats.test.by_condition.len(), 7);
    for c in [
        "correct", "rewrite", "omit", "local", "noise", "other", "none",
    ] {
        assert_eq!(stats.test.by_condition[c], 8, "{c}");
    }
    assert_eq!(stats.test.by_label["FOLLOW"], 16);
    assert_eq!(stats.test.by_label["PARTIAL"], 24);
    assert_eq!(stats.test.by_label["IGNORE"], 8);
    assert_eq!(stats.test.by_label["none"], 8);

    for rec in train.iter().chain(&test) {
        check_placeholders(rec);
    }
    for s in &samples {
        let rec = test_of[&(s.task.clone(), s.step, s.condition.clone())];
        assert_eq!(s.id, format!("{}/{}/{}", s.task, s.step, s.condition));
        assert!(!s.task.is_empty() && test_tasks.contains(s.task.as_str()));
        let leaf: usize = s.task.trim_start_matches("task").parse().unwrap();
        let path = &app.leaves[leaf];
        // Targets match the graph (screenshots are half the device size: coordinates halve).
        if s.step < path.len() {
            let (from, _, e) = path[s.step];
            let target = edges[e as usize].2.action.target().unwrap();
            let c = target.bounds.center();
            let half = |v: i32| (f64::from(v) / 2.0).round() as i32;
            assert_eq!(
                s.truth.tool,
                ToolAction::Click {
                    coordinate: [half(c.x), half(c.y)]
                },
                "{}",
                s.id
            );
            assert_eq!(s.truth.bounds, Some(target.bounds));
            assert_eq!(s.truth.action_text, format!("tap \"{}\"", target.label()));
            assert_eq!(
                s.input.screen.xml,
                format!("screens/com.example.gen/s{}.xml", from.0)
            );
        } else {
            assert_eq!(
                s.truth.tool,
                ToolAction::Terminate {
                    status: "success".into()
                },
                "{}",
                s.id
            );
        }
        assert_eq!(s.input.history.len(), s.step);
        assert_eq!((s.input.screen.width, s.input.screen.height), SHOT);
        assert_eq!(
            (s.input.screen.device_width, s.input.screen.device_height),
            DEVICE
        );
        let img = s.input.screen.image.as_ref().unwrap();
        assert!(out.path().join(img).is_file());
        check_label(s, &by_id);
        // The assistant answer carries the decision, the action and the tool call.
        let answer = rec["messages"][2]["content"].as_str().unwrap();
        assert!(answer.starts_with("Thought: "), "{answer}");
        assert!(answer.contains(&format!("Action: {}", s.truth.action_text)));
        match s.truth.label {
            Some(l) => assert!(answer.contains(&format!("Decision: {}", l.as_str()))),
            None => assert!(!answer.contains("Decision:")),
        }
        if s.condition == "other" {
            assert!(answer.contains("does not serve this goal"), "{answer}");
        }
        // One prompt builder: the evaluator rebuilds exactly the exported prompt.
        let digest = screen_digest_from_file(out.path(), &s.input).unwrap();
        let p = build_prompt(&s.input, PromptVariant::FullCot, Some(&digest));
        assert_eq!(
            p.messages[0].content,
            rec["messages"][0]["content"].as_str().unwrap()
        );
        assert_eq!(
            p.messages[1].content,
            rec["messages"][1]["content"].as_str().unwrap()
        );
        assert_eq!(serde_json::to_value(&p.images).unwrap(), rec["images"]);
    }
    // The LLaMA-Factory registry names both files.
    let info: Value = serde_json::from_str(
        &std::fs::read_to_string(out.path().join("dataset_info.json")).unwrap(),
    )
    .unwrap();
    assert_eq!(info["sage_train"]["file_name"], "train.json");
    assert_eq!(info["sage_test"]["columns"]["images"], "images");
    assert_eq!(info["sage_test"]["tags"]["role_tag"], "role");
}

#[test]
fn same_seed_gives_identical_files_and_another_seed_does_not() {
    let app = generated_app();
    let records = perturbed(&app);
    let (a, b, c) = (
        tempfile::tempdir().unwrap(),
        tempfile::tempdir().unwrap(),
        tempfile::tempdir().unwrap(),
    );
    for (dir, seed) in [(&a, 11), (&b, 11), (&c, 12)] {
        build_into(
            &app,
            &records,
            config(
                PromptVariant::FullCot,
                ExportFormat::Sharegpt,
                CoordSystem::Rel999,
                seed,
            ),
            dir.path(),
        );
    }
    let (fa, fb, fc) = (files(a.path()), files(b.path()), files(c.path()));
    assert!(fa.len() > 10);
    assert_eq!(fa, fb);
    assert_ne!(
        fa.get(Path::new("train.json")),
        fc.get(Path::new("train.json"))
    );
}

#[test]
fn training_draws_follow_the_weights() {
    let app = generated_app();
    let records = perturbed(&app);
    let mut cfg = config(
        PromptVariant::NoCot,
        ExportFormat::Swift,
        CoordSystem::Rel1000,
        5,
    );
    cfg.weights = [0.0, 0.0, 0.0, 0.0, 0.0, 1.0];
    let mut b = DatasetBuilder::new(cfg.clone());
    b.add_graph(&app.graph, app.dir.path());
    b.add_perturbed(records.clone()).unwrap();
    let ds = b.build().unwrap();
    assert!(
        ds.train
            .iter()
            .all(|s| s.condition == "other" && s.truth.label == Some(Reliability::Ignore))
    );
    // With equal weights over 16 training steps, more than one operator is drawn.
    cfg.weights = [1.0; 6];
    let mut b = DatasetBuilder::new(cfg);
    b.add_graph(&app.graph, app.dir.path());
    b.add_perturbed(records).unwrap();
    let ds = b.build().unwrap();
    let kinds: BTreeSet<&str> = ds.train.iter().map(|s| s.condition).collect();
    assert!(kinds.len() >= 3, "{kinds:?}");
    for s in &ds.train {
        let [x, y] = match s.truth.tool {
            ToolAction::Click { coordinate } => coordinate,
            _ => [0, 0],
        };
        assert!((0..=1000).contains(&x) && (0..=1000).contains(&y));
    }
}

#[test]
fn swift_jsonl_and_direct_prompts() {
    let app = generated_app();
    let records = perturbed(&app);
    let out = tempfile::tempdir().unwrap();
    build_into(
        &app,
        &records,
        config(
            PromptVariant::Direct,
            ExportFormat::Swift,
            CoordSystem::Abs,
            1,
        ),
        out.path(),
    );
    // The registry is written for JSON lines too (LLaMA-Factory reads both).
    assert!(out.path().join("dataset_info.json").exists());
    // Direct prompts do not show the prior: the seven conditions of a test step give one
    // record.
    let test = records_of(&out.path().join("test.jsonl"));
    let samples = test_samples(out.path());
    assert_eq!(record_per_condition(&test).len(), samples.len());
    assert_eq!(test.len() * 7, samples.len());
    let distinct: BTreeSet<String> = test.iter().map(|r| r["messages"].to_string()).collect();
    assert_eq!(distinct.len(), test.len(), "no two test records alike");
    for rec in records_of(&out.path().join("train.jsonl"))
        .iter()
        .chain(&records_of(&out.path().join("test.jsonl")))
    {
        check_placeholders(rec);
        assert!(
            !rec["messages"][1]["content"]
                .as_str()
                .unwrap()
                .contains("Prior")
        );
        assert!(
            rec["messages"][2]["content"]
                .as_str()
                .unwrap()
                .starts_with("Action: ")
        );
    }
}

#[test]
fn part_cot_has_no_label_and_full_cot_has_it() {
    let app = generated_app();
    let records = perturbed(&app);
    let out = tempfile::tempdir().unwrap();
    build_into(
        &app,
        &records,
        config(
            PromptVariant::PartCot,
            ExportFormat::Sharegpt,
            CoordSystem::Abs,
            1,
        ),
        out.path(),
    );
    for rec in records_of(&out.path().join("test.json")) {
        let answer = rec["messages"][2]["content"].as_str().unwrap();
        assert!(answer.starts_with("Thought: "));
        for w in ["Decision", "FOLLOW", "PARTIAL", "IGNORE", "trusted steps"] {
            assert!(!answer.contains(w), "{answer}");
        }
    }
}

#[test]
fn split_by_app_keeps_apps_whole() {
    let app = generated_app();
    let records = perturbed(&app);
    let mut cfg = config(
        PromptVariant::FullCot,
        ExportFormat::Sharegpt,
        CoordSystem::Abs,
        1,
    );
    cfg.split_by = SplitBy::App;
    cfg.test_fraction = 0.5;
    let mut b = DatasetBuilder::new(cfg);
    b.add_graph(&app.graph, app.dir.path());
    b.add_perturbed(records).unwrap();
    let ds = b.build().unwrap();
    // One app only: it cannot be split in two; 0.5 of one app rounds to one test app.
    assert!(ds.train.is_empty() ^ ds.test.is_empty());
}

#[test]
fn max_pixels_resizes_and_rescales() {
    let app = generated_app();
    let records = perturbed(&app);
    let out = tempfile::tempdir().unwrap();
    let mut cfg = config(
        PromptVariant::NoCot,
        ExportFormat::Sharegpt,
        CoordSystem::Abs,
        1,
    );
    cfg.max_pixels = Some(100_000);
    build_into(&app, &records, cfg, out.path());
    for s in test_samples(out.path()) {
        let (w, h) = (s.input.screen.width, s.input.screen.height);
        assert!(u64::from(w) * u64::from(h) <= 100_000 && w % 28 == 0 && h % 28 == 0);
        let img = out.path().join(s.input.screen.image.as_ref().unwrap());
        assert_eq!(image::image_dimensions(&img).unwrap(), (w, h));
        if let ToolAction::Click { coordinate: [x, y] } = s.truth.tool {
            let b = s.truth.bounds.unwrap();
            let c = b.center();
            let ex = (f64::from(c.x) * f64::from(w) / 1080.0).round() as i32;
            let ey = (f64::from(c.y) * f64::from(h) / 1920.0).round() as i32;
            assert_eq!((x, y), (ex, ey));
        }
    }
}

#[test]
fn unsafe_screenshot_paths_are_refused() {
    for bad in ["../outside.png", "/etc/hosts", "shots/link.png"] {
        let mut app = generated_app();
        #[cfg(unix)]
        std::os::unix::fs::symlink(
            app.dir.path().join("shots/0.png"),
            app.dir.path().join("shots/link.png"),
        )
        .unwrap();
        app.graph.screen_mut(ScreenId(0)).unwrap().screenshot = Some(bad.into());
        let records = perturbed(&app);
        let mut b = DatasetBuilder::new(config(
            PromptVariant::FullCot,
            ExportFormat::Sharegpt,
            CoordSystem::Abs,
            1,
        ));
        b.add_graph(&app.graph, app.dir.path());
        b.add_perturbed(records).unwrap();
        let err = b.build().unwrap_err().to_string();
        assert!(err.contains("unsafe path"), "{bad}: {err}");
    }
}

#[test]
fn priors_that_disagree_with_the_graph_are_reported() {
    let app = generated_app();
    let mut records = perturbed(&app);
    for r in records.iter_mut().filter(|r| r.source.id == "task2") {
        std::sync::Arc::make_mut(&mut r.source).steps[1].edge = 99;
    }
    let mut b = DatasetBuilder::new(config(
        PromptVariant::FullCot,
        ExportFormat::Sharegpt,
        CoordSystem::Abs,
        1,
    ));
    b.add_graph(&app.graph, app.dir.path());
    b.add_perturbed(records).unwrap();
    let err = b.build().unwrap_err().to_string();
    assert!(
        err.contains("task task2") && err.contains("edge 99"),
        "{err}"
    );
}

#[test]
fn perturbed_jsonl_is_read_with_precise_errors() {
    let app = generated_app();
    let records = perturbed(&app);
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("perturbed.jsonl");
    let mut text: String = records
        .iter()
        .map(|r| serde_json::to_string(r).unwrap() + "\n")
        .collect();
    std::fs::write(&path, &text).unwrap();
    assert_eq!(read_perturbed(&path).unwrap(), records);
    text.push_str("{\"format_version\": 1, \"id\": 3}\n");
    std::fs::write(&path, &text).unwrap();
    let err = read_perturbed(&path).unwrap_err().to_string();
    assert!(
        err.contains(&format!("line {}", records.len() + 1)),
        "{err}"
    );
}

#[test]
fn aitz_fixture_imports_into_step_samples() {
    let dir = Path::new(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../shared/fixtures/datasets/aitz_coat/data-example"
    ));
    let file = dir.join("GOOGLE_APPS-523638528775825151/GOOGLE_APPS-523638528775825151.json");
    if !file.exists() {
        eprintln!(
            "skipping: {} not found (no shared fixtures)",
            file.display()
        );
        return;
    }
    let ep = import_aitz(&file).unwrap();
    assert_eq!(ep.task, "aitz/523638528775825151");
    assert_eq!(ep.steps.len(), 4);
    let mut cfg = config(
        PromptVariant::FullCot,
        ExportFormat::Sharegpt,
        CoordSystem::Rel1000,
        1,
    );
    cfg.test_fraction = 1.0;
    let mut b = DatasetBuilder::new(cfg);
    b.add_episode(ep);
    let ds = b.build().unwrap();
    let out = tempfile::tempdir().unwrap();
    write_dataset(&ds, out.path(), &TemplateTeacher).unwrap();
    let samples = test_samples(out.path());
    let tools: Vec<&ToolAction> = samples.iter().map(|s| &s.truth.tool).collect();
    assert_eq!(
        tools[0],
        &ToolAction::SystemButton {
            button: "Home".into()
        }
    );
    // "scroll up": touch (y .5411, x .5074) -> lift (y .0011, x .5789), taken to pixels of
    // the 270x600 screenshot (137, 325) -> (156, 1), then to 0..1000.
    assert_eq!(
        tools[1],
        &ToolAction::Swipe {
            coordinate: [507, 542],
            coordinate2: [578, 2]
        }
    );
    // The Clock tap at (y .498, x .607).
    assert_eq!(
        tools[2],
        &ToolAction::Click {
            coordinate: [607, 498]
        }
    );
    assert_eq!(
        tools[3],
        &ToolAction::Terminate {
            status: "success".into()
        }
    );
    assert!(
        samples
            .iter()
            .all(|s| s.condition == "none" && s.input.screen.width == 270)
    );
    for rec in records_of(&out.path().join("test.json")) {
        check_placeholders(&rec);
    }
}

/// The real pipeline on a generated app: `synthetic_app`, `build_priors`, the six drift
/// operators of `sage-perturb`; every sample's label and trusted steps are its operator
/// record's, every target is its graph edge's, and the checks agree with the operators.
#[test]
fn real_operators_on_a_synthetic_app() {
    use sage_perturb::{PerturbConfig, Perturber};
    use sage_prior::synth::{SynthConfig, synthetic_app};
    use sage_prior::{BuildConfig, XmlDescriber, build_priors};

    let graph = synthetic_app(4, &SynthConfig::default());
    let priors = build_priors(&graph, &XmlDescriber, &BuildConfig::default()).unwrap();
    let perturber = Perturber::new(&graph, &priors, PerturbConfig::default()).unwrap();
    let records: Vec<PerturbedPrior> = priors
        .iter()
        .flat_map(|p| perturber.apply_all(p, 9))
        .filter_map(Result::ok)
        .collect();
    assert!(records.len() > 50);
    let by_id: BTreeMap<&str, &PerturbedPrior> =
        records.iter().map(|r| (r.id.as_str(), r)).collect();
    let dir = tempfile::tempdir().unwrap();
    let mut b = DatasetBuilder::new(config(
        PromptVariant::FullCot,
        ExportFormat::Sharegpt,
        CoordSystem::Abs,
        2,
    ));
    b.add_graph(&graph, dir.path());
    b.add_perturbed(records.clone()).unwrap();
    let ds = b.build().unwrap();
    let train: BTreeSet<&str> = ds.train_tasks.iter().map(String::as_str).collect();
    let test: BTreeSet<&str> = ds.test_tasks.iter().map(String::as_str).collect();
    assert!(train.is_disjoint(&test) && !test.is_empty() && !train.is_empty());
    assert_eq!(train.len() + test.len(), priors.len());
    let edges: Vec<_> = graph.transitions().collect();
    for s in ds.train.iter().chain(&ds.test) {
        let source = &priors.iter().find(|p| p.id == s.task).unwrap();
        assert_eq!(s.input.history.len(), s.step);
        match source.steps.get(s.step) {
            Some(step) => {
                assert_eq!(s.edge, Some(step.edge));
                let action = &edges[step.edge as usize].2.action;
                assert_eq!(
                    s.truth.tool,
                    sage_eval::tool_call(
                        &sage_eval::StepAction::Act(action.clone()),
                        &s.input.screen,
                        CoordSystem::Abs
                    )
                );
            }
            None => assert_eq!(
                s.truth.tool,
                ToolAction::Terminate {
                    status: "success".into()
                }
            ),
        }
        if let Some(id) = &s.prior_id {
            let r = by_id[id.as_str()];
            assert_eq!(s.operator, Some(r.operator));
            assert_eq!(s.condition, r.operator.condition());
            assert_eq!(s.truth.label, Some(r.label));
            assert_eq!(s.truth.trusted, r.trusted);
            let c = s.checks.as_ref().unwrap();
            assert_eq!(c.goal, r.label != Reliability::Ignore);
            if r.operator == DriftOperator::Identity {
                // The clean prior passes every check at every step.
                assert!(
                    c.history && c.grounding && c.implied() == Reliability::Follow,
                    "{}",
                    s.id()
                );
            }
        } else {
            assert_eq!(s.condition, "none");
        }
    }
    let out = tempfile::tempdir().unwrap();
    write_dataset(&ds, out.path(), &TemplateTeacher).unwrap();
    for rec in records_of(&out.path().join("train.json"))
        .iter()
        .chain(&records_of(&out.path().join("test.json")))
    {
        check_placeholders(rec);
    }
}

/// The whole path on a simulator app: explore it (with screenshots), build priors and
/// all six perturbations, build and write the dataset, and check every sample against
/// the explored graph and the operators' records.
#[test]
fn simulated_app_dataset_is_correct_sample_by_sample() {
    use sage_explore::{Policy, SimRunSettings, explore_sim, generate};
    let run = tempfile::tempdir().unwrap();
    let app = std::sync::Arc::new(generate(5, 60).unwrap());
    let mut settings = SimRunSettings::new(Policy::Sage, 2, 250);
    settings.screenshots = true;
    let cli = serde_json::Value::Null;
    explore_sim(app, &settings, Some(run.path()), None, &cli, &mut |_| {}).unwrap();
    let graph = UiGraph::load(&run.path().join("graph.json")).unwrap();
    let priors = sage_prior::build_priors(
        &graph,
        &sage_prior::XmlDescriber,
        &sage_prior::BuildConfig::default(),
    )
    .unwrap();
    assert!(priors.len() >= 10, "{} priors", priors.len());
    let perturber =
        sage_perturb::Perturber::new(&graph, &priors, sage_perturb::PerturbConfig::default())
            .unwrap();
    let records: Vec<PerturbedPrior> = priors
        .iter()
        .flat_map(|p| perturber.apply_all(p, 9))
        .filter_map(Result::ok)
        .collect();
    let by_id: BTreeMap<&str, &PerturbedPrior> =
        records.iter().map(|r| (r.id.as_str(), r)).collect();
    let edges: Vec<_> = graph.transitions().collect();

    let build = |seed: u64, out: &Path| {
        let mut b = DatasetBuilder::new(config(
            PromptVariant::FullCot,
            ExportFormat::Sharegpt,
            CoordSystem::Abs,
            seed,
        ));
        b.add_graph(&graph, run.path());
        b.add_perturbed(records.clone()).unwrap();
        let ds = b.build().unwrap();
        let stats = write_dataset(&ds, out, &TemplateTeacher).unwrap();
        (ds, stats)
    };
    let out = tempfile::tempdir().unwrap();
    let (ds, stats) = build(4, out.path());

    // No task in both splits, and every task in one of them.
    let train: BTreeSet<&String> = ds.train_tasks.iter().collect();
    let test: BTreeSet<&String> = ds.test_tasks.iter().collect();
    assert!(train.is_disjoint(&test));
    assert_eq!(train.len() + test.len(), priors.len());
    assert!(!test.is_empty() && !train.is_empty());
    assert!(stats.images > 0, "screenshots of the run are exported");

    for rec in records_of(&out.path().join("train.json"))
        .iter()
        .chain(&records_of(&out.path().join("test.json")))
    {
        check_placeholders(rec);
    }
    let samples = test_samples(out.path());
    assert_eq!(samples.len(), ds.test.len());
    for s in &samples {
        // The true trajectory is the source prior's; its targets are the graph's edges.
        let source = priors.iter().find(|p| p.id == s.task).unwrap();
        if s.step < source.steps.len() {
            let step = &source.steps[s.step];
            let (from, to, t) = edges[step.edge as usize];
            // A step through an overlay's edge lands on the overlay, its `to` behind it.
            assert_eq!((from, to), (step.from, step.edge_target()), "{}", s.id);
            let target = t.action.target().unwrap();
            assert_eq!(s.truth.bounds, Some(target.bounds), "{}", s.id);
            if let ToolAction::Click { coordinate } = &s.truth.tool {
                let c = target.bounds.center();
                assert_eq!(*coordinate, [c.x, c.y], "{}", s.id);
            }
        } else {
            assert_eq!(
                s.truth.tool,
                ToolAction::Terminate {
                    status: "success".into()
                }
            );
        }
        let img = s.input.screen.image.as_ref().expect("a screenshot");
        assert!(out.path().join(img).is_file());
        check_label(s, &by_id);
    }

    // The same seed gives byte-identical files; another seed another split.
    let again = tempfile::tempdir().unwrap();
    build(4, again.path());
    assert!(files(out.path()) == files(again.path()));
    let other = tempfile::tempdir().unwrap();
    build(5, other.path());
    assert!(files(out.path()) != files(other.path()));
}

/// LLaMA-Factory's `_preprocess_image` size rule (hiyouga/LLaMA-Factory
/// `src/llamafactory/data/mm_plugin.py` at ff6d4d1): above `image_max_pixels` both sides
/// are scaled by sqrt(max / area) and truncated; below `image_min_pixels` (32 * 32) grown.
fn llamafactory_size(w: u32, h: u32, max: u64) -> (u32, u32) {
    let area = u64::from(w) * u64::from(h);
    if area > max {
        let f = (max as f64 / area as f64).sqrt();
        return ((f64::from(w) * f) as u32, (f64::from(h) * f) as u32);
    }
    if area < 32 * 32 {
        let f = (1024.0 / area as f64).sqrt();
        return ((f64::from(w) * f) as u32, (f64::from(h) * f) as u32);
    }
    (w, h)
}

/// Asserts that every record's image is one the frameworks feed unchanged under their
/// defaults and that every absolute target lies inside it.
fn check_targets_inside_kept_images(out: &Path, files: &[&str]) -> usize {
    // qwen-vl-utils' MAX_PIXELS (ms-swift's default) and Qwen2.5-VL's processor max.
    const QWEN_MAX: u64 = 16384 * 28 * 28;
    let mut checked = 0;
    for file in files {
        for rec in records_of(&out.join(file)) {
            let meta = &rec["meta"];
            let (w, h) = (
                meta["image_width"].as_u64().unwrap() as u32,
                meta["image_height"].as_u64().unwrap() as u32,
            );
            let img = rec["images"][0].as_str().unwrap();
            assert_eq!(image::image_dimensions(out.join(img)).unwrap(), (w, h));
            assert!(u64::from(w) * u64::from(h) <= sage_eval::DEFAULT_MAX_PIXELS);
            assert_eq!((w % 28, h % 28), (0, 0), "{w}x{h}");
            let lf = llamafactory_size(w, h, sage_eval::DEFAULT_MAX_PIXELS);
            assert_eq!(
                sage_eval::smart_resize(lf.0, lf.1, 3136, QWEN_MAX),
                (w, h),
                "LLaMA-Factory"
            );
            assert_eq!(
                sage_eval::smart_resize(w, h, 3136, QWEN_MAX),
                (w, h),
                "ms-swift"
            );
            let answer = rec["messages"][2]["content"].as_str().unwrap();
            let call = answer.split("<tool_call>\n").nth(1).unwrap();
            let call: Value =
                serde_json::from_str(call.split("\n</tool_call>").next().unwrap()).unwrap();
            for key in ["coordinate", "coordinate2"] {
                if let Some(c) = call["arguments"].get(key) {
                    let (x, y) = (c[0].as_i64().unwrap(), c[1].as_i64().unwrap());
                    assert!(
                        (0..i64::from(w)).contains(&x) && (0..i64::from(h)).contains(&y),
                        "{key} {x},{y} outside {w}x{h} in {file}"
                    );
                    checked += 1;
                }
            }
        }
    }
    checked
}

#[test]
fn default_exports_keep_targets_inside_the_image_the_model_sees() {
    let app = generated_app();
    let records = perturbed(&app);
    let out = tempfile::tempdir().unwrap();
    let cfg = DatasetConfig {
        test_fraction: 0.34,
        seed: 3,
        ..DatasetConfig::default()
    };
    assert_eq!(cfg.max_pixels, Some(sage_eval::DEFAULT_MAX_PIXELS));
    build_into(&app, &records, cfg, out.path());
    let checked = check_targets_inside_kept_images(out.path(), &["train.json", "test.json"]);
    assert!(checked > 20, "{checked} targets");
    // The recipes state the same budget and find the images.
    let yaml = std::fs::read_to_string(out.path().join("llamafactory_sft.yaml")).unwrap();
    assert!(yaml.contains("image_max_pixels: 589824"), "{yaml}");
    assert!(yaml.contains("dataset: sage_train") && yaml.contains("eval_dataset: sage_test"));
    let sh = std::fs::read_to_string(out.path().join("swift_sft.sh")).unwrap();
    assert!(sh.contains("ROOT_IMAGE_DIR=\"$DIR\"") && sh.contains("--val_dataset"));
    let readme = std::fs::read_to_string(out.path().join("README.md")).unwrap();
    assert!(readme.contains("532x952"), "{readme}");
}

/// The number after `key` in a recipe (`cutoff_len: N`, `--max_length N`).
fn recipe_number(text: &str, key: &str) -> usize {
    let rest = text
        .split(key)
        .nth(1)
        .unwrap_or_else(|| panic!("no {key} in {text}"));
    let digits: String = rest
        .trim_start()
        .chars()
        .take_while(char::is_ascii_digit)
        .collect();
    digits.parse().unwrap()
}

#[test]
fn recipes_cutoff_holds_the_longest_record() {
    // Screenshots of 1440x2560 kept at their size: 52 x 92 = 4,784 image tokens alone, so
    // no record fits the common cutoff of 4096, and neither framework may truncate one
    // (LLaMA-Factory's cutoff_len) or drop it (ms-swift's max_length, truncation_strategy
    // delete).
    let app = generated_app();
    for entry in std::fs::read_dir(app.dir.path().join("shots")).unwrap() {
        let path = entry.unwrap().path();
        image::RgbImage::from_pixel(1440, 2560, image::Rgb([10, 80, 160]))
            .save(&path)
            .unwrap();
    }
    let records = perturbed(&app);
    for (format, tool_format) in [
        (ExportFormat::Sharegpt, sage_eval::ToolFormat::Text),
        (ExportFormat::Swift, sage_eval::ToolFormat::Qwen),
    ] {
        let out = tempfile::tempdir().unwrap();
        let mut cfg = config(PromptVariant::FullCot, format, CoordSystem::Abs, 3);
        assert_eq!(cfg.max_pixels, None, "original size");
        cfg.tool_format = tool_format;
        build_into(&app, &records, cfg, out.path());
        let yaml = std::fs::read_to_string(out.path().join("llamafactory_sft.yaml")).unwrap();
        let sh = std::fs::read_to_string(out.path().join("swift_sft.sh")).unwrap();
        let cutoff = recipe_number(&yaml, "\ncutoff_len:");
        assert_eq!(recipe_number(&sh, "--max_length"), cutoff, "{sh}");
        assert!(cutoff >= 4096 && cutoff % 1024 == 0, "{cutoff}");
        // A record's tokens are at most its image's 28x28 cells (each side rounded up, as
        // the processors may) plus one token per byte of text (byte-level BPE).
        let ext = format.extension();
        let mut recs = records_of(&out.path().join(format!("train.{ext}")));
        recs.extend(records_of(&out.path().join(format!("test.{ext}"))));
        assert!(!recs.is_empty());
        let mut longest = 0;
        for rec in &recs {
            let w = rec["meta"]["image_width"].as_u64().unwrap() as usize;
            let h = rec["meta"]["image_height"].as_u64().unwrap() as usize;
            assert_eq!((w, h), (1440, 2560));
            let text: usize = rec["messages"]
                .as_array()
                .unwrap()
                .iter()
                .map(|m| m["content"].as_str().unwrap().len())
                .sum::<usize>()
                + rec["tools"].as_str().map_or(0, str::len);
            longest = longest.max(w.div_ceil(28) * h.div_ceil(28) + text);
        }
        assert!(longest > 4096, "premise: {longest}");
        assert!(
            longest <= cutoff,
            "{longest} tokens > cutoff {cutoff} ({tool_format:?})"
        );
    }
}

#[test]
fn aitz_default_export_keeps_targets_inside_the_image() {
    let file = Path::new(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../shared/fixtures/datasets/aitz_coat/data-example"
    ))
    .join("GOOGLE_APPS-523638528775825151/GOOGLE_APPS-523638528775825151.json");
    if !file.exists() {
        eprintln!(
            "skipping: {} not found (no shared fixtures)",
            file.display()
        );
        return;
    }
    let mut b = DatasetBuilder::new(DatasetConfig {
        test_fraction: 1.0,
        coords: CoordSystem::Abs,
        ..DatasetConfig::default()
    });
    b.add_episode(import_aitz(&file).unwrap());
    let out = tempfile::tempdir().unwrap();
    write_dataset(&b.build().unwrap(), out.path(), &TemplateTeacher).unwrap();
    let checked = check_targets_inside_kept_images(out.path(), &["train.json", "test.json"]);
    assert!(checked > 0);
}

#[test]
fn qwen_tool_format_is_qwen_agents_form() {
    let app = generated_app();
    let records = perturbed(&app);
    let out = tempfile::tempdir().unwrap();
    let mut cfg = config(
        PromptVariant::FullCot,
        ExportFormat::Sharegpt,
        CoordSystem::Abs,
        3,
    );
    cfg.tool_format = sage_eval::ToolFormat::Qwen;
    build_into(&app, &records, cfg, out.path());
    let test = records_of(&out.path().join("test.json"));
    assert!(!test.is_empty());
    for rec in records_of(&out.path().join("train.json"))
        .iter()
        .chain(&test)
    {
        let system = rec["messages"][0]["content"].as_str().unwrap();
        let (w, h) = (&rec["meta"]["image_width"], &rec["meta"]["image_height"]);
        assert!(
            system.contains("\n\n# Tools\n\nYou may call one or more functions"),
            "{system}"
        );
        assert!(system.contains(&format!("* The screen's resolution is {w}x{h}.")));
        assert!(system.contains(
            "<tools>\n{\"type\": \"function\", \"function\": {\"name\": \"mobile_use\", "
        ));
        // The tool list is valid JSON, as qwen-agent writes it.
        let tools = system
            .split("<tools>\n")
            .nth(1)
            .unwrap()
            .split("\n</tools>")
            .next()
            .unwrap();
        let tools: Value = serde_json::from_str(tools).unwrap();
        assert_eq!(tools["function"]["parameters"]["required"][0], "action");
        let answer = rec["messages"][2]["content"].as_str().unwrap();
        let call = answer.split("<tool_call>\n").nth(1).unwrap();
        let call = call.strip_suffix("\n</tool_call>").unwrap();
        assert!(
            call.starts_with("{\"name\": \"mobile_use\", \"arguments\": {\"action\": \""),
            "{call}"
        );
        // Python's json.dumps separators: re-serialising gives the same text.
        let v: Value = serde_json::from_str(call).unwrap();
        assert!(!call.contains("\":\"") && !call.contains(",\""), "{call}");
        assert_eq!(v["name"], "mobile_use");
    }
}

#[test]
fn framework_tool_format_uses_each_frameworks_tool_columns() {
    let app = generated_app();
    let records = perturbed(&app);
    let mut answers = Vec::new();
    for format in [ExportFormat::Sharegpt, ExportFormat::Swift] {
        let out = tempfile::tempdir().unwrap();
        let mut cfg = config(PromptVariant::FullCot, format, CoordSystem::Abs, 3);
        cfg.tool_format = sage_eval::ToolFormat::Framework;
        build_into(&app, &records, cfg, out.path());
        let ext = format.extension();
        let lf = format == ExportFormat::Sharegpt;
        // Each export carries the recipe of the one framework that reads it.
        assert_eq!(out.path().join("llamafactory_sft.yaml").exists(), lf);
        assert_eq!(out.path().join("dataset_info.json").exists(), lf);
        assert_eq!(out.path().join("swift_sft.sh").exists(), !lf);
        if lf {
            let info: Value = serde_json::from_str(
                &std::fs::read_to_string(out.path().join("dataset_info.json")).unwrap(),
            )
            .unwrap();
            assert_eq!(info["sage_train"]["columns"]["tools"], "tools");
            assert_eq!(info["sage_train"]["tags"]["function_tag"], "function_call");
        } else {
            let sh = std::fs::read_to_string(out.path().join("swift_sft.sh")).unwrap();
            assert!(sh.contains("--agent_template hermes"));
        }
        let mut recs = records_of(&out.path().join(format!("train.{ext}")));
        recs.extend(records_of(&out.path().join(format!("test.{ext}"))));
        assert!(!recs.is_empty());
        for rec in &recs {
            let system = rec["messages"][0]["content"].as_str().unwrap();
            assert!(!system.contains("# Tools"), "{system}");
            let tools: Value = serde_json::from_str(rec["tools"].as_str().unwrap()).unwrap();
            let (w, h) = (&rec["meta"]["image_width"], &rec["meta"]["image_height"]);
            assert_eq!(tools[0]["function"]["name"], "mobile_use");
            let desc = tools[0]["function"]["description"].as_str().unwrap();
            assert!(desc.contains(&format!("The screen's resolution is {w}x{h}.")));
            let msgs = rec["messages"].as_array().unwrap();
            let answer = if lf {
                // user, then one function_call turn (LLaMA-Factory's alternation).
                assert_eq!(msgs.len(), 3);
                assert_eq!(msgs[2]["role"], "function_call");
                msgs[2]["content"].as_str().unwrap().to_string()
            } else {
                assert_eq!(msgs.len(), 4);
                assert_eq!(msgs[2]["role"], "assistant");
                assert_eq!(msgs[3]["role"], "tool_call");
                let call: Value =
                    serde_json::from_str(msgs[3]["content"].as_str().unwrap()).unwrap();
                assert_eq!(call["name"], "mobile_use");
                // What ms-swift's hermes template makes of the two turns.
                format!(
                    "{}<tool_call>\n{}\n</tool_call>",
                    msgs[2]["content"].as_str().unwrap(),
                    msgs[3]["content"].as_str().unwrap()
                )
            };
            assert!(answer.starts_with("Thought: "), "{answer}");
            assert!(answer.contains("\nAction: "), "{answer}");
            answers.push(answer);
        }
    }
    // Both frameworks are trained on the same answers.
    let (a, b) = answers.split_at(answers.len() / 2);
    assert_eq!(a, b);
}

/// The AndroidControl record of the fixtures (smolagents form), whose screenshot was
/// replaced by a placeholder: as it is, the importer names the field it cannot use; with
/// blank screenshots of the size the placeholder states (1080x2400) in its place, the
/// record's own actions become step samples whose targets the export keeps inside the image.
#[test]
fn androidcontrol_fixture_record_imports() {
    use base64::Engine as _;
    let file = Path::new(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../shared/fixtures/datasets/androidcontrol_smolagents"
    ))
    .join("smolagents_android-control_sample.no_screenshots.json");
    if !file.exists() {
        eprintln!(
            "skipping: {} not found (no shared fixtures)",
            file.display()
        );
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let e = sage_eval::import_androidcontrol(&file, &dir.path().join("img"))
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("smolagents_android-control_sample.no_screenshots.json: line 1: field `screenshots_b64`: 1 screenshots for 3 actions"),
        "{e}"
    );
    let mut rec: Value = serde_json::from_str(&std::fs::read_to_string(&file).unwrap()).unwrap();
    let mut png = std::io::Cursor::new(Vec::new());
    image::RgbImage::new(1080, 2400)
        .write_to(&mut png, image::ImageFormat::Png)
        .unwrap();
    let shot = base64::engine::general_purpose::STANDARD.encode(png.get_ref());
    let n = rec["actions"].as_array().unwrap().len();
    rec["screenshots_b64"] = Value::from(vec![shot; n + 1]);
    let with_shots = dir.path().join("episode.json");
    std::fs::write(&with_shots, rec.to_string()).unwrap();
    let eps = sage_eval::import_androidcontrol(&with_shots, &dir.path().join("img")).unwrap();
    assert_eq!(eps.len(), 1);
    assert_eq!(eps[0].task, "androidcontrol/13");
    assert_eq!(eps[0].app, "CruiseDeals");
    assert_eq!(eps[0].steps.len(), n + 1);
    let mut b = DatasetBuilder::new(DatasetConfig {
        test_fraction: 1.0,
        ..DatasetConfig::default()
    });
    b.add_episode(eps.into_iter().next().unwrap());
    let out = tempfile::tempdir().unwrap();
    write_dataset(&b.build().unwrap(), out.path(), &TemplateTeacher).unwrap();
    let test = records_of(&out.path().join("test.json"));
    assert_eq!(test.len(), n + 1);
    // open, the recorded click (in the 504x1120 image the export writes), a swipe up, STOP.
    let answers: Vec<&str> = test
        .iter()
        .map(|r| r["messages"][2]["content"].as_str().unwrap())
        .collect();
    assert!(
        answers[0].contains(r#""action":"open","text":"CruiseDeals""#),
        "{}",
        answers[0]
    );
    let call: Value = serde_json::from_str(
        answers[1]
            .split("<tool_call>\n")
            .nth(1)
            .unwrap()
            .trim_end_matches("\n</tool_call>"),
    )
    .unwrap();
    let xy = &call["arguments"]["coordinate"];
    assert_eq!(call["arguments"]["action"], "click");
    // 313 * 504 / 1080 = 146.1, 708 * 1120 / 2400 = 330.4
    assert!((xy[0].as_i64().unwrap() - 146).abs() <= 1, "{xy}");
    assert!((xy[1].as_i64().unwrap() - 330).abs() <= 1, "{xy}");
    assert!(answers[2].contains("Action: swipe up"), "{}", answers[2]);
    assert!(answers[3].contains(r#""terminate""#), "{}", answers[3]);
    let checked = check_targets_inside_kept_images(out.path(), &["test.json"]);
    assert!(checked > 0);
}
