//! `report.html` opened in headless Chromium (Debian's `chromium` package): the console's
//! messages (errors in the page: a malformed SVG attribute, a script error) and the DOM it
//! built.
//!
//! Where no `chromium` is installed the check is skipped with a message, unless
//! `EFTB_REQUIRE_BROWSER=1` (set by `.ci/run`, which installs it), where its absence fails.

use std::path::Path;
use std::process::Command;

/// The console messages Chromium logged while loading `page`, and its DOM after load; `None`
/// when Chromium is not installed and not required.
pub fn open(page: &Path) -> Option<(Vec<String>, String)> {
    let bin = ["chromium", "chromium-browser", "google-chrome"]
        .into_iter()
        .find(|b| {
            Command::new(b)
                .arg("--version")
                .output()
                .is_ok_and(|o| o.status.success())
        });
    let Some(bin) = bin else {
        assert!(
            std::env::var("EFTB_REQUIRE_BROWSER").as_deref() != Ok("1"),
            "EFTB_REQUIRE_BROWSER=1 but no chromium is installed (apt-get install chromium)"
        );
        eprintln!(
            "no chromium here: the browser check of {} is skipped",
            page.display()
        );
        return None;
    };
    let profile = page.with_file_name(".chromium-profile");
    let out = Command::new(bin)
        .args([
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--enable-logging=stderr",
            "--v=0",
            &format!("--user-data-dir={}", profile.display()),
            "--virtual-time-budget=2000",
            "--dump-dom",
        ])
        .arg(format!("file://{}", page.canonicalize().unwrap().display()))
        .output()
        .expect("chromium runs");
    let _ = std::fs::remove_dir_all(&profile);
    assert!(
        out.status.success(),
        "chromium failed on {}",
        page.display()
    );
    let console = String::from_utf8_lossy(&out.stderr)
        .lines()
        .filter(|l| l.contains(":CONSOLE"))
        .map(String::from)
        .collect();
    Some((console, String::from_utf8_lossy(&out.stdout).into_owned()))
}
