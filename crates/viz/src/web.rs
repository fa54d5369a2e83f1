//! `--serve-web`: the Rerun web viewer (its page and Wasm, shipped inside rerun's own crates) served over
//! HTTP by flowtwin, opening flowtwin's gRPC stream.
//!
//! Rerun's viewer page opens what its `?url=` names, and nothing without one. So that the plain address
//! (`http://127.0.0.1:9090`) shows the twin, the page is served with one script added at the top of its
//! `<head>`: when the address names no `url`, it sets this server's stream (on the host the page came
//! from) before the viewer reads it. The assets are handed to rerun's HTTP server as a zip archive, the
//! form it takes them in; it reads the archive at start, and the file is removed right after.

use std::io::Write as _;
use std::net::IpAddr;
use std::path::PathBuf;

use re_web_viewer_server::{WebViewerData, WebViewerServer, WebViewerServerPort};

use super::VizError;

/// The web viewer's HTTP server; it stops when this is dropped.
pub(crate) struct WebViewer {
    _server: WebViewerServer,
    /// What to open in a browser.
    pub url: String,
}

/// Serves the web viewer on `bind:port`, opening the gRPC stream at `grpc_port` of the page's host.
pub(crate) fn serve(bind: IpAddr, port: u16, grpc_port: u16) -> Result<WebViewer, VizError> {
    let failed = |reason: String| VizError::Web {
        addr: std::net::SocketAddr::new(bind, port).to_string(),
        reason,
    };
    // The HTTP server binds on its own thread and would only log a failure: check the port first.
    std::net::TcpListener::bind((bind, port)).map_err(|e| failed(e.to_string()))?;
    let data = WebViewerData::load(None).map_err(|e| failed(e.to_string()))?;
    let archive =
        std::env::temp_dir().join(format!("flowtwin-web-{}-{port}.zip", std::process::id()));
    write_archive(&archive, &data, grpc_port).map_err(|e| {
        failed(format!(
            "cannot write the viewer's assets to {}: {e}",
            archive.display()
        ))
    })?;
    let server =
        WebViewerServer::with_archive(&bind.to_string(), WebViewerServerPort(port), Some(&archive));
    std::fs::remove_file(&archive).ok();
    let server = server.map_err(|e| failed(e.to_string()))?;
    let host = match bind {
        a if a.is_unspecified() => "127.0.0.1".to_owned(),
        IpAddr::V6(a) => format!("[{a}]"),
        a => a.to_string(),
    };
    Ok(WebViewer {
        _server: server,
        url: format!("http://{host}:{port}"),
    })
}

/// The script put at the top of the page's `<head>`.
fn default_url_script(grpc_port: u16) -> String {
    format!(
        "<script>(function () {{ var q = new URLSearchParams(location.search); \
         if (!q.has(\"url\")) {{ var h = location.hostname.indexOf(\":\") >= 0 ? \
         \"[\" + location.hostname + \"]\" : location.hostname; \
         q.set(\"url\", \"rerun+http://\" + h + \":{grpc_port}/proxy\"); \
         history.replaceState(null, \"\", \"?\" + q.toString() + location.hash); }} }})();</script>"
    )
}

/// The page with the script added (at the start of `<head>`, or at the start when it has none).
fn patched_index(html: &str, grpc_port: u16) -> String {
    let script = default_url_script(grpc_port);
    match html.find("<head>") {
        Some(i) => {
            let at = i + "<head>".len();
            format!("{}{script}{}", &html[..at], &html[at..])
        }
        None => format!("{script}{html}"),
    }
}

fn write_archive(path: &PathBuf, data: &WebViewerData, grpc_port: u16) -> std::io::Result<()> {
    let file = std::fs::File::create(path)?;
    let mut zip = zip::ZipWriter::new(std::io::BufWriter::new(file));
    let stored =
        zip::write::SimpleFileOptions::default().compression_method(zip::CompressionMethod::Stored);
    let index = patched_index(&String::from_utf8_lossy(data.index_html()), grpc_port);
    for (name, bytes) in [
        ("index.html", index.as_bytes()),
        ("favicon.ico", data.favicon()),
        ("apple-touch-icon.png", data.apple_touch_icon()),
        ("sw.js", data.sw_js()),
        ("re_viewer.js", data.viewer_js()),
        ("re_viewer_bg.wasm", data.viewer_wasm()),
        ("signed-in.html", data.signed_in_html()),
        ("signed-out.html", data.signed_out_html()),
    ] {
        zip.start_file(name, stored)
            .map_err(std::io::Error::other)?;
        zip.write_all(bytes)?;
    }
    zip.finish().map_err(std::io::Error::other)?.flush()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_page_opens_this_servers_stream_unless_told_otherwise() {
        let page = patched_index("<html><head><title>x</title></head></html>", 9877);
        let script_at = page.find("<script>").expect("script");
        assert!(script_at > page.find("<head>").expect("head"));
        assert!(script_at < page.find("<title>").expect("title"));
        assert!(page.contains(":9877/proxy"));
        assert!(page.contains("if (!q.has(\"url\"))"));
        assert!(patched_index("<p>", 1).starts_with("<script>"));
    }
}
