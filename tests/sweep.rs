//! A sweep's report end to end: two variants of the tiny peg evaluation, the aggregate report
//! against the variants' own summaries, its page opened in headless Chromium, and
//! `orchestrate report` on a sweep built in part.

use std::path::Path;
use std::process::{Command, ExitCode};

use orchestrate::engine::Output;
use orchestrate::evaluate::Criterion;
use orchestrate::report::sweep;
use orchestrate::stages::ReportOutput;

mod common;
use common::TINY_EVALUATION;

/// The tiny evaluation with `sweep`.
fn cli(cache: &Path, reports: &Path, sweep: &str, command: &str) -> ExitCode {
    common::peg_cli(cache, reports, &sets(sweep), command)
}

fn sets(sweep: &str) -> Vec<&str> {
    TINY_EVALUATION.iter().copied().chain([sweep]).collect()
}

const BOTH: &str = "sweep={grid: {evaluate.policy.iterations: [1, 2]}}";
const FIRST: &str = "sweep={grid: {evaluate.policy.iterations: [1]}}";

/// `(variant, set, model, criterion, measure) -> (successes, trials)` from a sweep's CSV.
fn csv_counts(text: &str) -> Vec<(String, String, String, String, String, u64, u64)> {
    text.lines()
        .skip(1)
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            // variant, iterations, set, model, criterion, measure, successes, trials, ...
            (
                f[0].into(),
                f[2].into(),
                f[3].into(),
                f[4].into(),
                f[5].into(),
                f[6].parse().unwrap(),
                f[7].parse().unwrap(),
            )
        })
        .collect()
}

#[test]
fn a_sweep_has_one_report_that_agrees_with_its_variants_and_opens_offline() {
    let (cache, reports) = (
        common::scratch("sweep-cache"),
        common::scratch("sweep-reports"),
    );
    assert_eq!(cli(&cache, &reports, BOTH, "run"), ExitCode::SUCCESS);
    // The `--set`s make a variant of the file: its labels and reports carry their name.
    let stem = common::peg_variant(&sets(BOTH));
    let page_dir = reports.join(&stem);
    for f in [sweep::MARKDOWN, sweep::CSV, sweep::HTML] {
        assert!(page_dir.join(f).is_file(), "{f}");
    }
    for ext in ["svg", "png"] {
        let plot = page_dir.join(format!("plots/rate-evaluate-policy-iterations.{ext}"));
        assert!(plot.is_file(), "{}", plot.display());
    }

    // Every row of the sweep's table is its variant's own summary.
    let files = orchestrate::engine::FileHasher::open(cache.join("files.json"));
    let dag = common::load(Path::new("experiments/peg.yaml"), &sets(BOTH), &files)
        .unwrap()
        .dag;
    let counts = csv_counts(&std::fs::read_to_string(page_dir.join(sweep::CSV)).unwrap());
    assert_eq!(
        counts.len(),
        2 * Criterion::all().len() * 3,
        "2 variants x every criterion x 3 measures"
    );
    for iterations in [1, 2] {
        let variant = format!("{stem}[iterations={iterations}]");
        let out = common::out_dir(
            &cache,
            &dag,
            &format!("peg[iterations={iterations}]/report"),
        );
        let entries = ReportOutput::at(&out).summaries().unwrap();
        assert_eq!(entries.len(), 1);
        let e = &entries[0];
        for (criterion, rates) in Criterion::all()
            .into_iter()
            .map(|c| (c.name(), e.summary.rates(c)))
        {
            for (measure, rate) in [
                ("task", &rates.task),
                ("pick", &rates.pick),
                ("place", &rates.place),
            ] {
                let row = counts
                    .iter()
                    .find(|c| c.0 == variant && c.3 == criterion && c.4 == measure)
                    .unwrap_or_else(|| panic!("{variant} {criterion} {measure}"));
                assert_eq!((&row.1, &row.2), (&e.set_title, &e.model_title));
                assert_eq!((row.5, row.6), (rate.successes as u64, rate.trials as u64));
            }
        }
    }

    // The page in a browser: it renders, its images decode, and it asks for nothing. A control
    // page with one outside image shows that such a request would be seen.
    let control = reports.join("control.html");
    std::fs::write(
        &control,
        "<html><body><img src=\"http://127.0.0.1:9/x.png\"></body></html>",
    )
    .unwrap();
    let (_, control_requests) = open_in_chromium(&control, &reports.join("control.json"));
    assert_eq!(control_requests, ["http://127.0.0.1:9/x.png"]);
    let (dom, requests) = open_in_chromium(&page_dir.join("index.html"), &reports.join("net.json"));
    assert!(
        dom.contains("data-images=\"2\""),
        "two contact sheets: {dom:.400}"
    );
    assert!(dom.contains("data-broken-images=\"0\""), "{dom:.400}");
    assert!(dom.contains("<svg"), "the plots are inlined");
    assert!(
        requests.is_empty(),
        "requests that leave the file: {requests:?}"
    );
    let _ = std::fs::remove_dir_all(&cache);
    let _ = std::fs::remove_dir_all(&reports);
}

