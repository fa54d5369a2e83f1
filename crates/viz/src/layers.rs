//! The recording's layers and the `--layers` list that chooses them.

use std::fmt;
use std::str::FromStr;

/// One group of entities the recorder can log.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Layer {
    /// `camera/roi`: the grayscale ROI (every `--image-every` frames).
    Roi,
    /// `camera/binary`: the binarised ROI (every `--image-every` frames).
    Binary,
    /// `camera/skeleton`: skeleton pixels after thinning and pruning.
    Skeleton,
    /// `camera/features`: the detected feature points.
    Features,
    /// `camera/polyline`: the line through the feature points.
    Polyline,
    /// `world/belt/profiles`: each frame's feature points in 3-D.
    Profiles,
    /// `world/belt/interpolated`: each frame's interpolated rows.
    Interpolated,
    /// `world/belt/mesh/<chunk>`: the height-coloured surface.
    Mesh,
    /// `metrics/...`: counts, stage timings, cross-section, flow.
    Metrics,
    /// `log`: warnings as a text log.
    Log,
}

impl Layer {
    /// Every layer, in the order of the pipeline.
    pub const ALL: [Layer; 10] = [
        Layer::Roi,
        Layer::Binary,
        Layer::Skeleton,
        Layer::Features,
        Layer::Polyline,
        Layer::Profiles,
        Layer::Interpolated,
        Layer::Mesh,
        Layer::Metrics,
        Layer::Log,
    ];

    /// The name used by `--layers`.
    pub fn name(self) -> &'static str {
        match self {
            Layer::Roi => "roi",
            Layer::Binary => "binary",
            Layer::Skeleton => "skeleton",
            Layer::Features => "features",
            Layer::Polyline => "polyline",
            Layer::Profiles => "profiles",
            Layer::Interpolated => "interpolated",
            Layer::Mesh => "mesh",
            Layer::Metrics => "metrics",
            Layer::Log => "log",
        }
    }

    /// Debug layers are the ones a live viewer that cannot keep up loses first (never the saved file).
    pub fn is_debug(self) -> bool {
        !matches!(self, Layer::Mesh | Layer::Metrics | Layer::Log)
    }

    fn bit(self) -> u16 {
        1 << (self as u16)
    }
}

impl fmt::Display for Layer {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// A set of layers.
#[derive(Clone, Copy, PartialEq, Eq, Hash)]
pub struct Layers(u16);

impl Layers {
    /// No layer at all.
    pub const NONE: Layers = Layers(0);

    /// Every layer.
    pub fn all() -> Layers {
        Layer::ALL.into_iter().collect()
    }

    /// Everything but the binary image (a full-size image per logged frame that the ROI image and the
    /// skeleton already show).
    pub fn default_set() -> Layers {
        let mut l = Layers::all();
        l.remove(Layer::Binary);
        l
    }

    pub fn contains(self, layer: Layer) -> bool {
        self.0 & layer.bit() != 0
    }

    pub fn insert(&mut self, layer: Layer) {
        self.0 |= layer.bit();
    }

    pub fn remove(&mut self, layer: Layer) {
        self.0 &= !layer.bit();
    }

    pub fn with(mut self, layer: Layer) -> Layers {
        self.insert(layer);
        self
    }

    pub fn without(mut self, layer: Layer) -> Layers {
        self.remove(layer);
        self
    }

    pub fn is_empty(self) -> bool {
        self.0 == 0
    }

    pub fn iter(self) -> impl Iterator<Item = Layer> {
        Layer::ALL.into_iter().filter(move |l| self.contains(*l))
    }

    /// The names `--layers` accepts, comma-separated (for help texts and error messages).
    pub fn known_names() -> String {
        let mut names: Vec<&str> = Layer::ALL.iter().map(|l| l.name()).collect();
        names.extend(["all", "default", "none"]);
        names.join(", ")
    }
}

impl Default for Layers {
    fn default() -> Self {
        Layers::default_set()
    }
}

impl FromIterator<Layer> for Layers {
    fn from_iter<I: IntoIterator<Item = Layer>>(iter: I) -> Self {
        let mut l = Layers::NONE;
        for layer in iter {
            l.insert(layer);
        }
        l
    }
}

impl fmt::Debug for Layers {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_set().entries(self.iter()).finish()
    }
}

impl fmt::Display for Layers {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.is_empty() {
            return f.write_str("none");
        }
        let names: Vec<&str> = self.iter().map(|l| l.name()).collect();
        f.write_str(&names.join(","))
    }
}

/// A `--layers` list that names something unknown.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("unknown layer {name:?} in --layers; known: {known}", known = Layers::known_names())]
pub struct UnknownLayer {
    pub name: String,
}

impl FromStr for Layer {
    type Err = UnknownLayer;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let key = s.trim().to_ascii_lowercase();
        Layer::ALL
            .into_iter()
            .find(|l| l.name() == key)
            .ok_or_else(|| UnknownLayer {
                name: s.trim().to_owned(),
            })
    }
}

impl FromStr for Layers {
    type Err = UnknownLayer;

    /// A comma-separated list of layer names, `all`, `default` and `none`; a name prefixed with `-`
    /// removes that layer (`default,binary`, `all,-roi`). Empty items are ignored.
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let mut set = Layers::NONE;
        for item in s.split(',').map(str::trim).filter(|i| !i.is_empty()) {
            let (remove, name) = match item.strip_prefix('-') {
                Some(rest) => (true, rest.trim()),
                None => (false, item),
            };
            let group = match name.to_ascii_lowercase().as_str() {
                "all" => Layers::all(),
                "default" => Layers::default_set(),
                "none" => Layers::NONE,
                _ => Layers::NONE.with(name.parse::<Layer>()?),
            };
            if remove {
                set.0 &= !group.0;
            } else {
                set.0 |= group.0;
            }
        }
        Ok(set)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_names_groups_and_removals() {
        assert_eq!("all".parse::<Layers>().unwrap(), Layers::all());
        assert_eq!("default".parse::<Layers>().unwrap(), Layers::default());
        assert!(!Layers::default().contains(Layer::Binary));
        let l: Layers = " mesh , Metrics ".parse().unwrap();
        assert_eq!(l, Layers::NONE.with(Layer::Mesh).with(Layer::Metrics));
        let l: Layers = "all,-roi,-binary".parse().unwrap();
        assert!(!l.contains(Layer::Roi) && l.contains(Layer::Mesh));
        assert_eq!("none".parse::<Layers>().unwrap(), Layers::NONE);
        assert_eq!(l.to_string().parse::<Layers>().unwrap(), l);
    }

    #[test]
    fn unknown_names_list_the_known_ones() {
        let err = "mesh,bogus".parse::<Layers>().unwrap_err();
        let msg = err.to_string();
        assert!(msg.contains("\"bogus\""), "{msg}");
        for l in Layer::ALL {
            assert!(msg.contains(l.name()), "{msg}");
        }
        assert!(msg.contains("all") && msg.contains("default"), "{msg}");
    }
}
