//! Reads back a saved `.rrd` with rerun's own decoder: the frames on the `frame` timeline, the texts
//! of the `log` entity, the mesh triangles, and whether the file was finalised.

#![allow(dead_code)]

use std::collections::BTreeSet;
use std::io::BufReader;
use std::path::Path;

use rerun::StoreKind;
use rerun::archetypes::{Mesh3D, TextLog};
use rerun::external::arrow::array::{Array, AsArray};
use rerun::external::re_log_encoding::DecoderApp;
use rerun::log::{Chunk, LogMsg};

#[derive(Debug, Default)]
pub struct Rrd {
    /// Values of the `frame` timeline over all recording chunks.
    pub frames: BTreeSet<i64>,
    /// Every text logged on `log`.
    pub log: Vec<String>,
    pub entities: BTreeSet<String>,
    pub mesh_triangles: u64,
}

impl Rrd {
    pub fn log_contains(&self, needle: &str) -> bool {
        self.log.iter().any(|l| l.contains(needle))
    }
}

/// Decodes every message of the file; panics (fails the test) on any undecodable message.
pub fn read(path: &Path) -> Rrd {
    let file = std::fs::File::open(path).expect("open rrd");
    let decoder = DecoderApp::decode_eager(BufReader::new(file)).expect("an rrd");
    let tri = Mesh3D::descriptor_triangle_indices().component;
    let text = TextLog::descriptor_text().component;
    let mut d = Rrd::default();
    for msg in decoder {
        let msg = msg.expect("decodable message");
        let LogMsg::ArrowMsg(store, arrow) = &msg else {
            continue;
        };
        if store.kind() != StoreKind::Recording {
            continue;
        }
        let chunk = Chunk::from_arrow_msg(arrow).expect("a chunk");
        let entity = chunk.entity_path().to_string();
        let entity = entity.trim_start_matches('/').to_owned();
        if entity.starts_with("__") {
            continue;
        }
        for (name, col) in chunk.timelines() {
            if name.as_str() == "frame" {
                d.frames.extend(col.times_raw().iter().copied());
            }
        }
        if entity.starts_with("world/belt/mesh/")
            && let Some(list) = chunk.components().get_array(tri)
        {
            let o = list.value_offsets();
            d.mesh_triangles += (o[o.len() - 1] - o[0]) as u64;
        }
        if entity == "log"
            && let Some(list) = chunk.components().get_array(text)
        {
            let values = list.values();
            if let Some(s) = values.as_string_opt::<i32>() {
                d.log.extend((0..s.len()).map(|i| s.value(i).to_owned()));
            }
        }
        d.entities.insert(entity);
    }
    d
}

/// The file ends with the stream footer (`FOOT`): it was finalised.
pub fn has_footer(path: &Path) -> bool {
    let bytes = std::fs::read(path).expect("read rrd");
    let tail = &bytes[bytes.len().saturating_sub(64)..];
    tail.windows(4).any(|w| w == b"FOOT")
}
