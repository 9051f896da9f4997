//! [`ScenarioConfig::validate`]: every field checked, by group (the road and vehicles, the
//! target speeds, the ranges and spacing, the character and discount, the model constants, the
//! room on the road); each error names the field and the allowed range.

use eftb_api::EnvError;

use super::{bad, RewardForm, ScenarioConfig};

fn finite_in(name: &str, v: f64, lo: f64, hi: f64) -> Result<(), EnvError> {
    if v.is_finite() && v >= lo && v <= hi {
        Ok(())
    } else {
        Err(bad(name, v, &format!("a finite number in [{lo}, {hi}]")))
    }
}

impl ScenarioConfig {
    /// Check every field; the error names the field and the allowed range.
    pub fn validate(&self) -> Result<(), EnvError> {
        self.check_road_and_vehicles()?;
        self.check_target_speed_values()?;
        self.check_ranges_and_spacing()?;
        self.check_character_and_gamma()?;
        self.check_model_constants()?;
        self.check_room()?;
        Ok(())
    }

    /// The road (lanes, length, lane width, speed limit), the step and episode lengths, the
    /// vehicle size, the agents' target speeds and the acceleration bounds.
    fn check_road_and_vehicles(&self) -> Result<(), EnvError> {
        if !(1..=16).contains(&self.lanes) {
            return Err(bad("lanes", self.lanes, "an integer in 1..=16"));
        }
        finite_in("length", self.length, 20.0, 100_000.0)?;
        finite_in("lane_width", self.lane_width, 1.0, 10.0)?;
        finite_in("speed_limit", self.speed_limit, 0.1, 100.0)?;
        finite_in("dt", self.dt, 0.001, 1.0)?;
        if !(1..=10_000_000).contains(&self.horizon) {
            return Err(bad("horizon", self.horizon, "an integer in 1..=10000000"));
        }
        if self.warmup_steps > 1_000_000 {
            return Err(bad(
                "warmup_steps",
                self.warmup_steps,
                "an integer in 0..=1000000",
            ));
        }
        finite_in("vehicle_length", self.vehicle_length, 0.5, 30.0)?;
        finite_in("vehicle_width", self.vehicle_width, 0.1, 10.0)?;
        if self.vehicle_width >= self.lane_width {
            return Err(bad(
                "vehicle_width",
                self.vehicle_width,
                &format!("less than lane_width ({})", self.lane_width),
            ));
        }
        finite_in("target_speed", self.target_speed, 0.01, self.speed_limit)?;
        if !self.target_speeds.is_empty() && self.target_speeds.len() != self.agents {
            return Err(bad(
                "target_speeds",
                format!("{} values", self.target_speeds.len()),
                &format!("empty or exactly one value per agent ({})", self.agents),
            ));
        }
        for &v in &self.target_speeds {
            finite_in("target_speeds", v, 0.01, self.speed_limit)?;
        }
        finite_in("a_min", self.a_min, -50.0, -0.01)?;
        finite_in("a_max", self.a_max, 0.01, 50.0)?;
        if let Some(a) = self.agent_a_min {
            finite_in("agent_a_min", a, -50.0, -0.01)?;
        }
        if let Some(a) = self.agent_a_max {
            finite_in("agent_a_max", a, 0.01, 50.0)?;
        }
        Ok(())
    }

    /// `target_speed_values` against the reward form: empty for `paper`; for `eftm` 1 to 16
    /// distinct values in `(0, speed_limit]`.
    fn check_target_speed_values(&self) -> Result<(), EnvError> {
        match self.reward_form {
            RewardForm::Paper => {
                if !self.target_speed_values.is_empty() {
                    return Err(bad(
                        "target_speed_values",
                        format!("{:?}", self.target_speed_values),
                        "empty unless reward_form = \"eftm\" (the paper's form takes v* from \
                         target_speed / target_speeds)",
                    ));
                }
            }
            RewardForm::Eftm => {
                let vs = &self.target_speed_values;
                if vs.is_empty() || vs.len() > 16 {
                    return Err(bad(
                        "target_speed_values",
                        format!("{} values", vs.len()),
                        "1 to 16 target speeds v* (m/s) with reward_form = \"eftm\"",
                    ));
                }
                for (k, &v) in vs.iter().enumerate() {
                    if !(v.is_finite() && v > 0.0 && v <= self.speed_limit) {
                        return Err(bad(
                            &format!("target_speed_values[{k}]"),
                            v,
                            &format!("a v* in (0, speed_limit] = (0, {}]", self.speed_limit),
                        ));
                    }
                    if vs[..k].contains(&v) {
                        return Err(bad(
                            &format!("target_speed_values[{k}]"),
                            v,
                            "distinct values (each is one R1 component)",
                        ));
                    }
                }
            }
        }
        Ok(())
    }

