//! Optional capabilities a backend offers beyond the contract: pictures, per-step traces, a
//! fast approximate mental simulator and per-step behaviour measures.
//!
//! The harness reaches them through [`Env::render`](crate::Env::render),
//! [`Env::trace`](crate::Env::trace), [`Env::kinematic`](crate::Env::kinematic) and
//! [`Env::behaviour`](crate::Env::behaviour), which return
//! `None` by default, so it never needs to know which backend it holds. A backend that offers one
//! implements the trait and returns `Some(self)`.

use std::fmt::Write as _;
use std::io;

use crate::{Action, EnvError};

/// Pictures of the current state, as SVG.
pub trait Render {
    /// A standalone SVG picture of the current state, captioned with `step`
    /// ([`EnvError::NotReset`] before the first reset).
    fn svg_frame(&self, step: usize) -> Result<String, EnvError>;

    /// Add the current state, captioned with `step`, as the next frame of `anim` (the first
    /// frame also sets the animation's header and static background).
    fn svg_push(&self, anim: &mut SvgAnimation, step: usize) -> Result<(), EnvError>;

    /// [`Render::svg_frame`] with `marks[i]` drawn on agent `i` (a fill colour, a label: what
    /// the harness knows of the agents and the backend does not, e.g. their character groups).
    /// The default ignores the marks; a backend that can place them overrides it.
    fn svg_frame_marked(&self, step: usize, marks: &[AgentMark]) -> Result<String, EnvError> {
        let _ = marks;
        self.svg_frame(step)
    }

    /// [`Render::svg_push`] with the marks of [`Render::svg_frame_marked`].
    fn svg_push_marked(
        &self,
        anim: &mut SvgAnimation,
        step: usize,
        marks: &[AgentMark],
    ) -> Result<(), EnvError> {
        let _ = marks;
        self.svg_push(anim, step)
    }
}

/// What the harness asks a picture to show on one agent.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct AgentMark {
    /// The agent's colour in the harness's key (an SVG colour, e.g. `#0072b2`): the backend
    /// shows it as the agent's fill or, where its own fill means something, as its outline.
    pub colour: Option<String>,
    /// A short label drawn on or beside the agent (escaped by the backend).
    pub label: Option<String>,
}

/// `text` with `&`, `<`, `>` and `"` escaped, for SVG and HTML text and double-quoted
/// attributes.
pub fn xml_escape(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    for c in text.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            _ => out.push(c),
        }
    }
    out
}

/// An animated SVG (SMIL) assembled from frames: each frame is shown for the same time, and the
/// animation loops forever. Backends fill it through [`Render::svg_push`].
#[derive(Clone, Debug, Default, PartialEq)]
pub struct SvgAnimation {
    /// The opening `<svg ...>` tag (and anything before the background).
    header: String,
    /// What every frame shares (the road, a legend), drawn once under the frames.
    background: Option<String>,
    frames: Vec<String>,
}

impl SvgAnimation {
    /// An empty animation: no header, no background, no frames.
    pub fn new() -> Self {
        Self::default()
    }

    /// Whether the header and background are set (a frame was pushed).
    pub fn is_started(&self) -> bool {
        self.background.is_some()
    }

    /// Set the header and background (the first frame's; later calls change nothing).
    pub fn start(&mut self, header: String, background: String) {
        if self.background.is_none() {
            self.header = header;
            self.background = Some(background);
        }
    }

    /// Add the SVG body of one frame (what differs from the background).
    pub fn push_frame(&mut self, body: String) {
        self.frames.push(body);
    }

    /// The number of frames pushed so far.
    pub fn len(&self) -> usize {
        self.frames.len()
    }

    /// Whether no frame has been pushed yet.
    pub fn is_empty(&self) -> bool {
        self.frames.is_empty()
    }

