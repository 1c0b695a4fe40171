//! Hostile input for sage-eval: dataset export never writes outside its output folder
//! (names from outside are sanitised; `..`, absolute paths and symbolic links refused),
//! and the JSONL readers reject broken bytes naming the file and the line.

use std::path::{Component, Path, PathBuf};

use proptest::prelude::*;
use sage_eval::{
    DatasetBuilder, DatasetConfig, ImportedEpisode, ImportedStep, StepAction, read_predictions,
    read_test_samples, resolve_inside, safe_relative, slug, write_dataset,
};
use sage_graph::{Action, Screen};

const XML: &str = r#"<hierarchy rotation="0"><node class="android.widget.FrameLayout" package="com.x" bounds="[0,0][1080,1920]"><node class="android.widget.Button" resource-id="com.x:id/ok" text="OK" clickable="true" package="com.x" bounds="[10,10][200,100]"/></node></hierarchy>"#;

/// Episodes whose app and task names try to climb out of the output folder.
fn hostile_episodes(shot: &Path) -> Vec<ImportedEpisode> {
    let screen = Screen::parse(XML, "<test>").expect("screen");
    let names = [
        ("../../escape", "/etc/passwd"),
        ("..", "a/../../b"),
        ("C:\\windows", "..\\..\\x"),
        ("com.x", "task"),
    ];
    names
        .iter()
        .map(|(app, task)| ImportedEpisode {
            task: (*task).into(),
            app: (*app).into(),
            goal: "press back".into(),
            steps: vec![
                ImportedStep {
                    screen: screen.clone(),
                    image: Some(shot.to_path_buf()),
                    action: StepAction::Act(Action::Back),
                },
                ImportedStep {
                    screen: screen.clone(),
                    image: Some(shot.to_path_buf()),
                    action: StepAction::Stop { success: true },
                },
            ],
        })
        .collect()
}

/// A sandbox with a screenshot in `src/` and an empty `outside/` that must stay empty.
struct Sandbox {
    dir: tempfile::TempDir,
}

impl Sandbox {
    fn new() -> Self {
        let dir = tempfile::tempdir().expect("temp dir");
        std::fs::create_dir_all(dir.path().join("src")).expect("src");
        std::fs::create_dir_all(dir.path().join("outside")).expect("outside");
        image::RgbImage::from_pixel(54, 96, image::Rgb([200, 10, 10]))
            .save(dir.path().join("src/shot.png"))
            .expect("png");
        Sandbox { dir }
    }
    fn path(&self, rel: &str) -> PathBuf {
        self.dir.path().join(rel)
    }
    fn export(&self, out: &Path) -> Result<(), String> {
        let mut b = DatasetBuilder::new(DatasetConfig {
            test_fraction: 0.5,
            ..DatasetConfig::default()
        });
        for ep in hostile_episodes(&self.path("src/shot.png")) {
            b.add_episode(ep);
        }
        let ds = b.build().map_err(|e| e.to_string())?;
        write_dataset(&ds, out, &sage_eval::TemplateTeacher)
            .map(|_| ())
            .map_err(|e| e.to_string())
    }
    fn outside_is_empty(&self) -> bool {
        walk(&self.path("outside")).is_empty()
    }
}

/// Every file (not folder) below `dir`, following no links.
fn walk(dir: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        let Ok(rd) = std::fs::read_dir(&d) else {
            continue;
        };
        for e in rd.flatten() {
            let p = e.path();
            let ft = e.file_type().expect("file type");
            if ft.is_dir() {
                stack.push(p);
            } else {
                out.push(p);
            }
        }
    }
    out.sort();
    out
}

#[test]
fn hostile_app_and_task_names_never_lead_outside_the_output_folder() {
    let sb = Sandbox::new();
    let out = sb.path("out");
    sb.export(&out).expect("export with sanitised names");
    let files = walk(sb.dir.path());
    assert!(files.len() > 5, "{files:?}");
    for f in &files {
        assert!(
            f.starts_with(&out) || f.starts_with(sb.path("src")),
            "written outside the output folder: {}",
            f.display()
        );
        let rel = f.strip_prefix(sb.dir.path()).expect("inside the sandbox");
        assert!(
            rel.components().all(|c| matches!(c, Component::Normal(_))),
            "{}",
            rel.display()
        );
    }
    assert!(sb.outside_is_empty());
    // Every path a record names resolves inside the output folder.
    for s in read_test_samples(&out.join("test_samples.jsonl")).expect("test samples") {
        let screen = &s.input.screen;
        for rel in std::iter::once(&screen.xml).chain(screen.image.as_ref()) {
            let p = resolve_inside(&out, rel).expect("a safe relative path");
            assert!(p.is_file(), "{} is not a written file", p.display());
        }
    }
}

