//! Pictures of the ring road: one SVG frame per step, and an animated SVG of many frames.
//!
//! The chart (arc length `x`, lateral `y`) maps onto the ring: angle `2 pi x / L`
//! (counter-clockwise), radius `L / 2 pi` at the road's centre line, lane 0 outermost. Agents are
//! drawn in blue, IDM humans grey, lane-changing humans orange; a red outline marks a safety
//! intervention on that step, a red fill a collision.

use std::f64::consts::PI;
use std::fmt::Write;

use eftb_api::{xml_escape, AgentMark, SvgAnimation};

use crate::world::{VehicleKind, World};

/// Canvas size (px) and margin.
const SIZE: f64 = 800.0;
const MARGIN: f64 = 30.0;

struct Geometry {
    scale: f64,
    centre: f64,
    r_mid: f64,
    lanes: usize,
    lane_width: f64,
    length: f64,
}

impl Geometry {
    fn of(world: &World) -> Self {
        let c = world.config();
        let r_mid = c.length / (2.0 * PI);
        let r_out = r_mid + c.lanes as f64 * c.lane_width * 0.5;
        Self {
            scale: (SIZE * 0.5 - MARGIN) / r_out,
            centre: SIZE * 0.5,
            r_mid,
            lanes: c.lanes,
            lane_width: c.lane_width,
            length: c.length,
        }
    }

    /// Radius (m) of chart lateral `y` (m from the outer edge).
    fn radius(&self, y: f64) -> f64 {
        self.r_mid + self.lanes as f64 * self.lane_width * 0.5 - y
    }

    /// Screen point of chart `(x, y)` and the heading (degrees) of travel there.
    fn screen(&self, x: f64, y: f64) -> (f64, f64, f64) {
        let th = 2.0 * PI * x / self.length;
        let r = self.radius(y) * self.scale;
        let px = self.centre + r * th.cos();
        let py = self.centre - r * th.sin();
        // d/dtheta of (cos, -sin) is (-sin, -cos).
        let heading = (-th.cos()).atan2(-th.sin()).to_degrees();
        (px, py, heading)
    }
}

fn colour(kind: VehicleKind) -> &'static str {
    match kind {
        VehicleKind::Agent => "#1f6fd1",
        VehicleKind::Idm => "#8a8a8a",
        VehicleKind::LaneChanger => "#e08a12",
    }
}

/// The road (asphalt annulus and lane markings), as SVG elements.
fn road(g: &Geometry, out: &mut String) {
    let c = g.centre;
    let r_out = g.radius(0.0) * g.scale;
    let r_in = g.radius(g.lanes as f64 * g.lane_width) * g.scale;
    let _ = write!(
        out,
        r##"<circle cx="{c}" cy="{c}" r="{:.2}" fill="none" stroke="#3b3b3b" stroke-width="{:.2}"/>"##,
        (r_out + r_in) * 0.5,
        r_out - r_in
    );
    for k in 1..g.lanes {
        let r = g.radius(k as f64 * g.lane_width) * g.scale;
        let _ = write!(
            out,
            r##"<circle cx="{c}" cy="{c}" r="{r:.2}" fill="none" stroke="#f2f2f2" stroke-width="1" stroke-dasharray="6 6"/>"##
        );
    }
    for r in [r_out, r_in] {
        let _ = write!(
            out,
            r##"<circle cx="{c}" cy="{c}" r="{r:.2}" fill="none" stroke="#ffffff" stroke-width="1.5"/>"##
        );
    }
}

/// The vehicles of `world` as SVG elements; agent `i` (vehicle `i`) filled and labelled as
/// `marks[i]` asks, where given.
fn vehicles(world: &World, g: &Geometry, marks: &[AgentMark], out: &mut String) {
    let c = world.config();
    let (l, w) = (c.vehicle_length * g.scale, c.vehicle_width * g.scale);
    for (i, v) in world.vehicles().iter().enumerate() {
        let (x, y) = world.chart_pose(i);
        let (px, py, heading) = g.screen(x, y);
        let mark = marks.get(i).filter(|_| v.kind == VehicleKind::Agent);
        let fill = if v.collided {
            "#e02020"
        } else {
            mark.and_then(|m| m.colour.as_deref())
                .unwrap_or_else(|| colour(v.kind))
        };
        let stroke = if v.intervened { "#e02020" } else { "#101010" };
        let _ = write!(
            out,
            r#"<rect x="{:.2}" y="{:.2}" width="{l:.2}" height="{w:.2}" rx="1" fill="{fill}" stroke="{stroke}" stroke-width="1" transform="translate({px:.2} {py:.2}) rotate({heading:.2})"><title>vehicle {i} ({}) lane {} v={:.2}</title></rect>"#,
            -l * 0.5,
            -w * 0.5,
            v.kind.as_str(),
            v.lane,
            v.speed
        );
        if let Some(label) = mark.and_then(|m| m.label.as_deref()) {
            // Beside the vehicle, towards the ring's centre, upright.
            let (lx, ly, _) = g.screen(x, y + c.lane_width);
            let _ = write!(
                out,
                r##"<text x="{lx:.2}" y="{:.2}" font-family="sans-serif" font-size="10" text-anchor="middle" fill="#101010" stroke="#ffffff" stroke-width="2.5" paint-order="stroke">{}</text>"##,
                ly + 3.5,
                xml_escape(label)
            );
        }
    }
}

