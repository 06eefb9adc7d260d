//! `sylva view DIR`: the scenes of a `simulate` folder (`scene.json`) or of an `eval --record`
//! folder (`record/*.scene.json`) in one self-contained page, `DIR/view.html`: three.js and the
//! viewer (viewer/, bundled into viewer/dist/viewer.js by viewer/build.sh) are inlined, so the
//! page opens offline in any browser.

use std::io::Write;
use std::path::{Path, PathBuf};
use sylva_env::error::{Error, Result};
use sylva_env::io::write_atomic;
use sylva_eval::scene::Scene;

const PAGE: &str = include_str!("../../viewer/src/page.html");
const BUNDLE: &str = include_str!("../../viewer/dist/viewer.js");
const THREE_LICENSE: &str = include_str!("../../viewer/dist/LICENSE-three.txt");
const THREE_VERSION: &str = "r187";

/// The scene files of `dir`: its `scene.json`, then `record/*.scene.json` and `*.scene.json` by name.
pub(crate) fn scene_files(dir: &Path) -> Result<Vec<PathBuf>> {
    if !dir.is_dir() {
        return Err(Error::input(format!(
            "{}: not a folder (expected a `sylva simulate` or `sylva eval --record` output folder)",
            dir.display()
        )));
    }
    let mut files = vec![];
    if dir.join("scene.json").is_file() {
        files.push(dir.join("scene.json"));
    }
    for sub in [dir.join("record"), dir.to_path_buf()] {
        let Ok(rd) = std::fs::read_dir(&sub) else { continue };
        let mut found: Vec<PathBuf> = rd
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.is_file() && p.to_string_lossy().ends_with(".scene.json"))
            .collect();
        found.sort();
        files.extend(found);
    }
    if files.is_empty() {
        return Err(Error::input(format!(
            "{}: no scene.json and no record/*.scene.json (write them with `sylva simulate --out DIR` \
             or `sylva eval --task … --record N --out DIR`)",
            dir.display()
        )));
    }
    Ok(files)
}

fn escape_html(s: &str) -> String {
    s.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;").replace('"', "&quot;")
}

/// The page of `scenes`: the template's `{{NAME}}` fields filled in one pass (so that nothing
/// inserted is read as a field).
pub(crate) fn page(title: &str, scenes: &[Scene]) -> String {
    // `</` cannot appear inside a script element; `<\/` is the same JSON string.
    let json = serde_json::to_string(scenes).expect("scenes serialize").replace("</", "<\\/");
    let title = escape_html(title);
    let mut out = String::with_capacity(PAGE.len() + BUNDLE.len() + json.len());
    let mut rest = PAGE;
    while let Some(a) = rest.find("{{") {
        let b = a + rest[a..].find("}}").expect("template fields are closed");
        out.push_str(&rest[..a]);
        out.push_str(match &rest[a + 2..b] {
            "TITLE" => &title,
            "THREE_VERSION" => THREE_VERSION,
            "THREE_LICENSE" => THREE_LICENSE,
            "SCENES" => &json,
            "BUNDLE" => BUNDLE,
            f => panic!("unknown template field {f}"),
        });
        rest = &rest[b + 2..];
    }
    out.push_str(rest);
    out
}

/// Write `out` (default `DIR/view.html`) from the scenes of `dir`; returns its path.
pub(crate) fn view(dir: &Path, out: Option<&Path>) -> Result<PathBuf> {
    let scenes = scene_files(dir)?.iter().map(|f| Scene::load(f)).collect::<Result<Vec<_>>>()?;
    let out = out.map_or_else(|| dir.join("view.html"), Path::to_path_buf);
    let name = dir.canonicalize().ok().and_then(|d| d.file_name().map(|n| n.to_string_lossy().into_owned()));
    let title = format!("sylva view: {}", name.unwrap_or_else(|| dir.display().to_string()));
    let html = page(&title, &scenes);
    write_atomic(&out, |w| w.write_all(html.as_bytes()))?;
    Ok(out)
}
