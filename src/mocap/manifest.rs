//! The manifest: a TOML file that labels clips and says how to load them.
//!
//! One format for every producer and consumer: `recoil simulate-pushes` writes one for the
//! clips it makes, `recoil ingest --manifest` reads it, and `config/mocap-sample.toml` describes
//! the shared captures (their frame-rate and T-pose traps, their motion types).
//!
//! ```toml
//! [defaults]            # optional; applies to every clip that does not say otherwise
//! subject_mass = 70.0   # kg
//! subject_height = 1.78 # m
//! pushes = "none"       # detect | none: look for pushes in clips that label none (detect)
//! min_push_score = 8.0  # least detector confidence of a push kept (absent: every detection)
//!
//! [[clip]]
//! path = "cmu/jump/16_01.bvh"  # relative to the manifest's folder (or `root`)
//! motion = "jump"              # walk | run | jump
//! fps = 120.0                  # overrides the file's Frame Time
//! skip_frames = 0              # leading frames to drop (1 for an added T-pose)
//! scale = 0.05644              # metres per file unit; absent = estimated
//! up = "z"                     # the file's up axis (y, z, x, neg_y, ...); absent = detected
//! held_out = true              # not ingested by `db build-sample` (evaluation input)
//! pushes = "detect"            # overrides the default (a take recorded with pushes)
//! source = "cmu/jump/13_11.bvh" # the base capture this clip was made from (simulated clips)
//! outcome = "step"             # what its push did: sway | step | stumble | fall (simulated)
//!
//! [[clip.perturbation]]
//! frame = 120                  # frame of the clip (after skip_frames) where the push lands
//! exertion = "back"            # back | waist | left_shoulder | right_shoulder
//! strength = "b"               # a | b | c
//! direction = "front"          # front | back | left | right (where the force comes from)
//! force = [0.0, 0.0, -200.0]   # N, heading frame (+Z forward, +X left, Y up)
//! duration = 0.1               # s
//! impulse = 20.0               # N·s (|force| × duration)
//! seed = 7                     # the simulation seed, when simulated
//! ```

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::clip::{LoadOptions, Scale};
use super::up::UpAxis;
use crate::labels::{Direction, Exertion, MotionType, Outcome, Strength};

/// Defaults shared by every clip of a manifest.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Defaults {
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub subject_mass: Option<f32>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub subject_height: Option<f32>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fps: Option<f32>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub skip_frames: Option<usize>,
    /// Whether ingest looks for pushes in clips that label none; absent = it does.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pushes: Option<PushSearch>,
    /// Least robust z-score (the detector's confidence) of a detected push that is stored;
    /// absent = every detection the detector reports.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub min_push_score: Option<f32>,
}

/// Whether ingest runs the perturbation detector on a clip whose entry labels no push.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PushSearch {
    /// Its pushes are detected and stored as detected events with their confidence.
    Detect,
    /// A capture known to hold none: whatever the detector found there would be the motion's
    /// own accelerations (a landing, a cut), not a push.
    None,
}

/// A labelled push in a clip.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PerturbationLabel {
    pub frame: usize,
    pub exertion: Exertion,
    pub strength: Strength,
    pub direction: Direction,
    /// Force in newtons, heading frame.
    pub force: [f32; 3],
    /// Seconds the force lasts.
    pub duration: f32,
    /// N·s.
    pub impulse: f32,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub seed: Option<u64>,
}

/// One clip of a manifest.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ClipEntry {
    pub path: PathBuf,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub motion: Option<MotionType>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fps: Option<f32>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub skip_frames: Option<usize>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub scale: Option<f32>,
    /// Kept out of databases built from this manifest as a whole (`recoil db build-sample`):
    /// evaluation input, not retrieval data.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub held_out: bool,
    /// The file's up axis (`y`, `z`, ...); absent = detected at load.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub up: Option<UpAxis>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub subject_mass: Option<f32>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub subject_height: Option<f32>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub source: Option<PathBuf>,
    /// Overrides [`Defaults::pushes`] for this clip.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pushes: Option<PushSearch>,
    /// What the clip's push did to the body (a simulated window holds one push); absent in
    /// manifests written before outcomes were labelled, and for captures.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub outcome: Option<Outcome>,
    #[serde(
        default,
        rename = "perturbation",
        skip_serializing_if = "Vec::is_empty"
    )]
    pub perturbations: Vec<PerturbationLabel>,
}

