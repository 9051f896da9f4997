//! Pictures of the MPE scenarios (the [`Render`] capability), drawn as mpe2 1.1.1's
//! `SimpleEnv.draw` does: a 700 x 700 white canvas, every entity (agents, then landmarks) a
//! circle of radius `size * 350` px in its scenario colour times 200 with a 1 px black border,
//! and the camera scaled to the frame's farthest entity (`cam_range` = the largest absolute
//! coordinate; positions map to `x / cam_range * 0.9 * 350 + 350`, y up). Colours are the
//! scenarios' (`reset_world`): simple_spread agents (0.35, 0.35, 0.85) and landmarks 0.25 grey;
//! simple_adversary's adversary (0.85, 0.35, 0.35), good agents (0.35, 0.35, 0.85), landmarks
//! 0.15 grey and the goal (0.15, 0.65, 0.15); simple_tag's adversaries (0.85, 0.35, 0.35), good
//! agents (0.35, 0.85, 0.35) and obstacles 0.25 grey. None of the three scenarios communicates
//! (every agent is silent), so there is no message text to draw.
//!
//! Each circle carries its entity's name and world position (`data-name`, `data-x`, `data-y`),
//! so a frame can be read back against the trajectory it shows.

use std::fmt::Write as _;

use eftb_api::{xml_escape, AgentMark, EnvError, Render, SvgAnimation};

use super::{Kind, MpeEnv};

/// The canvas side in px (mpe2's 700).
const SIDE: f64 = 700.0;

fn rgb(c: [f64; 3]) -> String {
    // mpe2 draws `entity.color * 200`.
    let v = |x: f64| (x * 200.0).round() as u8;
    format!("rgb({},{},{})", v(c[0]), v(c[1]), v(c[2]))
}

impl MpeEnv {
    /// The colour of entity `e` (agents first, then landmarks), as its scenario sets it.
    fn colour(&self, e: usize) -> [f64; 3] {
        let na = self.layout.n_agents();
        let (red, blue, green) = ([0.85, 0.35, 0.35], [0.35, 0.35, 0.85], [0.35, 0.85, 0.35]);
        if e < na {
            let adversary = self.layout.agents[e].adversary;
            return match (self.cfg.kind, adversary) {
                (Kind::Spread, _) => blue,
                (_, true) => red,
                (Kind::Adversary, false) => blue,
                (Kind::Tag, false) => green,
            };
        }
        match self.cfg.kind {
            Kind::Adversary if e - na == self.goal => [0.15, 0.65, 0.15],
            Kind::Adversary => [0.15; 3],
            _ => [0.25; 3],
        }
    }

    /// The name of entity `e`: the agent's, or `landmark_k`.
    fn entity_name(&self, e: usize) -> String {
        let na = self.layout.n_agents();
        if e < na {
            self.spec.agents[e].name.clone()
        } else {
            format!("landmark_{}", e - na)
        }
    }

    /// The circles of the current state and its caption; agent `i` filled and labelled as
    /// `marks[i]` asks, where given.
    fn frame_body(&self, step: usize, marks: &[AgentMark]) -> Result<String, EnvError> {
        if !self.ready {
            return Err(EnvError::NotReset);
        }
        let cam = self
            .pos
            .iter()
            .flat_map(|p| [p[0].abs(), p[1].abs()])
            .fold(0.0f64, f64::max);
        let cam = if cam > 0.0 { cam } else { 1.0 };
        let half = SIDE / 2.0;
        let mut s = String::new();
        for (e, p) in self.pos.iter().enumerate() {
            let size = if e < self.layout.n_agents() {
                self.layout.agents[e].size
            } else {
                self.layout.landmark_size
            };
            let x = p[0] / cam * half * 0.9 + half;
            let y = -p[1] / cam * half * 0.9 + half;
            let mark = marks.get(e).filter(|_| e < self.layout.n_agents());
            // mpe2's fill says what the entity is (adversary, good agent): a mark's colour is
            // its outline.
            let (stroke, width) = match mark.and_then(|m| m.colour.as_deref()) {
                Some(c) => (xml_escape(c), 3),
                None => ("black".to_string(), 1),
            };
            let _ = write!(
                s,
                r#"<circle cx="{x:.2}" cy="{y:.2}" r="{:.2}" fill="{}" stroke="{stroke}" stroke-width="{width}" data-name="{}" data-x="{}" data-y="{}"/>"#,
                size * 350.0,
                rgb(self.colour(e)),
                self.entity_name(e),
                p[0],
                p[1]
            );
            if let Some(label) = mark.and_then(|m| m.label.as_deref()) {
                let _ = write!(
                    s,
                    r#"<text x="{x:.2}" y="{:.2}" font-family="sans-serif" font-size="11" text-anchor="middle" stroke="white" stroke-width="2.5" paint-order="stroke">{}</text>"#,
                    y - size * 350.0 - 3.0,
                    xml_escape(label)
                );
            }
        }
        let _ = write!(
            s,
            r#"<text x="10" y="20" font-family="sans-serif" font-size="14">{} step {step}</text>"#,
            self.spec.id
        );
        Ok(s)
    }

    fn header() -> String {
        format!(
            r#"<svg xmlns="http://www.w3.org/2000/svg" width="{SIDE}" height="{SIDE}" viewBox="0 0 {SIDE} {SIDE}">"#
        )
    }

    fn background() -> String {
        format!(r#"<rect width="{SIDE}" height="{SIDE}" fill="white"/>"#)
    }
}

impl Render for MpeEnv {
    fn svg_frame(&self, step: usize) -> Result<String, EnvError> {
        self.svg_frame_marked(step, &[])
    }

    fn svg_push(&self, anim: &mut SvgAnimation, step: usize) -> Result<(), EnvError> {
        self.svg_push_marked(anim, step, &[])
    }

    fn svg_frame_marked(&self, step: usize, marks: &[AgentMark]) -> Result<String, EnvError> {
        let body = self.frame_body(step, marks)?;
        Ok(format!(
            "{}{}{body}</svg>\n",
            Self::header(),
            Self::background()
        ))
    }

    fn svg_push_marked(
        &self,
        anim: &mut SvgAnimation,
        step: usize,
        marks: &[AgentMark],
    ) -> Result<(), EnvError> {
        let body = self.frame_body(step, marks)?;
        anim.start(Self::header(), Self::background());
        anim.push_frame(body);
        Ok(())
    }
}