    /// The humans' `v0` lists, the `eftm` `R3` scale, `character_ranges`, the lane-change time,
    /// the spacing and initial speed, the safety gap and the sensing range.
    fn check_ranges_and_spacing(&self) -> Result<(), EnvError> {
        for (name, list) in [
            ("idm.v0_values", &self.idm.v0_values),
            ("idm.lc_v0_values", &self.idm.lc_v0_values),
        ] {
            for (k, &v) in list.iter().enumerate() {
                finite_in(&format!("{name}[{k}]"), v, 0.01, 1000.0)?;
            }
        }
        finite_in("reward.eftm_r3_scale", self.reward.eftm_r3_scale, 0.0, 1e6)?;
        if !self.character_ranges.is_empty() {
            if self.character_ranges.len() != 3 {
                return Err(bad(
                    "character_ranges",
                    format!("{} ranges", self.character_ranges.len()),
                    "empty or three [low, high] ranges: c1 (every R1 weight), c2, c3",
                ));
            }
            for (k, [lo, hi]) in self.character_ranges.iter().enumerate() {
                if !(lo.is_finite() && hi.is_finite() && lo <= hi) {
                    return Err(bad(
                        &format!("character_ranges[{k}]"),
                        format!("[{lo}, {hi}]"),
                        "finite low <= high",
                    ));
                }
            }
        }
        finite_in("lane_change_time", self.lane_change_time, 0.0, 60.0)?;
        finite_in("min_spacing", self.min_spacing, 0.0, 1000.0)?;
        finite_in("initial_speed", self.initial_speed, 0.0, self.speed_limit)?;
        finite_in("safety_gap", self.safety_gap, 0.0, 100.0)?;
        if self.min_spacing < self.safety_gap {
            return Err(bad(
                "min_spacing",
                self.min_spacing,
                &format!("at least safety_gap ({})", self.safety_gap),
            ));
        }
        if let Some(r) = self.sensing_range {
            finite_in("sensing_range", r, 0.0, 1e9)?;
        }
        Ok(())
    }

    /// `default_character` (one finite weight per reward component) and `gamma` in `(0, 1]`.
    fn check_character_and_gamma(&self) -> Result<(), EnvError> {
        let k = self.n_components();
        if self.default_character.len() != k
            || self.default_character.iter().any(|c| !c.is_finite())
        {
            return Err(bad(
                "default_character",
                format!("{:?}", self.default_character),
                &format!(
                    "{k} finite numbers, one per reward component ({})",
                    self.component_names().join(", ")
                ),
            ));
        }
        if !(self.gamma > 0.0 && self.gamma <= 1.0) {
            return Err(bad("gamma", self.gamma, "a number in (0, 1]"));
        }
        Ok(())
    }

    /// The constants of the reward terms, IDM and MOBIL.
    fn check_model_constants(&self) -> Result<(), EnvError> {
        let r = &self.reward;
        finite_in("reward.t_star", r.t_star, 0.0, 100.0)?;
        finite_in("reward.a", r.a, 1e-6, 100.0)?;
        finite_in("reward.b", r.b, 1e-6, 100.0)?;
        finite_in("reward.s0", r.s0, 0.0, 100.0)?;
        finite_in("reward.r2_floor", r.r2_floor, -1e6, 0.0)?;
        finite_in("reward.r_fail", r.r_fail, -1e6, 1e6)?;
        let h = &self.idm;
        finite_in("idm.v0_min", h.v0_min, 0.01, 1000.0)?;
        finite_in("idm.v0_max", h.v0_max, h.v0_min, 1000.0)?;
        finite_in("idm.time_headway", h.time_headway, 0.0, 100.0)?;
        finite_in("idm.accel", h.accel, 1e-3, 100.0)?;
        finite_in("idm.decel", h.decel, 1e-3, 100.0)?;
        finite_in("idm.delta", h.delta, 0.1, 100.0)?;
        finite_in("idm.s0", h.s0, 0.0, 100.0)?;
        finite_in("idm.noise", h.noise, 0.0, 100.0)?;
        let m = &self.mobil;
        finite_in("mobil.politeness", m.politeness, 0.0, 10.0)?;
        finite_in("mobil.threshold", m.threshold, 0.0, 100.0)?;
        finite_in("mobil.b_safe", m.b_safe, 0.0, 100.0)?;
        finite_in("mobil.cooldown", m.cooldown, 0.0, 1000.0)?;
        Ok(())
    }

    /// Room on the ring: every lane's share of the vehicles fits with `min_spacing` between them.
    fn check_room(&self) -> Result<(), EnvError> {
        let per_lane = self.n_vehicles().div_ceil(self.lanes);
        let need = per_lane as f64 * (self.vehicle_length + self.min_spacing);
        if need > self.length {
            return Err(bad(
                "length",
                self.length,
                &format!(
                    "room for {} vehicles per lane needs at least {need} m (vehicle_length + \
                     min_spacing each); lengthen the ring or use fewer vehicles",
                    per_lane
                ),
            ));
        }
        Ok(())
    }
}
