//! A dataset: a directory of episode files and a `dataset.json` manifest (the bottom
//! half of the paper's Table I: episodes, minutes, mean length). Opening one checks that
//! the manifest and the files agree and says what it did about it: partial files left by
//! a crash are moved aside into `partial/`, finished files the manifest missed are read
//! and added, entries whose file is gone are dropped. Nothing is counted silently.

use std::path::{Path, PathBuf};

use crate::LearnError;
use crate::episode::{EpisodeFile, PARTIAL_SUFFIX, read_episode};

/// The manifest's file name.
pub const MANIFEST: &str = "dataset.json";
/// Where partial files are moved.
pub const PARTIAL_DIR: &str = "partial";
/// Where episodes are written before they join the dataset.
pub const WORK_DIR: &str = ".work";

/// Where excluded episodes are kept (inside the dataset; not trained on, not counted).
pub const EXCLUDED_DIR: &str = "excluded";

/// One episode in the manifest.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct EpisodeEntry {
    /// File name inside the dataset directory.
    pub file: String,
    /// `train` or `test`.
    pub split: String,
    /// Initial-state seed.
    pub seed: u64,
    /// Ticks recorded.
    pub length_ticks: u32,
    /// The success test passed.
    pub success: bool,
    /// `scripted`, `person` or `policy`.
    pub operator: String,
}

/// `dataset.json`.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Manifest {
    /// Task (command-line name).
    pub task: String,
    /// Episodes, in the order they were added.
    pub episodes: Vec<EpisodeEntry>,
    /// Total demonstration time (minutes).
    pub total_minutes: f64,
    /// Mean episode length (10 Hz ticks).
    pub mean_length_ticks: f64,
}

impl Manifest {
    fn refresh_totals(&mut self) {
        let ticks: u64 = self
            .episodes
            .iter()
            .map(|e| u64::from(e.length_ticks))
            .sum();
        self.total_minutes = ticks as f64 * 0.1 / 60.0;
        self.mean_length_ticks = if self.episodes.is_empty() {
            0.0
        } else {
            ticks as f64 / self.episodes.len() as f64
        };
    }
}

/// What opening a dataset found and did.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize)]
pub struct OpenReport {
    /// Partial files moved into `partial/`.
    pub moved_partials: Vec<String>,
    /// Finished files the manifest lacked, added.
    pub added: Vec<String>,
    /// Manifest entries whose file was missing, dropped.
    pub dropped: Vec<String>,
    /// Files that are not readable episodes, left in place and not counted.
    pub unreadable: Vec<(String, String)>,
    /// Finished episodes in the work directory that never joined the dataset (an
    /// interrupted run), removed: the same command records them again, identically.
    pub discarded: Vec<String>,
}

impl OpenReport {
    /// Whether the dataset was consistent already.
    pub fn is_clean(&self) -> bool {
        *self == Self::default()
    }
}

/// An open dataset directory.
pub struct Dataset {
    dir: PathBuf,
    manifest: Manifest,
}

fn entry_of(file: &str, e: &EpisodeFile) -> EpisodeEntry {
    EpisodeEntry {
        file: file.to_owned(),
        split: e.header.split.clone(),
        seed: e.header.seed,
        length_ticks: e.outcome.length_ticks,
        success: e.outcome.success,
        operator: e.header.operator.clone(),
    }
}

impl Manifest {
    /// Reads `dir/dataset.json`; a missing or unreadable file is an error naming it.
    pub fn read(dir: &Path) -> Result<Self, LearnError> {
        let path = dir.join(MANIFEST);
        let text = std::fs::read_to_string(&path).map_err(|e| LearnError::io(&path, e))?;
        serde_json::from_str(&text).map_err(|e| LearnError::format(&path, format!("manifest: {e}")))
    }
}

impl Dataset {
    /// Opens (or creates) the dataset of `task` in `dir`, making manifest and files agree.
    pub fn open(dir: &Path, task: &str) -> Result<(Self, OpenReport), LearnError> {
        std::fs::create_dir_all(dir).map_err(|e| LearnError::io(dir, e))?;
        let manifest_path = dir.join(MANIFEST);
        let mut manifest = if manifest_path.exists() {
            Manifest::read(dir)?
        } else {
            Manifest {
                task: task.to_owned(),
                episodes: Vec::new(),
                total_minutes: 0.0,
                mean_length_ticks: 0.0,
            }
        };
        if manifest.task != task {
            return Err(LearnError::format(
                &manifest_path,
                format!("a {} dataset, not {task}", manifest.task),
            ));
        }
        let mut report = OpenReport::default();
        let mut names: Vec<String> = std::fs::read_dir(dir)
            .map_err(|e| LearnError::io(dir, e))?
            .filter_map(|e| e.ok())
            .filter(|e| e.file_type().is_ok_and(|t| t.is_file()))
            .map(|e| e.file_name().to_string_lossy().into_owned())
            .collect();
        names.sort();
        let work = dir.join(WORK_DIR);
        let mut staged: Vec<PathBuf> = match std::fs::read_dir(&work) {
            Ok(entries) => entries.filter_map(|e| e.ok()).map(|e| e.path()).collect(),
            Err(_) => Vec::new(),
        };
        staged.sort();
        let candidates = names
            .iter()
            .map(|n| dir.join(n))
            .chain(staged.iter().cloned());
        for from in candidates {
            let Some(name) = from.file_name().map(|n| n.to_string_lossy().into_owned()) else {
                continue;
            };
            if name.ends_with(PARTIAL_SUFFIX) {
                let aside = dir.join(PARTIAL_DIR);
                std::fs::create_dir_all(&aside).map_err(|e| LearnError::io(&aside, e))?;
                std::fs::rename(&from, aside.join(&name)).map_err(|e| LearnError::io(&from, e))?;
                report.moved_partials.push(name);
            } else if from.parent() == Some(work.as_path()) {
                std::fs::remove_file(&from).map_err(|e| LearnError::io(&from, e))?;
                report.discarded.push(name);
            }
        }
        manifest.episodes.retain(|e| {
            let here = names.contains(&e.file);
            if !here {
                report.dropped.push(e.file.clone());
            }
            here
        });
        for name in names.iter().filter(|n| n.ends_with(".mcap")) {
            if manifest.episodes.iter().any(|e| &e.file == name) {
                continue;
            }
            match read_episode(&dir.join(name)) {
                Ok(e) if e.header.task == task => {
                    manifest.episodes.push(entry_of(name, &e));
                    report.added.push(name.clone());
                }
                Ok(e) => report
                    .unreadable
                    .push((name.clone(), format!("an episode of {}", e.header.task))),
                Err(err) => report.unreadable.push((name.clone(), err.to_string())),
            }
        }
        let mut dataset = Self {
            dir: dir.to_path_buf(),
            manifest,
        };
        if !report.is_clean() || !manifest_path.exists() {
            dataset.save()?;
        }
        Ok((dataset, report))
    }