/// The page of a 2 x 2 sweep of the peg as users see it: crop 64 and 128 times camera
/// randomisation off and on, both evaluation sets under their long titles, physical rates
/// below 0.4, a base shared by every variant. Opened at 1400 px in headless Chromium: every
/// plot is there, no text runs outside its image, none covers a data point (the legends sit
/// below the panels), and the screenshot is taken.
#[test]
fn a_two_by_two_sweep_page_reads_at_1400_px() {
    use orchestrate::evaluate::{Rate, Rates, Summary};
    use orchestrate::report::sweep::{self, Built, Outcome, Row, VariantResult};
    use serde_json::json;

    let rates = |k: usize, n: usize| Rates {
        task: Rate::new(k, n),
        pick: Rate::new(k, n),
        place: Rate::new(k, k),
        failures: Default::default(),
        causes: Default::default(),
    };
    let summary = |geometric: usize, physical: usize, n: usize| Summary {
        frames: n,
        rates: [
            (Criterion::GEOMETRIC, rates(geometric, n)),
            (Criterion::PHYSICAL, rates(physical, n)),
        ]
        .into(),
        quality: None,
        disagreements: Default::default(),
    };
    let sets = [
        (
            "same-camera",
            "Table 1: the training camera's extrinsics (20 frames)",
            20,
        ),
        (
            "other-camera",
            "Table 2: a different camera's extrinsics (40 frames)",
            40,
        ),
    ];
    let mut variants = Vec::new();
    for (i, crop) in [64, 128].into_iter().enumerate() {
        for (j, jitter) in [json!(null), json!({"position_m": 0.15, "target_m": 0.05})]
            .into_iter()
            .enumerate()
        {
            let mut rows = Vec::new();
            for (s, (name, title, n)) in sets.iter().enumerate() {
                for (model, model_title, g, p) in [
                    (
                        "finetuned",
                        "Fine-tuned GQCNN (peg)",
                        10 + 3 * i + 2 * j + s,
                        1 + i + j + 2 * s,
                    ),
                    (
                        "base",
                        "Pre-trained GQCNN-2.0 (shipped base)",
                        12 + s,
                        3 + s,
                    ),
                ] {
                    rows.push(Row {
                        set_name: name.to_string(),
                        model_name: model.into(),
                        set: title.to_string(),
                        model: model_title.into(),
                        outcome: Outcome::Trials(summary(g.min(*n), p, *n)),
                        sheet: None,
                    });
                }
            }
            let label = format!("peg[crop_size={crop},camera_jitter={j}]");
            variants.push(VariantResult {
                variant: label.clone(),
                label,
                assignments: vec![
                    ("build.crop_size".into(), json!(crop)),
                    ("render.camera_jitter".into(), jitter),
                ],
                built: Some(Built {
                    rows,
                    curve: Some(
                        (1..=60)
                            .map(|e| (e as f64, 0.5 / e as f64, 0.5 + 0.008 * e as f64))
                            .collect(),
                    ),
                }),
            });
        }
    }
    let dir = common::scratch("sweep-page");
    let files = sweep::write(&dir, "peg-2x2", &variants).unwrap();
    let plots = files.iter().filter(|f| f.ends_with(".svg")).count();
    assert_eq!(
        plots, 4,
        "rate against each key, the fine-tune's heat map, curves: {files:?}"
    );
    let (dom, _) = open_in_chromium(&dir.join("index.html"), &dir.join("net.json"));
    let faults = dom
        .split("data-layout-faults=\"")
        .nth(1)
        .and_then(|s| s.split('"').next())
        .unwrap_or("(no layout check ran)");
    assert!(
        dom.contains(&format!("data-plots=\"{plots}\"")),
        "{dom:.600}"
    );
    assert!(
        dom.contains("data-text-outside=\"0\""),
        "text outside its image: {faults}"
    );
    assert!(
        dom.contains("data-text-over-points=\"0\""),
        "text over a data point: {faults}"
    );
    let shot = dir.join("page.png");
    screenshot_in_chromium(&dir.join("index.html"), &shot, 1400, 3000);
    let png = std::fs::read(&shot).unwrap();
    assert_eq!(&png[1..4], b"PNG");
    assert_eq!(u32::from_be_bytes(png[16..20].try_into().unwrap()), 1400);
    let _ = std::fs::remove_dir_all(&dir);
}

