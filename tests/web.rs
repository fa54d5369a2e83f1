//! The web viewer in a real browser: `flowtwin run --serve-web` serves the Rerun web viewer, and Debian's
//! chromium (headless, driven by Playwright from PyPI; `.ci/run` installs both) opens the plain address
//! and must show the live twin. `tests/browser/view_twin.py` takes the screenshot and checks it; with
//! `FLOWTWIN_README_SCREENSHOT=1` the screenshot also replaces `assets/readme/web_viewer.png` (the README's).

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};

use child::{Guarded, SpawnGuarded};
use std::time::{Duration, Instant};

#[path = "support/child.rs"]
mod child;
#[path = "support/net.rs"]
mod net;
use net::free_port;

fn wait_for_port(port: u16, child: &mut Child, timeout: Duration) {
    let until = Instant::now() + timeout;
    while Instant::now() < until {
        if std::net::TcpStream::connect(("127.0.0.1", port)).is_ok() {
            return;
        }
        assert!(
            child.try_wait().expect("the child's state").is_none(),
            "flowtwin ended before listening on {port}"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
    panic!("nothing listens on {port}");
}

fn interrupt_and_wait(mut child: Guarded) -> String {
    let _ = Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status();
    let until = Instant::now() + Duration::from_secs(20);
    while child.try_wait().expect("the child's state").is_none() {
        assert!(Instant::now() < until, "flowtwin did not stop on SIGINT");
        std::thread::sleep(Duration::from_millis(50));
    }
    let mut err = String::new();
    if let Some(mut e) = child.stderr.take() {
        use std::io::Read;
        e.read_to_string(&mut err).ok();
    }
    err
}

/// One browser at a time: a software-rendered viewer takes a core, and two at once on 2 cores miss
/// their screenshots' deadline.
static BROWSER: std::sync::Mutex<()> = std::sync::Mutex::new(());

/// Runs the browser check on `url` in a page of `viewport` (`WxH`); returns what it saw (its JSON
/// line) and the screenshot's path.
fn view(url: &str, name: &str, seconds: u32, viewport: &str) -> (serde_json::Value, PathBuf) {
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/browser/view_twin.py");
    let shot = Path::new(env!("CARGO_TARGET_TMPDIR")).join(name);
    let out = Command::new("python3")
        .arg(&script)
        .args([url, shot.to_str().expect("a UTF-8 path")])
        .args(["--seconds", &seconds.to_string()])
        .args(["--viewport", viewport])
        .output()
        .expect("python3 runs (Playwright from PyPI, chromium from Debian: .ci/run installs them)");
    let stdout = String::from_utf8_lossy(&out.stdout);
    let line = stdout.lines().last().unwrap_or("");
    let seen: serde_json::Value = serde_json::from_str(line).unwrap_or_else(|e| {
        panic!(
            "the browser check printed no JSON ({e}): {stdout}\n{}",
            String::from_utf8_lossy(&out.stderr)
        )
    });
    (seen, shot)
}

#[test]
fn a_browser_at_the_plain_address_shows_the_live_twin() {
    let _one = BROWSER.lock().unwrap_or_else(|p| p.into_inner());
    let (web, grpc) = (free_port(), free_port());
    let mut child = Command::new(env!("CARGO_BIN_EXE_flowtwin"))
        .args(["run", "--preset", "low-speed", "--frames", "100000"])
        .args(["--realtime", "--no-save", "-q", "--serve-web"])
        .args(["--web-port", &web.to_string()])
        .args(["--grpc-port", &grpc.to_string()])
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn_guarded()
        .expect("flowtwin starts");
    wait_for_port(web, &mut child, Duration::from_secs(60));
    let (seen, shot) = view(
        &format!("http://127.0.0.1:{web}"),
        "web-viewer.png",
        20,
        "1600x900",
    );
    let err = interrupt_and_wait(child);
    assert_eq!(seen["crashed"], false, "{seen}");
    // The page opened this run's stream by itself: the script set it into the address.
    let final_url = seen["final_url"].as_str().unwrap_or("");
    assert!(
        final_url.contains(&format!("127.0.0.1%3A{grpc}%2Fproxy")),
        "{final_url}"
    );
    let share = seen["mesh_share"].as_f64().unwrap_or(0.0);
    assert!(
        share >= 0.02,
        "the twin's mesh covers {share} of the page: {seen}"
    );
    assert!(
        err.contains(&format!("live at http://127.0.0.1:{web}")),
        "the address is printed: {err}"
    );
    if std::env::var_os("FLOWTWIN_README_SCREENSHOT").is_some() {
        let readme = Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/readme/web_viewer.png");
        std::fs::copy(&shot, &readme).expect("the README's screenshot is written");
    }
}

#[test]
fn a_busy_web_port_is_one_clear_error_before_any_frame() {
    let taken = std::net::TcpListener::bind("127.0.0.1:0").expect("a port");
    let port = taken.local_addr().expect("its address").port();
    let out = Command::new(env!("CARGO_BIN_EXE_flowtwin"))
        .args([
            "run",
            "--preset",
            "high-speed",
            "--frames",
            "30",
            "--no-save",
        ])
        .args(["--serve-web", "--web-port", &port.to_string()])
        .args(["--grpc-port", &free_port().to_string()])
        .output()
        .expect("flowtwin runs");
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains(&format!("cannot serve the web viewer on 127.0.0.1:{port}")),
        "{err}"
    );
    assert!(!err.contains("frame 1/"), "{err}");
}

#[test]
fn the_plant_services_conveyors_are_side_by_side_in_one_browser() {
    let dir = tempfile::tempdir().expect("a temporary directory");
    let site = dir.path().join("site.toml");
    std::fs::write(
        &site,
        format!(
            "[site]\nname = \"quarry-a\"\nstate_dir = \"{}\"\n\n[mqtt]\nenabled = false\n\n\
             [[conveyor]]\nname = \"c1\"\nsource = \"sim:high-speed@3\"\n\n\
             [[conveyor]]\nname = \"c2\"\nsource = \"sim:low-speed@4\"\n",
            dir.path().join("state").display()
        ),
    )
    .expect("the site file is written");
    let _one = BROWSER.lock().unwrap_or_else(|p| p.into_inner());
    let (web, grpc) = (free_port(), free_port());
    let mut child = Command::new(env!("CARGO_BIN_EXE_flowtwin"))
        .args(["serve", "--config", site.to_str().expect("a UTF-8 path")])
        .args(["--serve-web", "--web-port", &web.to_string()])
        .args(["--grpc-port", &grpc.to_string()])
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn_guarded()
        .expect("flowtwin serve starts");
    wait_for_port(web, &mut child, Duration::from_secs(60));
    // Two conveyors' streams: at 1600x900 SwiftShader's frames leave the viewer too little time to
    // ingest them on two cores (it showed the static belt only, 40 s behind, one run in two); a
    // control-room tile's size keeps it showing the twins.
    let (seen, _) = view(
        &format!("http://127.0.0.1:{web}"),
        "plant.png",
        20,
        "1024x576",
    );
    let err = interrupt_and_wait(child);
    assert_eq!(seen["crashed"], false, "{seen}");
    let share = seen["mesh_share"].as_f64().unwrap_or(0.0);
    assert!(
        share >= 0.02,
        "the twins' meshes cover {share} of the page: {seen}"
    );
    for c in ["c1", "c2"] {
        assert!(
            err.contains(&format!(
                "{c}: twin live at rerun+http://127.0.0.1:{grpc}/proxy"
            )),
            "{c} streams into the service's gRPC server: {err}"
        );
    }
    assert!(
        err.contains(&format!("web viewer at http://127.0.0.1:{web}")),
        "{err}"
    );
}
