//! Pictures of an episode: the frames a backend draws of itself (the `render` capability),
//! each agent marked with its character group and index, a side panel with the society's
//! characters (and, for `proposed`, the characters the thinker inferred), written as SVG frames
//! and an animated SVG, PNG frames, or an animated GIF ([`raster`]).
//!
//! `eftb render` ([`crate::cli::render`]) and the report's episode ([`crate::report::episode`])
//! both draw through [`draw_society`].

pub mod raster;

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use eftb_api::{xml_escape, AgentMark, Env, EnvError, SvgAnimation};

use crate::jobs::eval::Evaluation;

/// What `eftb render` writes.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Format {
    /// `frame_NNNNN.svg` for each drawn step and the animated SVG.
    Svg,
    /// `frame_NNNNN.png` for each drawn step.
    Png,
    /// One animated GIF of the drawn steps.
    Gif,
}

/// The group colours of the marks and the panel: Okabe & Ito's, without the orange that the
/// driving world's lane-changing humans wear, then Tableau 10's others.
const GROUP_COLOURS: &[&str] = &[
    "#0072B2", "#D55E00", "#009E73", "#CC79A7", "#56B4E9", "#000000", "#9467BD", "#8C564B",
    "#BCBD22", "#17BECF",
];

/// The colour of character group `g`.
pub fn group_colour(g: usize) -> &'static str {
    GROUP_COLOURS[g % GROUP_COLOURS.len()]
}

/// The marks of a society: agent `i` coloured by its group and labelled with its index (`*`
/// after a thinker's).
pub fn society_marks(group: &[usize], thinking: &[bool]) -> Vec<AgentMark> {
    group
        .iter()
        .enumerate()
        .map(|(i, &g)| AgentMark {
            colour: Some(group_colour(g).to_string()),
            label: Some(if thinking.get(i).copied().unwrap_or(false) {
                format!("{i}*")
            } else {
                i.to_string()
            }),
        })
        .collect()
}

/// The frames of one episode, drawn every `every`-th state (state 0: right after the reset).
pub struct Frames {
    every: u64,
    marks: Vec<AgentMark>,
    state: usize,
    /// `(step, standalone SVG)` of every drawn state.
    pub svgs: Vec<(usize, String)>,
    /// The same states as one animation.
    pub anim: SvgAnimation,
    /// Keep at most this many frames (the rest of the episode runs undrawn).
    limit: usize,
}

impl Frames {
    /// Frames of every `every`-th state (at least 1), marked with `marks`.
    pub fn new(every: u64, marks: Vec<AgentMark>) -> Self {
        Self {
            every: every.max(1),
            marks,
            state: 0,
            svgs: Vec::new(),
            anim: SvgAnimation::new(),
            limit: usize::MAX,
        }
    }

    /// At most `limit` frames (the report's short animation).
    pub fn with_limit(mut self, limit: usize) -> Self {
        self.limit = limit;
        self
    }

    /// Draw the state of `env` if it is one of the drawn ones: the hook of
    /// [`eftb_baselines::runner::Hooked`].
    pub fn on_state(&mut self, env: &dyn Env) -> Result<(), EnvError> {
        let step = self.state;
        self.state += 1;
        if !(step as u64).is_multiple_of(self.every) || self.svgs.len() >= self.limit {
            return Ok(());
        }
        let render = env
            .render()
            .ok_or_else(|| EnvError::Backend(format!("{} offers no pictures", env.spec().id)))?;
        self.svgs
            .push((step, render.svg_frame_marked(step, &self.marks)?));
        render.svg_push_marked(&mut self.anim, step, &self.marks)
    }
}

/// A side panel beside the pictures: a title and lines, each with an optional colour swatch.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Panel {
    /// The lines, top to bottom: `(swatch colour, text)`.
    pub lines: Vec<(Option<String>, String)>,
}

/// The panel's width (px).
const PANEL_W: f64 = 540.0;
/// One line's height (px).
const LINE_H: f64 = 16.0;

impl Panel {
    /// Add a line without a swatch.
    pub fn line(&mut self, text: impl Into<String>) {
        self.lines.push((None, text.into()));
    }

    /// Add a line with a colour swatch.
    pub fn swatch(&mut self, colour: &str, text: impl Into<String>) {
        self.lines.push((Some(colour.to_string()), text.into()));
    }

