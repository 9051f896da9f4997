//! The `eftb` subcommands, one file each.

pub mod algos;
pub mod envs;
pub mod eval;
pub mod infer;
pub mod render;
pub mod replay;
pub mod rollout;
pub mod trace;
pub mod train;

use indicatif::{ProgressBar, ProgressStyle};

/// A progress bar on stderr (hidden when stderr is not a terminal).
pub fn progress(len: u64, what: &str) -> ProgressBar {
    let pb = ProgressBar::new(len);
    pb.set_style(
        ProgressStyle::with_template("{msg} [{bar:40}] {pos}/{len} ({eta})")
            .expect("valid template")
            .progress_chars("=> "),
    );
    pb.set_message(what.to_string());
    pb
}

/// A character `c1,c2,...` on the command line (negative values need no `=`).
#[derive(Clone, Debug, PartialEq)]
pub struct CharacterArg(pub Vec<f32>);

impl std::str::FromStr for CharacterArg {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        parse_character(s).map(CharacterArg)
    }
}

/// Parse `c1,c2,...` into a character vector, naming the field on error.
pub fn parse_character(s: &str) -> Result<Vec<f32>, String> {
    s.split(',')
        .map(|t| {
            let v: f32 = t
                .trim()
                .parse()
                .map_err(|_| format!("character: '{t}' is not a number (write c1,c2,...)"))?;
            if v.is_finite() {
                Ok(v)
            } else {
                Err(format!("character: '{t}' is not finite"))
            }
        })
        .collect()
}