    /// The animated SVG, each frame shown for `frame_seconds`, looping forever.
    pub fn finish(&self, frame_seconds: f64) -> String {
        let n = self.frames.len().max(1);
        let dur = frame_seconds * n as f64;
        let mut out = self.header.clone();
        if let Some(bg) = &self.background {
            out.push_str(bg);
        }
        for (k, f) in self.frames.iter().enumerate() {
            // Visible only during its own slot of the cycle.
            let t0 = k as f64 / n as f64;
            let t1 = (k + 1) as f64 / n as f64;
            let (values, times) = if k == 0 {
                ("inline;none".to_string(), format!("0;{t1:.6}"))
            } else {
                ("none;inline;none".to_string(), format!("0;{t0:.6};{t1:.6}"))
            };
            let _ = write!(
                out,
                r#"<g display="{}"><animate attributeName="display" values="{values}" keyTimes="{times}" dur="{dur:.3}s" calcMode="discrete" repeatCount="indefinite"/>{f}</g>"#,
                if k == 0 { "inline" } else { "none" }
            );
        }
        out.push_str("</svg>\n");
        out
    }
}

/// Per-step trace rows of the current state, as CSV (one row per entity, e.g. per vehicle).
pub trait Trace {
    /// The CSV header line (without the newline).
    fn trace_header(&self) -> String;

    /// Write the rows of the current state, labelled `step`, each ending in a newline.
    fn write_trace(&self, step: usize, out: &mut dyn io::Write) -> io::Result<()>;
}

/// A fast approximate mental simulator `D` (the EFT agent's Algorithm 3): agent `me`'s
/// observation one step ahead when the agents in `predicted` take their predicted actions, every
/// other agent does what the backend's approximation assumes, and `me` takes its null action.
/// The driving world's is the authors' one-step kinematic update.
pub trait Kinematic {
    /// Write the imagined observation of `me` into `out` (its observation length).
    fn imagine_kinematic(
        &self,
        me: usize,
        predicted: &[(usize, Action)],
        out: &mut [f32],
    ) -> Result<(), EnvError>;
}

/// Per-agent, per-step behaviour measures and the per-step reward ceiling of a character: what
/// `eftb diversity` needs to say how much the character shapes behaviour and return.
///
/// The measures describe the state after the last step (call after [`Env::step`](crate::Env::step));
/// some depend on the agent's character (the driving world's `speed_error` is `|v - v*(c)|`),
/// so the character the agent is rewarded under is passed in.
pub trait Behaviour {
    /// The names of the measures, in the order [`Behaviour::measure`] writes them (the same for
    /// every agent and step).
    fn measure_names(&self) -> &[&'static str];

    /// Write agent `agent`'s measures of the current state into `out` (length
    /// [`Behaviour::measure_names`]), `character` being the character it is rewarded under
    /// (length `K`). [`EnvError::NotReset`] before the first reset.
    fn measure(&self, agent: usize, character: &[f32], out: &mut [f64]) -> Result<(), EnvError>;

    /// An upper bound of agent `agent`'s per-step reward `c . components + fixed` under
    /// `character`, where the backend knows one (`None` otherwise): an episode of `T` steps
    /// then earns at most `T` times this.
    fn step_reward_ceiling(&self, agent: usize, character: &[f32]) -> Option<f64>;
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn animation_shows_each_frame_in_its_slot() {
        let mut a = SvgAnimation::new();
        assert!(!a.is_started());
        a.start("<svg>".into(), "<bg/>".into());
        a.start("<other>".into(), "<x/>".into());
        a.push_frame("<f0/>".into());
        a.push_frame("<f1/>".into());
        assert_eq!(a.len(), 2);
        let s = a.finish(0.5);
        assert!(s.starts_with("<svg><bg/><g display=\"inline\">"));
        assert!(s.contains("keyTimes=\"0;0.500000;1.000000\" dur=\"1.000s\""));
        assert!(s.contains("<f1/></g></svg>\n"));
    }
}