    /// `svg` (a backend's frame or animation, whose root has `width`, `height` and `viewBox="0
    /// 0 W H"`) widened by the panel on its right, drawn on top of everything.
    pub fn beside(&self, svg: &str) -> Result<String> {
        let root_end = svg
            .find("<svg")
            .and_then(|s| svg[s..].find('>').map(|e| s + e))
            .context("the picture has no <svg> root")?;
        let root = &svg[..root_end];
        let attr = |name: &str| -> Result<f64> {
            let key = format!(" {name}=\"");
            let s = root
                .find(&key)
                .map(|i| i + key.len())
                .with_context(|| format!("the picture's root has no {name}"))?;
            let e = root[s..].find('"').context("an unterminated attribute")? + s;
            root[s..e]
                .trim_end_matches("px")
                .parse::<f64>()
                .with_context(|| format!("the picture's {name} `{}`", &root[s..e]))
        };
        let (w, h) = (attr("width")?, attr("height")?);
        let (pw, ph) = (w + PANEL_W, h.max(24.0 + LINE_H * self.lines.len() as f64));
        let old_box = format!("viewBox=\"0 0 {w} {h}\"");
        if !root.contains(&old_box) {
            bail!("the picture's root has no `{old_box}`");
        }
        let new_root = root
            .replacen(&format!(" width=\"{w}\""), &format!(" width=\"{pw}\""), 1)
            .replacen(&format!(" height=\"{h}\""), &format!(" height=\"{ph}\""), 1)
            .replacen(&old_box, &format!("viewBox=\"0 0 {pw} {ph}\""), 1);
        let mut panel = format!(
            r##"<g font-family="sans-serif" font-size="12"><rect x="{w}" y="0" width="{PANEL_W}" height="{ph}" fill="#ffffff"/>"##
        );
        for (k, (swatch, text)) in self.lines.iter().enumerate() {
            let y = 20.0 + LINE_H * k as f64;
            let mut x = w + 10.0;
            if let Some(c) = swatch {
                let _ = write!(
                    panel,
                    r#"<rect x="{x}" y="{:.1}" width="12" height="10" fill="{}" stroke="black" stroke-width="0.5"/>"#,
                    y - 9.0,
                    xml_escape(c)
                );
                x += 18.0;
            }
            let _ = write!(
                panel,
                r##"<text x="{x}" y="{y:.1}" fill="#202020">{}</text>"##,
                xml_escape(text)
            );
        }
        panel.push_str("</g>");
        let body_end = svg.rfind("</svg>").context("the picture has no </svg>")?;
        Ok(format!(
            "{new_root}{}{panel}{}",
            &svg[root_end..body_end],
            &svg[body_end..]
        ))
    }
}

/// A character as `(1.68, 0.00, 0.22, 0.22)`.
pub fn character(c: &[f32]) -> String {
    let parts: Vec<String> = c.iter().map(|v| format!("{v:.2}")).collect();
    format!("({})", parts.join(", "))
}

/// What the panel says of an evaluated society: who is who, the groups' characters, what the
/// thinkers assumed of the others (with each agent's L1 to its true character), the returns.
pub struct SocietyView<'a> {
    /// The panel's first line (environment, learner, method).
    pub title: String,
    /// The second: where the society comes from.
    pub source: String,
    /// Every agent's true character.
    pub characters: &'a [Vec<f32>],
    /// Every agent's group.
    pub group: &'a [usize],
    /// Whether each agent thought ahead.
    pub thinking: &'a [bool],
    /// The characters the thinkers assumed (`proposed`: inferred).
    pub assumed: &'a BTreeMap<usize, Vec<f32>>,
    /// Every agent's return under its own character.
    pub returns: &'a [f32],
}

impl SocietyView<'_> {
    /// The panel of this society.
    pub fn panel(&self) -> Panel {
        let mut p = Panel::default();
        p.line(self.title.clone());
        p.line(self.source.clone());
        p.line("colour: character group; label: agent (* thinks ahead)");
        let mut groups: BTreeMap<usize, Vec<usize>> = BTreeMap::new();
        for (i, &g) in self.group.iter().enumerate() {
            groups.entry(g).or_default().push(i);
        }
        for (g, members) in &groups {
            p.swatch(
                group_colour(*g),
                format!(
                    "group {g}: c = {} ({} agents)",
                    character(&self.characters[members[0]]),
                    members.len()
                ),
            );
        }
        if !self.assumed.is_empty() {
            p.line("inferred by the thinker(s): agent, inferred c, L1 to the true c");
            for (j, c) in self.assumed {
                let l1: f32 = c
                    .iter()
                    .zip(&self.characters[*j])
                    .map(|(a, b)| (a - b).abs())
                    .sum();
                p.swatch(
                    group_colour(self.group[*j]),
                    format!("agent {j}: {} L1 {l1:.3}", character(c)),
                );
            }
            let unseen: Vec<String> = (0..self.group.len())
                .filter(|j| !self.thinking[*j] && !self.assumed.contains_key(j))
                .map(|j| j.to_string())
                .collect();
            if !unseen.is_empty() {
                p.line(format!(
                    "not seen while observing (given the thinker's own c): agent {}",
                    unseen.join(", ")
                ));
            }
        }
        let thinkers: Vec<f64> = (0..self.returns.len())
            .filter(|&i| self.thinking[i])
            .map(|i| self.returns[i] as f64)
            .collect();
        if thinkers.is_empty() {
            if let Some(r) = self.returns.first() {
                p.line(format!("return of agent 0: {r:.2}"));
            }
        } else {
            p.line(format!(
                "return of the thinker(s): {:.2}",
                crate::stats::mean(&thinkers)
            ));
        }
        let all: Vec<f64> = self.returns.iter().map(|&r| r as f64).collect();
        p.line(format!(
            "mean return of all {} agents: {:.2}",
            all.len(),
            crate::stats::mean(&all)
        ));
        p
    }
}

