//! Whether a site fits the machine, judged before anything starts. Each conveyor costs a share of a
//! core for every frame it measures and memory for its pipeline plus its MQTT queue (which fills
//! while the broker is away): a site that cannot run here is refused with what it needs and what
//! the machine has, instead of falling behind or growing until the kernel kills it.
//!
//! The costs per conveyor are measured (docs/deploy.md, "How many conveyors"), with a margin.

use crate::config::{SiteConfig, SourceSpec};

/// The most conveyors one service runs, whatever the machine.
pub const MAX_CONVEYORS: usize = 64;
/// A core's share per frame per second (the image stage, the geometry and the twin's reduction;
/// a simulated source's rendering too).
pub const CORE_PER_FPS: f64 = 0.14 / 60.0;
/// Memory of one conveyor's pipeline, frames in flight and twin (MB).
pub const PIPELINE_MB: f64 = 60.0;
/// Memory of the service itself (MB).
pub const BASE_MB: f64 = 30.0;
/// One queued MQTT message (a measurement's JSON and its bookkeeping, bytes).
pub const MESSAGE_BYTES: f64 = 600.0;
/// The frame rate assumed for a source that does not say (a camera, a stream).
pub const ASSUMED_FPS: f64 = 60.0;

/// What a site needs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Footprint {
    pub conveyors: usize,
    pub cores: f64,
    pub memory_mb: f64,
}

/// What the machine offers.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Machine {
    pub cores: usize,
    /// Memory available now (`MemAvailable`), MB; `None` where it cannot be read.
    pub memory_mb: Option<f64>,
}

impl Machine {
    pub fn this() -> Machine {
        Machine {
            cores: std::thread::available_parallelism().map_or(1, |n| n.get()),
            memory_mb: mem_available_mb(),
        }
    }
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CapacityError {
    #[error(
        "{file}: {n} conveyors: one service runs at most {MAX_CONVEYORS}; split the site over several services (each its own state_dir)"
    )]
    TooMany { file: String, n: usize },
    #[error(
        "{file}: the site does not fit this machine: its {} conveyors need about {:.1} cores and {:.0} MB \
         (each {:.2} core per 60 fps and {:.0} MB with its MQTT queue of {} messages); this machine has {} cores \
         and {} available: it runs about {} of them",
        need.conveyors, need.cores, need.memory_mb, CORE_PER_FPS * 60.0,
        PIPELINE_MB + *queue as f64 * MESSAGE_BYTES / 1e6, queue,
        machine.cores,
        machine.memory_mb.map_or("an unknown memory".into(), |m| format!("{m:.0} MB")),
        fits
    )]
    TooBig {
        file: String,
        need: Footprint,
        machine: Machine,
        queue: usize,
        fits: usize,
    },
}

/// A conveyor's frames per second: the simulator's preset, the `fps` key, or [`ASSUMED_FPS`].
fn fps_of(source: &str, fps: Option<f64>) -> f64 {
    if let Some(f) = fps {
        return f;
    }
    match SourceSpec::parse(source) {
        Ok(SourceSpec::Sim { preset, .. }) => {
            flowtwin_sim::SceneConfig::preset(&preset).map_or(ASSUMED_FPS, |c| c.motion.fps)
        }
        _ => ASSUMED_FPS,
    }
}

/// What `config`'s conveyors need.
pub fn footprint(config: &SiteConfig) -> Footprint {
    let queue_mb = if config.mqtt.enabled {
        config.mqtt.queue_messages as f64 * MESSAGE_BYTES / 1e6
    } else {
        0.0
    };
    let mut f = Footprint {
        conveyors: config.conveyor.len(),
        cores: 0.0,
        memory_mb: BASE_MB,
    };
    for c in &config.conveyor {
        f.cores += fps_of(c.source.get_ref(), c.fps) * CORE_PER_FPS;
        f.memory_mb += PIPELINE_MB + queue_mb;
    }
    f
}

