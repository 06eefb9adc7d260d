//! `sylva view`: the scene files `simulate` and `eval --record` write, the page built from them,
//! and the page in a real browser (headless Chromium: it loads with no error and draws the map).
//! The browser part runs where Chromium is installed (`.ci/run` installs it and sets
//! `SYLVA_BROWSER_TEST=1`, which makes a missing Chromium a failure).

use base64::Engine;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn sylva(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_sylva")).args(args).output().expect("run sylva")
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("sylva-test-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

fn ok(o: Output) -> String {
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    String::from_utf8_lossy(&o.stdout).into_owned()
}

fn json(path: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

fn bytes(v: &serde_json::Value) -> Vec<u8> {
    base64::engine::general_purpose::STANDARD.decode(v.as_str().unwrap()).unwrap()
}

/// The scenes inside a page (the JSON block, `<\/` turned back into `</`).
fn page_scenes(html: &str) -> serde_json::Value {
    let start = html.find(r#"id="sylva-scenes">"#).unwrap() + r#"id="sylva-scenes">"#.len();
    let end = start + html[start..].find("</script>").unwrap();
    serde_json::from_str(&html[start..end].replace("<\\/", "</")).unwrap()
}

#[test]
fn simulate_scene_matches_its_arrays_and_view_embeds_it() {
    let dir = tmp("view-sim");
    let d = dir.to_str().unwrap();
    ok(sylva(&["simulate", "--world", "tree-sparse-1", "--route", "random:20", "--out", d]));
    let summary = json(&dir.join("summary.json"));
    let scene = json(&dir.join("scene.json"));
    assert_eq!(scene["dims"], 3);
    assert_eq!(scene["shape"], serde_json::json!([600, 600, 60]));
    // The occupied voxels are the map's voxels with p > 0.8, in increasing index order.
    let occ: Vec<u32> = bytes(&scene["occupied"])
        .chunks_exact(4)
        .map(|c| u32::from_le_bytes(c.try_into().unwrap()))
        .collect();
    assert_eq!(occ.len() as u64, summary["occupied_voxels"].as_u64().unwrap());
    assert!(occ.windows(2).all(|w| w[0] < w[1]));
    let gt = bytes(&scene["ground_truth"]);
    assert_eq!(gt.len() as u64 / 4, summary["gt_voxels"].as_u64().unwrap());
    // One quality byte per cuboid; predicted wherever a ray crossed the cuboid.
    let (measured, predicted) = (bytes(&scene["measured"]), bytes(&scene["predicted"]));
    assert_eq!((measured.len(), predicted.len()), (60 * 60 * 6, 60 * 60 * 6));
    let observed = predicted.iter().filter(|&&b| b != 255).count() as u64;
    assert_eq!(observed, summary["observed_cuboids"].as_u64().unwrap());
    assert!(measured.iter().filter(|&&b| b != 255).count() > 100);
    assert_eq!(scene["trajectory"].as_array().unwrap().len() as u64, summary["scans"].as_u64().unwrap());
    for f in ["topview-measured.png", "topview-predicted.png"] {
        assert!(std::fs::metadata(dir.join(f)).unwrap().len() > 10_000, "{f}");
    }

    let out = ok(sylva(&["view", d]));
    assert_eq!(out.trim(), dir.join("view.html").to_str().unwrap());
    let html = std::fs::read_to_string(dir.join("view.html")).unwrap();
    assert!(html.starts_with("<!doctype html>"));
    assert!(!html.contains("{{"), "a template field is left");
    assert!(!html.contains("src=\"http") && !html.contains("import "), "the page loads nothing");
    assert!(html.contains("three.js authors"), "three.js's licence is in the page");
    assert!(page_scenes(&html) == serde_json::json!([scene]), "the page's scene differs from scene.json");

    // Bad input: one line, exit 2, nothing written.
    let empty = tmp("view-empty");
    std::fs::create_dir_all(&empty).unwrap();
    let o = sylva(&["view", empty.to_str().unwrap()]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("no scene.json") && err.trim_end().lines().count() == 1, "{err}");
    assert!(!empty.join("view.html").exists());
    let mut bad = scene.clone();
    bad["measured"] = serde_json::json!("AAAA");
    std::fs::write(empty.join("scene.json"), bad.to_string()).unwrap();
    let o = sylva(&["view", empty.to_str().unwrap()]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("scene.json: `measured`: 3 values for 21600 cuboids"), "{err}");
    assert!(!empty.join("view.html").exists());

    browser_checks(&dir.join("view.html"));
    let _ = std::fs::remove_dir_all(&dir);
    let _ = std::fs::remove_dir_all(&empty);
}

#[test]
fn eval_record_writes_a_scene_per_recorded_episode() {
    let dir = tmp("view-eval");
    let d = dir.to_str().unwrap();
    ok(sylva(&[
        "eval",
        "--task",
        "quality-2d",
        "--seeds",
        "101,102",
        "--policies",
        "closest-frontier,random",
        "--max-steps",
        "30",
        "--record",
        "1",
        "--out",
        d,
    ]));
    let mut names: Vec<String> = std::fs::read_dir(dir.join("record"))
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.ends_with(".scene.json"))
        .collect();
    names.sort();
    assert_eq!(names, ["closest-frontier-101-0.scene.json", "random-101-0.scene.json"]);
    let scene = json(&dir.join("record/random-101-0.scene.json"));
    assert_eq!(scene["dims"], 2);
    assert_eq!(scene["title"], "random   seed 101, episode 0");
    // The episode's figures agree with its row in episodes.csv.
    let csv = std::fs::read_to_string(dir.join("episodes.csv")).unwrap();
    let head: Vec<&str> = csv.lines().next().unwrap().split(',').collect();
    let row: Vec<&str> =
        csv.lines().find(|l| l.starts_with("random,quality-2d,101,0,")).unwrap().split(',').collect();
    let col = |k: &str| row[head.iter().position(|h| *h == k).unwrap()].parse::<f64>().unwrap();
    assert_eq!(scene["facts"]["steps"].as_f64().unwrap(), col("steps"));
    assert!((scene["facts"]["discovered"].as_f64().unwrap() - col("final_discovered")).abs() < 1e-6);
    ok(sylva(&["view", d]));
    let html = std::fs::read_to_string(dir.join("view.html")).unwrap();
    let titles: Vec<String> = page_scenes(&html)
        .as_array()
        .unwrap()
        .iter()
        .map(|s| s["title"].as_str().unwrap().to_string())
        .collect();
    assert_eq!(titles, ["closest-frontier   seed 101, episode 0", "random   seed 101, episode 0"]);
    let _ = std::fs::remove_dir_all(&dir);
}

fn chromium() -> Option<PathBuf> {
    let required = std::env::var("SYLVA_BROWSER_TEST").is_ok_and(|v| v == "1");
    let found = ["/usr/bin/chromium", "/usr/bin/chromium-browser"]
        .into_iter()
        .map(PathBuf::from)
        .find(|p| p.exists());
    if found.is_none() {
        assert!(!required, "SYLVA_BROWSER_TEST=1 but Chromium is not installed (apt-get install chromium)");
        eprintln!("viewer: Chromium not installed, browser checks skipped");
    }
    found
}

/// Chromium on `url`: (the page's DOM after 5 s of virtual time, the console lines).
fn open(browser: &Path, url: &str, extra: &[&str]) -> (String, String) {
    let profile = tmp(&format!("chromium-{}", url.len() + extra.len()));
    let o = Command::new(browser)
        .args([
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--use-angle=swiftshader",
            "--enable-unsafe-swiftshader",
            "--disable-quic",
            "--no-first-run",
            "--disable-background-networking",
            "--disable-component-update",
            "--disable-sync",
            "--window-size=1000,700",
            "--virtual-time-budget=5000",
            "--enable-logging=stderr",
            "--v=0",
        ])
        .arg(format!("--user-data-dir={}", profile.display()))
        .args(extra)
        .arg(url)
        .output()
        .expect("run chromium");
    let _ = std::fs::remove_dir_all(&profile);
    let console = String::from_utf8_lossy(&o.stderr)
        .lines()
        .filter(|l| l.contains(":CONSOLE"))
        // The GL driver's performance notes (reading the frame back for a screenshot).
        .filter(|l| !l.contains("GL Driver Message"))
        .collect::<Vec<_>>()
        .join("\n");
    (String::from_utf8_lossy(&o.stdout).into_owned(), console)
}

fn status(dom: &str) -> String {
    let a = dom.find("data-status=\"").expect("the body's status") + "data-status=\"".len();
    dom[a..a + dom[a..].find('"').unwrap()].to_string()
}

/// A screenshot's pixels that differ from the page background, and its distinct colours.
fn screenshot(browser: &Path, url: &str, png: &Path) -> (f64, usize) {
    let (_, console) = open(browser, url, &[&format!("--screenshot={}", png.display())]);
    assert!(console.is_empty(), "{url}: console: {console}");
    let img = image::open(png).unwrap().to_rgb8();
    let bg = [244u8, 244, 240];
    let drawn = img.pixels().filter(|p| p.0.iter().zip(bg).any(|(&a, b)| a.abs_diff(b) > 8)).count();
    let colours: std::collections::HashSet<[u8; 3]> = img.pixels().map(|p| p.0).collect();
    (drawn as f64 / (img.width() * img.height()) as f64, colours.len())
}

fn browser_checks(page: &Path) {
    let Some(browser) = chromium() else { return };
    let url = format!("file://{}", page.canonicalize().unwrap().display());
    let (dom, console) = open(&browser, &url, &["--dump-dom"]);
    assert_eq!(status(&dom), "ready", "{console}");
    assert!(console.is_empty(), "console: {console}");
    // The page reports its errors: a bad setting in the address is one.
    let (dom, _) = open(&browser, &format!("{url}#colour=nope"), &["--dump-dom"]);
    let st = status(&dom);
    assert!(st.starts_with("error: ") && st.contains("view setting colour=nope: allowed height"), "{st}");

    let dir = page.parent().unwrap();
    let (with_map, colours) = screenshot(&browser, &format!("{url}#colour=measured"), &dir.join("shot.png"));
    let (without, _) = screenshot(&browser, &format!("{url}#map=0&path=0"), &dir.join("shot-empty.png"));
    // Not blank: the panel, the floor grid, the voxels in many shades; the map and trajectory
    // alone cover a visible share of the picture.
    eprintln!(
        "viewer screenshot: {colours} colours, drawn share {with_map:.3} (map and trajectory hidden: {without:.3})"
    );
    assert!(colours > 200, "{colours} colours");
    assert!(with_map > without + 0.01, "drawn share {with_map:.3} with the map, {without:.3} without");
}