    /// The manifest.
    pub fn manifest(&self) -> &Manifest {
        &self.manifest
    }

    /// The directory.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// Where episodes are written before [`Dataset::add`] takes them in.
    pub fn work_dir(&self) -> PathBuf {
        self.dir.join(WORK_DIR)
    }

    /// Whether an episode of this split and seed is in the dataset.
    pub fn contains(&self, split: &str, seed: u64) -> bool {
        self.manifest
            .episodes
            .iter()
            .any(|e| e.split == split && e.seed == seed)
    }

    /// Takes a finished episode file into the dataset (moving it into the directory, if
    /// it is elsewhere, e.g. in [`Dataset::work_dir`]) and saves the manifest.
    pub fn add(&mut self, path: &Path) -> Result<PathBuf, LearnError> {
        let e = read_episode(path)?;
        let file = path
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .ok_or_else(|| LearnError::format(path, "no file name"))?;
        let to = self.dir.join(&file);
        if to != path {
            std::fs::rename(path, &to).map_err(|e| LearnError::io(path, e))?;
        }
        self.manifest.episodes.retain(|x| x.file != file);
        self.manifest.episodes.push(entry_of(&file, &e));
        self.save()?;
        Ok(to)
    }

    /// The manifest entry of `file`, or an error naming it.
    fn entry(&self, file: &str) -> Result<(), LearnError> {
        if self.manifest.episodes.iter().any(|e| e.file == file) {
            Ok(())
        } else {
            Err(LearnError::format(
                &self.dir.join(file),
                "not an episode of this dataset",
            ))
        }
    }

    /// Takes the episode `file` out of the dataset into `excluded/` (kept, no longer
    /// trained on) and returns where it went. A crash between the two steps leaves a
    /// dataset whose next `open` drops the entry of the moved file: consistent either way.
    pub fn exclude(&mut self, file: &str) -> Result<PathBuf, LearnError> {
        self.entry(file)?;
        let excluded = self.dir.join(EXCLUDED_DIR);
        std::fs::create_dir_all(&excluded).map_err(|e| LearnError::io(&excluded, e))?;
        let (from, to) = (self.dir.join(file), excluded.join(file));
        std::fs::rename(&from, &to).map_err(|e| LearnError::io(&from, e))?;
        self.manifest.episodes.retain(|e| e.file != file);
        self.save()?;
        Ok(to)
    }

    /// Deletes the episode `file` and its entry (the file first: a crash between leaves
    /// an entry the next `open` drops).
    pub fn delete(&mut self, file: &str) -> Result<(), LearnError> {
        self.entry(file)?;
        let path = self.dir.join(file);
        std::fs::remove_file(&path).map_err(|e| LearnError::io(&path, e))?;
        self.manifest.episodes.retain(|e| e.file != file);
        self.save()
    }

    /// Writes the manifest atomically (temporary file, fsync, rename).
    fn save(&mut self) -> Result<(), LearnError> {
        self.manifest.refresh_totals();
        let path = self.dir.join(MANIFEST);
        let tmp = self.dir.join(format!("{MANIFEST}.tmp"));
        let text = serde_json::to_string_pretty(&self.manifest)
            .map_err(|e| LearnError::format(&path, format!("manifest: {e}")))?;
        {
            use std::io::Write;
            let mut f = std::fs::File::create(&tmp).map_err(|e| LearnError::io(&tmp, e))?;
            f.write_all(text.as_bytes())
                .and_then(|()| f.sync_all())
                .map_err(|e| LearnError::io(&tmp, e))?;
        }
        std::fs::rename(&tmp, &path).map_err(|e| LearnError::io(&tmp, e))?;
        std::fs::File::open(&self.dir)
            .and_then(|d| d.sync_all())
            .map_err(|e| LearnError::io(&self.dir, e))
    }
}
