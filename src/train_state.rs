//! `DIR/train_state.bin`: what `eftb train --resume DIR` continues from. `--checkpoint-every N`
//! writes it next to `checkpoint.json` (atomically, through a temporary file) for learners that
//! can resume ([`Learner::resumable`]).
//!
//! Layout (little-endian, [`eftb_baselines::state`]): the magic `EFTBSTATE`, a JSON header (the
//! run's command line as resolved, the environment it ran on, the `train.csv` header and rows so
//! far), the learner's own state (weights, optimiser moments, target networks, random streams,
//! counters, the replay buffer: only its filled part), and a 64-bit checksum of all of it. The
//! environment needs no state of its own: checkpoints fall between episodes, and episode `e` is
//! reset with `seed::derive(seed, e)`.

use std::fs::File;
use std::io::{BufReader, Seek, SeekFrom};
use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use eftb_baselines::state::{verify, StateReader, StateWriter};
use eftb_baselines::Learner;
use serde::{Deserialize, Serialize};
use serde_json::Value;

use crate::checkpoint::EnvFingerprint;
use crate::io::write_atomic;

/// The file's name inside a run folder.
pub const FILE: &str = "train_state.bin";
const MAGIC: &[u8] = b"EFTBSTATE";
const VERSION: u64 = 1;

/// The command line of a run, as resolved when it started: what `--resume` fills in and checks
/// the flags given again against.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RunRecord {
    /// `--env` as given.
    pub env: String,
    /// `--param` as given (KEY=VALUE).
    pub params: Vec<String>,
    /// `--algo`.
    pub algo: String,
    /// `--seed`: the training seed; episode e resets with `seed::derive(seed, e)`.
    pub seed: u64,
    /// `--episodes`; `None` when not given.
    pub episodes: Option<u64>,
    /// `--frames`; `None` when not given.
    pub frames: Option<u64>,
    /// Steps per episode as resolved (the flag, or the environment's default).
    pub steps: u64,
    /// The character space given with `--space`, as JSON (the text, not an `@FILE` name).
    pub space: Option<String>,
    /// `--groups n`: the n-group society trained in; `None`: characters from the space (or the defaults).
    pub groups: Option<u64>,
    /// The learner's resolved configuration (`--config` and `--relabel` over the defaults).
    pub config: Value,
    /// `--checkpoint-every N`: episodes between two state files.
    pub checkpoint_every: u64,
    /// `--eval-every N` (0: no evaluation during training; absent from older states).
    #[serde(default)]
    pub eval_every: u64,
    /// `--eval-episodes` (0 when not given).
    #[serde(default)]
    pub eval_episodes: u64,
}

/// The JSON header of `train_state.bin`, after the magic and the file version.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Header {
    /// `eftb-train-state`.
    pub format: String,
    /// The header's layout version (1).
    pub version: u64,
    /// The run's resolved command line, checked against the flags given with `--resume`.
    pub run: RunRecord,
    /// The environment the learner ran on; `--resume` refuses any difference, parameters included.
    pub env: EnvFingerprint,
    /// `train.csv`'s header cells.
    pub csv_header: Vec<String>,
    /// `train.csv`'s rows so far, one per finished episode (a resumed run continues from them).
    pub rows: Vec<Vec<String>>,
}

/// Write `DIR/train_state.bin` for `learner` (atomically: an interrupted write leaves the
/// previous file in place).
pub fn write(dir: &Path, header: &Header, learner: &dyn Learner) -> Result<()> {
    let json = serde_json::to_vec(header).context("encoding the training state header")?;
    write_atomic(&dir.join(FILE), |w| {
        let mut s = StateWriter::new(w);
        s.bytes(MAGIC)?;
        s.u64(VERSION)?;
        s.blob(&json)?;
        learner.save_state(&mut s)?;
        s.finish()?;
        Ok(())
    })
    .with_context(|| format!("writing {}", dir.join(FILE).display()))
}

/// A verified state file, its header read; [`Opened::load_into`] reads the learner's part.
pub struct Opened {
    /// The state file (`DIR/train_state.bin`).
    pub path: PathBuf,
    /// Its header, already parsed.
    pub header: Header,
    file: BufReader<File>,
    left: u64,
}

/// Open `DIR/train_state.bin`: check its checksum over the whole file first (a truncated or
/// altered file is refused before anything is parsed), then read its header.
pub fn open(dir: &Path) -> Result<Opened> {
    let path = dir.join(FILE);
    if !path.exists() {
        let algo = std::fs::read_to_string(dir.join("checkpoint.json"))
            .ok()
            .and_then(|t| serde_json::from_str::<Value>(&t).ok())
            .and_then(|v| v.get("algo").and_then(|a| a.as_str()).map(String::from));
        let what = match algo {
            Some(a) => format!(
                "the run there (algo `{a}`) has a checkpoint but no training state: it was not trained with `--checkpoint-every N`, or `{a}` cannot resume"
            ),
            None => "no run there".into(),
        };
        bail!(
            "--resume {}: {} not found; {what}",
            dir.display(),
            path.display()
        );
    }
    let shown = path.display().to_string();
    let mut f = File::open(&path).with_context(|| format!("opening {shown}"))?;
    let len = verify(&mut BufReader::new(&mut f)).with_context(|| format!("reading {shown}"))?;
    f.seek(SeekFrom::Start(0))?;
    let mut file = BufReader::with_capacity(1 << 20, f);
    let mut r = StateReader::new(&mut file, len);
    let mut magic = [0u8; MAGIC.len()];
    r.raw("magic", &mut magic)?;
    if magic != MAGIC {
        bail!("{shown} is not an EFT-Bench training state");
    }
    let version = r.u64("version")?;
    if version != VERSION {
        bail!("{shown} has version {version}; this build reads version {VERSION}");
    }
    let json = r.blob("header")?;
    let header: Header = serde_json::from_slice(&json)
        .with_context(|| format!("{shown}: the header is not a training state header"))?;
    let left = r.left();
    Ok(Opened {
        path,
        header,
        file,
        left,
    })
}

impl Opened {
    /// Read the learner's state into `learner` (freshly built from the recorded setup). On an
    /// error the caller drops the learner: nothing half-loaded survives.
    pub fn load_into(mut self, learner: &mut dyn Learner) -> Result<Header> {
        let shown = self.path.display().to_string();
        let mut r = StateReader::new(&mut self.file, self.left);
        learner
            .load_state(&mut r)
            .with_context(|| format!("{shown}: loading the {} state", learner.algo()))?;
        r.end().with_context(|| shown.clone())?;
        if learner.episodes() != self.header.rows.len() {
            bail!(
                "{shown}: the learner has finished {} episodes but the header records {} rows",
                learner.episodes(),
                self.header.rows.len()
            );
        }
        Ok(self.header)
    }
}