fn chromium() -> &'static str {
    ["chromium", "chromium-browser"]
        .into_iter()
        .find(|c| {
            Command::new(c)
                .arg("--version")
                .output()
                .is_ok_and(|o| o.status.success())
        })
        .expect("Chromium is installed by scripts/setup")
}

/// A `width` x `height` screenshot of `page`, after its scripts ran.
fn screenshot_in_chromium(page: &Path, png: &Path, width: u32, height: u32) {
    in_chromium(
        page,
        &[
            format!("--window-size={width},{height}"),
            "--hide-scrollbars".into(),
            format!("--screenshot={}", png.display()),
        ],
    );
}

/// Runs headless Chromium on `page` with `args`; returns what it printed.
fn in_chromium(page: &Path, args: &[String]) -> Vec<u8> {
    let out = Command::new(chromium())
        .args([
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--no-first-run",
        ])
        .args(args)
        .arg(format!("file://{}", page.canonicalize().unwrap().display()))
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    out.stdout
}

/// Loads `page` in headless Chromium; returns the DOM after load and the URLs the page asked
/// for (from Chromium's net log: requests made for a `file://` top frame, not the browser's
/// own background ones).
fn open_in_chromium(page: &Path, net_log: &Path) -> (String, Vec<String>) {
    let dom = in_chromium(
        page,
        &[
            format!("--log-net-log={}", net_log.display()),
            "--virtual-time-budget=5000".into(),
            "--dump-dom".into(),
        ],
    );
    let log: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(net_log).unwrap()).unwrap();
    let mut urls: Vec<String> = log["events"]
        .as_array()
        .unwrap()
        .iter()
        .filter_map(|e| {
            let p = &e["params"];
            let for_the_page = p["network_isolation_key"]
                .as_str()
                .is_some_and(|k| k.starts_with("file://"));
            p["url"].as_str().filter(|_| for_the_page).map(String::from)
        })
        .collect();
    urls.sort();
    urls.dedup();
    (String::from_utf8_lossy(&dom).into_owned(), urls)
}

#[test]
fn report_on_a_sweep_built_in_part_names_what_is_missing_and_writes_what_exists() {
    let (cache, reports) = (
        common::scratch("partial-cache"),
        common::scratch("partial-reports"),
    );
    // One variant of the two, under the key the full sweep gives it.
    assert_eq!(cli(&cache, &reports, FIRST, "run"), ExitCode::SUCCESS);
    let _ = std::fs::remove_dir_all(&reports);
    let store = orchestrate::engine::Store::open(&cache).unwrap();
    let before = store.keys().unwrap().len();
    assert_eq!(cli(&cache, &reports, BOTH, "report"), ExitCode::from(1));
    let stem = common::peg_variant(&sets(BOTH));
    let md = std::fs::read_to_string(reports.join(&stem).join(sweep::MARKDOWN)).unwrap();
    assert!(md.contains("2 variants, 1 built"), "{md}");
    assert!(
        md.contains(&format!("Not built yet: {stem}[iterations=2].")),
        "{md}"
    );
    assert!(md.contains("| 1 | Two frames | Shipped base |"), "{md}");
    // The built variant's own tables are published; nothing else ran.
    assert!(
        reports
            .join(format!("{stem}[iterations=1]/tables.md"))
            .is_file()
    );
    assert!(!reports.join(format!("{stem}[iterations=2]")).exists());
    assert_eq!(store.keys().unwrap().len(), before, "report runs no stage");
    let _ = std::fs::remove_dir_all(&cache);
    let _ = std::fs::remove_dir_all(&reports);
}