/// A whole manifest.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Manifest {
    /// Folder the clip paths are relative to; absent = the manifest's own folder.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub root: Option<PathBuf>,
    #[serde(default)]
    pub defaults: Defaults,
    #[serde(default, rename = "clip")]
    pub clips: Vec<ClipEntry>,
}

/// A manifest that could not be read.
#[derive(Debug, thiserror::Error)]
pub enum ManifestError {
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{path}: {message}")]
    Parse { path: PathBuf, message: String },
    #[error("{path}: clip {index} ({clip}): {message}")]
    Invalid {
        path: PathBuf,
        index: usize,
        clip: PathBuf,
        message: String,
    },
}

impl Manifest {
    /// Reads and checks a manifest file. Relative clip paths are resolved later with
    /// [`Manifest::resolve`].
    pub fn load(path: &Path) -> Result<Manifest, ManifestError> {
        let text = std::fs::read_to_string(path).map_err(|source| ManifestError::Io {
            path: path.into(),
            source,
        })?;
        let mut m: Manifest = toml::from_str(&text).map_err(|e| ManifestError::Parse {
            path: path.into(),
            message: e.to_string(),
        })?;
        if m.root.is_none() {
            m.root = path.parent().map(Path::to_path_buf);
        } else if let (Some(r), Some(dir)) = (&m.root, path.parent())
            && r.is_relative()
        {
            m.root = Some(dir.join(r));
        }
        m.validate(path)?;
        Ok(m)
    }

    /// Whether ingest looks for pushes in `entry` (when it labels none), and the least
    /// confidence of one it keeps.
    pub fn push_search(&self, entry: Option<&ClipEntry>) -> (PushSearch, Option<f32>) {
        let search = entry
            .and_then(|e| e.pushes)
            .or(self.defaults.pushes)
            .unwrap_or(PushSearch::Detect);
        (search, self.defaults.min_push_score)
    }

    /// Parses manifest text (paths stay as written).
    pub fn from_toml(text: &str) -> Result<Manifest, String> {
        toml::from_str(text).map_err(|e| e.to_string())
    }

    /// Serialises to TOML.
    pub fn to_toml(&self) -> String {
        toml::to_string_pretty(self).expect("manifest serialises")
    }

    fn validate(&self, path: &Path) -> Result<(), ManifestError> {
        if let Some(z) = self.defaults.min_push_score
            && !z.is_finite()
        {
            return Err(ManifestError::Parse {
                path: path.into(),
                message: format!("[defaults] min_push_score {z} must be a finite z-score"),
            });
        }
        for (index, c) in self.clips.iter().enumerate() {
            let bad = |message: String| ManifestError::Invalid {
                path: path.into(),
                index,
                clip: c.path.clone(),
                message,
            };
            if let Some(f) = c.fps.or(self.defaults.fps)
                && !(f.is_finite() && f > 0.0 && f <= 10_000.0)
            {
                return Err(bad(format!("fps {f} is not a usable frame rate")));
            }
            if let Some(s) = c.scale
                && !(s.is_finite() && s > 0.0)
            {
                return Err(bad(format!("scale {s} must be positive")));
            }
            for p in &c.perturbations {
                if !(p.force.iter().all(|v| v.is_finite())
                    && p.duration.is_finite()
                    && p.duration > 0.0
                    && p.impulse.is_finite())
                {
                    return Err(bad(format!(
                        "perturbation at frame {}: force, duration and impulse must be finite, duration > 0",
                        p.frame
                    )));
                }
            }
        }
        Ok(())
    }

