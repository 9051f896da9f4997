//! Per-step, per-vehicle trace rows (`eftb rollout ... --trace FILE.csv`).

use std::io::{self, Write};

use crate::world::{VehicleKind, World};

/// The trace's header, exactly.
pub const TRACE_HEADER: &str =
    "step,vehicle,kind,lane,position,speed,accel,lane_change,safety_intervention,collision";

/// One vehicle at one step.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TraceRow {
    /// Steps taken in the episode when the row was written (0: right after reset).
    pub step: usize,
    /// Vehicle index: agents first, then IDM humans, then lane-changing humans.
    pub vehicle: usize,
    /// Written as `agent`, `idm` or `lc`.
    pub kind: VehicleKind,
    /// Lane index (0 = outermost); during a lane change already the target lane.
    pub lane: usize,
    /// Arc length along the ring (m).
    pub position: f64,
    /// Speed after the last step (m/s), written with 4 decimals.
    pub speed: f64,
    /// Acceleration applied on the last step (m/s^2).
    pub accel: f64,
    /// Lane change started on the last step (-1, 0, 1).
    pub lane_change: i32,
    /// Whether the safety layer capped the speed on the last step (written `0` / `1`).
    pub safety_intervention: bool,
    /// Whether the vehicle touched another on the last step (written `0` / `1`).
    pub collision: bool,
}

/// Rows for every vehicle of `world`, labelled `step`.
pub fn trace_rows(world: &World, step: usize) -> impl Iterator<Item = TraceRow> + '_ {
    world
        .vehicles()
        .iter()
        .enumerate()
        .map(move |(i, v)| TraceRow {
            step,
            vehicle: i,
            kind: v.kind,
            lane: v.lane,
            position: v.position,
            speed: v.speed,
            accel: v.accel,
            lane_change: v.lane_change,
            safety_intervention: v.intervened,
            collision: v.collided,
        })
}

/// Write one row as a CSV line (the columns of [`TRACE_HEADER`]).
pub fn write_row<W: Write + ?Sized>(out: &mut W, r: &TraceRow) -> io::Result<()> {
    writeln!(
        out,
        "{},{},{},{},{:.4},{:.4},{:.4},{},{},{}",
        r.step,
        r.vehicle,
        r.kind.as_str(),
        r.lane,
        r.position,
        r.speed,
        r.accel,
        r.lane_change,
        u8::from(r.safety_intervention),
        u8::from(r.collision)
    )
}

/// Every vehicle of `world` at `step`, one CSV line each.
pub fn write_world<W: Write + ?Sized>(out: &mut W, world: &World, step: usize) -> io::Result<()> {
    for r in trace_rows(world, step) {
        write_row(out, &r)?;
    }
    Ok(())
}

/// Writes trace rows as CSV under [`TRACE_HEADER`].
pub struct TraceWriter<W: Write> {
    out: W,
}

impl<W: Write> TraceWriter<W> {
    /// Start a trace (writes the header).
    pub fn new(mut out: W) -> io::Result<Self> {
        writeln!(out, "{TRACE_HEADER}")?;
        Ok(Self { out })
    }

    /// One row as a CSV line (see [`write_row`]).
    pub fn write_row(&mut self, r: &TraceRow) -> io::Result<()> {
        write_row(&mut self.out, r)
    }

    /// One row per vehicle of `world` at `step`.
    pub fn write_world(&mut self, world: &World, step: usize) -> io::Result<()> {
        write_world(&mut self.out, world, step)
    }

    /// Flush and hand back the writer (a buffered file's write errors surface here).
    pub fn finish(mut self) -> io::Result<W> {
        self.out.flush()?;
        Ok(self.out)
    }
}