fn caption(world: &World, step: usize, out: &mut String) {
    let vs = world.vehicles();
    let mean = vs.iter().map(|v| v.speed).sum::<f64>() / vs.len().max(1) as f64;
    let c = SIZE * 0.5;
    let _ = write!(
        out,
        r##"<text x="{c}" y="{c}" font-family="sans-serif" font-size="18" text-anchor="middle" fill="#202020">{} step {step}</text><text x="{c}" y="{:.0}" font-family="sans-serif" font-size="14" text-anchor="middle" fill="#404040">mean speed {mean:.2} m/s</text>"##,
        world.config().name,
        c + 22.0
    );
}

fn header(out: &mut String) {
    let _ = write!(
        out,
        r##"<svg xmlns="http://www.w3.org/2000/svg" width="{SIZE}" height="{SIZE}" viewBox="0 0 {SIZE} {SIZE}"><rect width="100%" height="100%" fill="#d9ead3"/>"##
    );
}

/// The key of the vehicle colours; with `marked`, the agents' colour is the harness's (a panel
/// beside the picture gives its key).
fn legend(out: &mut String, marked: bool) {
    let agent = if marked {
        "agent (colour: see the panel)"
    } else {
        "agent"
    };
    let items = [
        (agent, VehicleKind::Agent),
        ("idm human", VehicleKind::Idm),
        ("lane-changing human", VehicleKind::LaneChanger),
    ];
    for (k, (name, kind)) in items.iter().enumerate() {
        let y = 16.0 + 18.0 * k as f64;
        let _ = write!(
            out,
            r#"<rect x="8" y="{:.0}" width="14" height="8" fill="{}"/><text x="28" y="{:.0}" font-family="sans-serif" font-size="12">{name}</text>"#,
            y - 8.0,
            colour(*kind),
            y
        );
    }
}

/// One frame: the road and every vehicle of `world`, labelled `step`.
pub fn frame(world: &World, step: usize) -> String {
    frame_marked(world, step, &[])
}

/// [`frame`] with agent `i` filled and labelled as `marks[i]` asks.
pub fn frame_marked(world: &World, step: usize, marks: &[AgentMark]) -> String {
    let g = Geometry::of(world);
    let mut out = String::with_capacity(4096 + 300 * world.vehicles().len());
    header(&mut out);
    road(&g, &mut out);
    vehicles(world, &g, marks, &mut out);
    caption(world, step, &mut out);
    legend(&mut out, !marks.is_empty());
    out.push_str("</svg>\n");
    out
}

/// Add the state of `world` at `step` as the next frame of `anim` (the first frame sets the
/// header and the background: the road and the legend).
pub fn push_frame(anim: &mut SvgAnimation, world: &World, step: usize) {
    push_frame_marked(anim, world, step, &[]);
}

/// [`push_frame`] with agent `i` filled and labelled as `marks[i]` asks.
pub fn push_frame_marked(anim: &mut SvgAnimation, world: &World, step: usize, marks: &[AgentMark]) {
    let g = Geometry::of(world);
    if !anim.is_started() {
        let mut head = String::new();
        header(&mut head);
        let mut bg = String::new();
        road(&g, &mut bg);
        legend(&mut bg, !marks.is_empty());
        anim.start(head, bg);
    }
    let mut f = String::new();
    vehicles(world, &g, marks, &mut f);
    caption(world, step, &mut f);
    anim.push_frame(f);
}

/// Collects frames into one animated SVG (SMIL): each frame is shown for `frame_seconds`.
#[derive(Default)]
pub struct Animation {
    anim: SvgAnimation,
}

impl Animation {
    /// An animation with no frames yet.
    pub fn new() -> Self {
        Self::default()
    }

    /// Add the state of `world` at `step` as the next frame.
    pub fn push(&mut self, world: &World, step: usize) {
        push_frame(&mut self.anim, world, step);
    }

    /// The number of frames pushed so far.
    pub fn len(&self) -> usize {
        self.anim.len()
    }

    /// Whether no frame has been pushed yet.
    pub fn is_empty(&self) -> bool {
        self.anim.is_empty()
    }

    /// The animated SVG, looping forever.
    pub fn finish(&self, frame_seconds: f64) -> String {
        self.anim.finish(frame_seconds)
    }
}
