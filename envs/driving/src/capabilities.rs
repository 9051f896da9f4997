//! The driving world's optional capabilities ([`eftb_api::capability`]): SVG pictures
//! ([`crate::svg`]), per-vehicle traces ([`crate::trace`]) and the authors' one-step kinematic
//! `D` for the EFT agent, reached by the harness through `Env::render`, `Env::trace` and
//! `Env::kinematic`.
//!
//! ## The kinematic `D`
//!
//! Every other vehicle moves one step kinematically ([`RoadView::advance`]:
//! `v' = clip(v + dt a, 0, v_max)`, `x' = x + dt v'`, `lane' = clip(lane + lc)`): the agents in
//! `predicted` with their predicted actions (acceleration, lane change), every other vehicle
//! (humans, agents not predicted) at constant speed in its lane. The ego stays where it is (its
//! null action). Its observation is then rebuilt from the moved vehicles with the environment's
//! own observation code ([`observation_from_neighbours`]).

use std::io;

use eftb_api::{Action, EnvError, Kinematic, Render, SvgAnimation, Trace};

use crate::env::DrivingEnv;
use crate::observation::{observation_from_neighbours, OBS_DIM};
use crate::road::RoadView;
use crate::trace::{write_world, TRACE_HEADER};

impl Render for DrivingEnv {
    fn svg_frame(&self, step: usize) -> Result<String, EnvError> {
        Ok(crate::svg::frame(
            self.world().ok_or(EnvError::NotReset)?,
            step,
        ))
    }

    fn svg_push(&self, anim: &mut SvgAnimation, step: usize) -> Result<(), EnvError> {
        crate::svg::push_frame(anim, self.world().ok_or(EnvError::NotReset)?, step);
        Ok(())
    }
}

impl Trace for DrivingEnv {
    fn trace_header(&self) -> String {
        TRACE_HEADER.to_string()
    }

    fn write_trace(&self, step: usize, out: &mut dyn io::Write) -> io::Result<()> {
        let world = self.world().ok_or_else(|| {
            io::Error::new(io::ErrorKind::InvalidInput, EnvError::NotReset.to_string())
        })?;
        write_world(out, world, step)
    }
}

impl Kinematic for DrivingEnv {
    fn imagine_kinematic(
        &self,
        me: usize,
        predicted: &[(usize, Action)],
        out: &mut [f32],
    ) -> Result<(), EnvError> {
        let world = self.world().ok_or(EnvError::NotReset)?;
        let vehicles = world.vehicles();
        if me >= self.config().agents {
            return Err(EnvError::state(
                "agent",
                format!("{me} is not an agent (0..{})", self.config().agents),
            ));
        }
        if out.len() != OBS_DIM {
            return Err(EnvError::state(
                "out",
                format!("{} values, the observation has {OBS_DIM}", out.len()),
            ));
        }
        let road = RoadView::of(self.config());
        let dt = self.config().dt;
        let ego = vehicles[me].state();
        let mut others = Vec::with_capacity(vehicles.len() - 1);
        for (j, v) in vehicles.iter().enumerate() {
            if j == me {
                continue;
            }
            let (accel, lc) = predicted
                .iter()
                .find(|(k, _)| *k == j)
                .map_or((0.0, 0), |(_, a)| {
                    (
                        a.continuous.first().copied().unwrap_or(0.0) as f64,
                        a.discrete.unwrap_or(0),
                    )
                });
            others.push(road.advance(&v.state(), accel, lc, dt));
        }
        observation_from_neighbours(&road, &ego, &others, out);
        Ok(())
    }
}