    /// The absolute (or root-relative) path of a clip entry.
    pub fn resolve(&self, entry: &ClipEntry) -> PathBuf {
        match &self.root {
            Some(r) if entry.path.is_relative() => r.join(&entry.path),
            _ => entry.path.clone(),
        }
    }

    /// Load options for a clip entry, defaults applied.
    pub fn load_options(&self, entry: &ClipEntry) -> LoadOptions {
        LoadOptions {
            scale: entry.scale.map_or(Scale::Auto, Scale::Fixed),
            fps: entry.fps.or(self.defaults.fps),
            skip_frames: entry.skip_frames.or(self.defaults.skip_frames).unwrap_or(0),
            up: entry.up.unwrap_or_default(),
        }
    }

    /// Subject mass (kg) and height (m) of a clip: its own, the manifest's, else 70 kg / 1.78 m.
    pub fn subject(&self, entry: &ClipEntry) -> (f32, f32) {
        (
            entry
                .subject_mass
                .or(self.defaults.subject_mass)
                .unwrap_or(crate::physics::body::DEFAULT_MASS),
            entry
                .subject_height
                .or(self.defaults.subject_height)
                .unwrap_or(crate::physics::body::DEFAULT_HEIGHT),
        )
    }

    /// The entry for a file, matched by resolved path (or by file name as a fallback).
    pub fn entry_for(&self, file: &Path) -> Option<&ClipEntry> {
        let canon = |p: &Path| std::fs::canonicalize(p).unwrap_or_else(|_| p.to_path_buf());
        let want = canon(file);
        self.clips
            .iter()
            .find(|c| canon(&self.resolve(c)) == want)
            .or_else(|| {
                self.clips
                    .iter()
                    .find(|c| c.path.file_name() == file.file_name())
            })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_the_documented_example() {
        let doc = include_str!("manifest.rs");
        let example: String = doc
            .lines()
            .skip_while(|l| !l.starts_with("//! ```toml"))
            .skip(1)
            .take_while(|l| !l.starts_with("//! ```"))
            .map(|l| l.trim_start_matches("//!").trim_start_matches(' '))
            .collect::<Vec<_>>()
            .join("\n");
        let m = Manifest::from_toml(&example).unwrap();
        assert_eq!(m.clips.len(), 1);
        let p = &m.clips[0].perturbations[0];
        assert_eq!(
            (p.exertion, p.strength, p.direction),
            (Exertion::Back, Strength::B, Direction::Front)
        );
        assert_eq!(m.clips[0].outcome, Some(Outcome::Step));
        // The clip overrides the default push search; the confidence floor is the default's.
        assert_eq!(
            m.push_search(Some(&m.clips[0])),
            (PushSearch::Detect, Some(8.0))
        );
        assert_eq!(m.push_search(None), (PushSearch::None, Some(8.0)));
        assert_eq!(
            Manifest::default().push_search(None),
            (PushSearch::Detect, None)
        );
        let back = Manifest::from_toml(&m.to_toml()).unwrap();
        assert_eq!(back, m);
    }

    #[test]
    fn a_confidence_floor_that_is_no_number_is_rejected() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("m.toml");
        std::fs::write(&path, "[defaults]\nmin_push_score = nan\n").unwrap();
        let e = Manifest::load(&path).unwrap_err().to_string();
        assert!(e.contains("min_push_score") && e.contains("m.toml"), "{e}");
        std::fs::write(
            &path,
            "[defaults]\nmin_push_score = 8.0\npushes = \"none\"\n",
        )
        .unwrap();
        assert!(Manifest::load(&path).is_ok());
    }

    #[test]
    fn unknown_labels_are_rejected_with_a_reason() {
        let e =
            Manifest::from_toml("[[clip]]\npath = \"a.bvh\"\nmotion = \"crawl\"\n").unwrap_err();
        assert!(e.contains("crawl") || e.contains("unknown variant"), "{e}");
    }
}