#[cfg(unix)]
#[test]
fn symbolic_links_in_the_output_folder_are_refused_and_nothing_leaks() {
    for link in ["images", "screens", "test_samples.jsonl", "stats.json"] {
        let sb = Sandbox::new();
        let out = sb.path("out");
        std::fs::create_dir_all(&out).expect("out");
        let target = if link.contains('.') {
            sb.path("outside/victim")
        } else {
            sb.path("outside")
        };
        std::os::unix::fs::symlink(&target, out.join(link)).expect("symlink");
        let err = sb
            .export(&out)
            .expect_err(&format!("wrote through the link {link}"));
        assert!(err.contains("symbolic link"), "{link}: {err}");
        assert!(sb.outside_is_empty(), "{link}: a file was written outside");
    }
}

#[test]
fn jsonl_readers_name_the_file_and_line_of_broken_bytes() {
    let dir = tempfile::tempdir().expect("temp dir");
    let path = dir.path().join("preds.jsonl");
    for (bytes, line) in [
        (b"\n\n{\"id\": \"caf\xe9\"}\n".to_vec(), 3),
        (
            format!("{}{}\n", "[".repeat(100_000), "]".repeat(100_000)).into_bytes(),
            1,
        ),
        (b"{\"id\": \"a\x00\"}\n".to_vec(), 1),
        (b"{\"id\": \"a\"".to_vec(), 1),
    ] {
        std::fs::write(&path, &bytes).expect("write");
        for msg in [
            read_predictions(&path).expect_err("broken").to_string(),
            read_test_samples(&path).expect_err("broken").to_string(),
        ] {
            assert!(msg.starts_with(&path.display().to_string()), "{msg}");
            assert!(msg.contains(&format!("line {line}")), "{msg}");
        }
    }
}

#[test]
fn jsonl_readers_refuse_files_and_lines_over_their_limits_naming_file_and_line() {
    let dir = tempfile::tempdir().expect("temp dir");
    let path = dir.path().join("test_samples.jsonl");
    let short = "{\"id\": \"a\"}";
    let long = "{\"id\": \"abc\"}";
    std::fs::write(&path, format!("{short}\n\n{long}\n")).expect("write");
    let limits = |max_file_bytes, max_line_bytes| sage_prior::JsonlLimits {
        max_file_bytes,
        max_line_bytes,
    };
    let read = |l| sage_eval::read_jsonl_with_limits::<serde_json::Value>(&path, l);
    assert_eq!(
        read(limits(1 << 20, long.len()))
            .expect("at the limit")
            .len(),
        2
    );
    let msg = read(limits(1 << 20, long.len() - 1))
        .expect_err("line too long")
        .to_string();
    assert!(msg.starts_with(&path.display().to_string()), "{msg}");
    assert!(msg.contains("line 3: line longer than the limit"), "{msg}");
    let size = std::fs::metadata(&path).expect("size").len();
    let msg = read(limits(size - 1, 1 << 20))
        .expect_err("file too large")
        .to_string();
    assert!(msg.starts_with(&path.display().to_string()), "{msg}");
    assert!(msg.contains("more than the limit"), "{msg}");
    // A sparse file one byte over the default limit: refused by both dataset readers
    // from its metadata, without reading gigabytes.
    std::fs::File::create(&path)
        .and_then(|f| f.set_len(sage_prior::MAX_JSONL_FILE_BYTES + 1))
        .expect("sparse file");
    for msg in [
        read_predictions(&path).expect_err("huge").to_string(),
        read_test_samples(&path).expect_err("huge").to_string(),
    ] {
        assert!(msg.starts_with(&path.display().to_string()), "{msg}");
        assert!(msg.contains("more than the limit"), "{msg}");
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 2000, ..ProptestConfig::default() })]

    /// Whatever a dataset file names, an accepted relative path stays below its base.
    #[test]
    fn accepted_relative_paths_stay_inside(s in "[a-z./\\\\:~ ]{0,24}|\\PC{0,16}") {
        if let Ok(p) = safe_relative(&s) {
            prop_assert!(p.is_relative());
            prop_assert!(p.components().all(|c| matches!(c, Component::Normal(_))), "{p:?}");
            let base = Path::new("/base/out");
            prop_assert!(base.join(&p).starts_with(base));
            prop_assert!(!s.split(['/', '\\']).any(|c| c == ".."));
        }
    }

    /// A slug is one safe path component: joined into a path it is always accepted and
    /// names a file directly below its folder.
    #[test]
    fn slugs_are_single_safe_components(s in "\\PC{0,24}|[./\\\\]{0,6}") {
        let g = slug(&s);
        prop_assert!(!g.is_empty());
        prop_assert!(!g.contains(['/', '\\', ':']));
        prop_assert!(g.chars().any(|c| c != '.'), "{g:?}");
        let rel = format!("images/{g}/{g}.png");
        let p = safe_relative(&rel).map_err(|e| TestCaseError::fail(e.to_string()))?;
        prop_assert_eq!(p.components().count(), 3);
    }
}

#[test]
fn known_escapes_are_refused() {
    for bad in [
        "",
        "..",
        "../x",
        "a/../../x",
        "a/..",
        "/etc/passwd",
        "\\\\server\\share",
        "C:\\x",
        "c:x",
        "./../x",
        "a\\..\\..\\x",
    ] {
        assert!(safe_relative(bad).is_err(), "accepted {bad:?}");
    }
}