/// Refuses a site that cannot run on `machine` (`file` names it).
pub fn check(
    config: &SiteConfig,
    machine: Machine,
    file: &str,
) -> Result<Footprint, CapacityError> {
    let need = footprint(config);
    if need.conveyors > MAX_CONVEYORS {
        return Err(CapacityError::TooMany {
            file: file.to_owned(),
            n: need.conveyors,
        });
    }
    let cores_ok = need.cores <= machine.cores as f64;
    let memory_ok = machine.memory_mb.is_none_or(|m| need.memory_mb <= m);
    if cores_ok && memory_ok {
        return Ok(need);
    }
    let per_cores = need.cores / need.conveyors.max(1) as f64;
    let per_mb = (need.memory_mb - BASE_MB) / need.conveyors.max(1) as f64;
    let by_cores = (machine.cores as f64 / per_cores.max(1e-9)).floor() as usize;
    let by_memory = machine.memory_mb.map_or(usize::MAX, |m| {
        ((m - BASE_MB).max(0.0) / per_mb.max(1e-9)).floor() as usize
    });
    Err(CapacityError::TooBig {
        file: file.to_owned(),
        need,
        machine,
        queue: config.mqtt.queue_messages,
        fits: by_cores.min(by_memory),
    })
}

/// `MemAvailable` of /proc/meminfo (MB).
fn mem_available_mb() -> Option<f64> {
    let text = std::fs::read_to_string("/proc/meminfo").ok()?;
    let line = text.lines().find(|l| l.starts_with("MemAvailable:"))?;
    let kb: f64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb / 1024.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn site(n: usize, extra: &str) -> SiteConfig {
        let mut text = format!("[site]\nname = \"s\"\n[mqtt]\n{extra}\n");
        for i in 0..n {
            text += &format!("[[conveyor]]\nname = \"c{i}\"\nsource = \"sim:high-speed@{i}\"\n");
        }
        toml::from_str(&text).expect("site")
    }

    #[test]
    fn a_site_is_refused_by_what_it_needs_against_what_the_machine_has() {
        let two = Machine {
            cores: 2,
            memory_mb: Some(20_000.0),
        };
        // 8 conveyors at 60 fps: 1.12 cores, 8 × (60 + 100 000 × 600 B) + 30 MB.
        let need = check(&site(8, ""), two, "site.toml").expect("fits");
        assert!((need.cores - 1.12).abs() < 1e-9, "{need:?}");
        assert!(
            (need.memory_mb - (30.0 + 8.0 * 120.0)).abs() < 1e-6,
            "{need:?}"
        );
        // 1000 conveyors: over the hard maximum.
        assert_eq!(
            check(&site(1000, ""), two, "site.toml"),
            Err(CapacityError::TooMany {
                file: "site.toml".into(),
                n: 1000
            })
        );
        // 20 conveyors need 2.8 cores: refused, naming both sides; 14 fit the cores.
        let err = check(&site(20, ""), two, "site.toml").expect_err("too big");
        let CapacityError::TooBig { fits, .. } = &err else {
            panic!("{err}");
        };
        assert_eq!(*fits, 14);
        let said = err.to_string();
        assert!(
            said.contains("20 conveyors need about 2.8 cores")
                && said.contains("this machine has 2 cores"),
            "{said}"
        );
        // Memory: 8 conveyors whose queues hold a million messages each (600 MB) on 4 GB.
        let small = Machine {
            cores: 16,
            memory_mb: Some(4_000.0),
        };
        let err =
            check(&site(8, "queue_messages = 1000000"), small, "site.toml").expect_err("memory");
        let CapacityError::TooBig { fits, need, .. } = &err else {
            panic!("{err}");
        };
        assert_eq!(*fits, 6, "{err}");
        assert!(need.memory_mb > 4_000.0);
        // Without MQTT there is no queue.
        assert!(
            check(
                &site(8, "enabled = false\nqueue_messages = 1000000"),
                small,
                "s"
            )
            .is_ok()
        );
    }
}