/// Society `s` of `eval` drawn every `every`-th state (at most `limit` frames), with its panel.
pub fn draw_society(
    eval: &Evaluation,
    env: &mut dyn Env,
    s: u64,
    every: u64,
    limit: usize,
) -> Result<(Frames, Panel)> {
    let (_, group) = eval.society_of(s);
    let thinking = eval.thinkers_of(env.n_agents());
    let mut frames = Frames::new(every, society_marks(&group, &thinking)).with_limit(limit);
    let episode = eval.watch(
        env,
        s,
        &mut |e: &dyn eftb_api::Env| -> Result<(), EnvError> { frames.on_state(e) },
    )?;
    let a = eval.args();
    let view = SocietyView {
        title: format!(
            "{} | {} | method {} | n = {}",
            a.env,
            eval.algo(),
            a.method.name(),
            a.groups
                .map_or("the checkpoint's".to_string(), |g| g.to_string()),
        ),
        source: format!("the society of `eftb eval --seed {}` seed {s}", a.seed),
        characters: &episode.characters,
        group: &episode.group,
        thinking: &episode.thinking,
        assumed: &episode.assumed,
        returns: &episode.returns,
    };
    Ok((frames, view.panel()))
}

/// Write `frames` under `out` in `format`, the panel (if any) beside each picture: SVG frames
/// `frame_NNNNN.svg` and the animation `<stem>.svg`; PNG frames `frame_NNNNN.png`; or the
/// animation `<stem>.gif`. Returns the files written.
pub fn write(
    frames: &Frames,
    panel: Option<&Panel>,
    out: &Path,
    stem: &str,
    format: Format,
    frame_seconds: f64,
) -> Result<Vec<PathBuf>> {
    std::fs::create_dir_all(out).with_context(|| format!("creating folder {}", out.display()))?;
    let with_panel = |svg: &str| -> Result<String> {
        match panel {
            Some(p) => p.beside(svg),
            None => Ok(svg.to_string()),
        }
    };
    let mut written = Vec::new();
    let put = |path: PathBuf, bytes: &[u8], written: &mut Vec<PathBuf>| -> Result<()> {
        std::fs::write(&path, bytes).with_context(|| format!("writing {}", path.display()))?;
        written.push(path);
        Ok(())
    };
    match format {
        Format::Svg => {
            for (step, svg) in &frames.svgs {
                let path = out.join(format!("frame_{step:05}.svg"));
                put(path, with_panel(svg)?.as_bytes(), &mut written)?;
            }
            let anim = with_panel(&frames.anim.finish(frame_seconds))?;
            put(
                out.join(format!("{stem}.svg")),
                anim.as_bytes(),
                &mut written,
            )?;
        }
        Format::Png => {
            let r = raster::Rasteriser::new();
            for (step, svg) in &frames.svgs {
                let png = r.png(&with_panel(svg)?)?;
                put(out.join(format!("frame_{step:05}.png")), &png, &mut written)?;
            }
        }
        Format::Gif => {
            let r = raster::Rasteriser::new();
            let pictures = frames
                .svgs
                .iter()
                .map(|(_, svg)| with_panel(svg))
                .collect::<Result<Vec<_>>>()?;
            let gif = r.gif(&pictures, frame_seconds)?;
            put(out.join(format!("{stem}.gif")), &gif, &mut written)?;
        }
    }
    Ok(written)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_panel_widens_the_picture_and_keeps_its_body() {
        let svg = r#"<svg xmlns="http://www.w3.org/2000/svg" width="700" height="700" viewBox="0 0 700 700"><rect width="700" height="700" fill="white"/><circle cx="1" cy="2" r="3"/></svg>
"#;
        let mut p = Panel::default();
        p.line("a < b");
        p.swatch("#0072B2", "group 0");
        let out = p.beside(svg).unwrap();
        assert!(out.starts_with(
            r#"<svg xmlns="http://www.w3.org/2000/svg" width="1240" height="700" viewBox="0 0 1240 700">"#
        ));
        assert!(out.contains(r#"<circle cx="1" cy="2" r="3"/>"#));
        assert!(out.contains("a &lt; b"));
        assert!(out.contains(r##"fill="#0072B2""##));
        assert!(out.ends_with("</g></svg>\n"));
        // A picture without the expected root is refused, not garbled.
        assert!(p.beside("<svg width=\"1\">").is_err());
    }

    #[test]
    fn marks_colour_by_group_and_star_the_thinker() {
        let m = society_marks(&[0, 1, 1], &[true, false, false]);
        assert_eq!(m[0].label.as_deref(), Some("0*"));
        assert_eq!(m[2].label.as_deref(), Some("2"));
        assert_eq!(m[1].colour, m[2].colour);
        assert_ne!(m[0].colour, m[1].colour);
    }
}
