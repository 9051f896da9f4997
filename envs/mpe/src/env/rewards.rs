//! mpe2's rewards as reward components, and the episode metrics that count the same contacts.

use super::{Kind, MpeEnv};
use crate::world::{closer_than, dist, dist2};

/// simple_spread: a landmark is occupied when an agent is within this distance of it (mpe2's
/// `benchmark_data`).
pub const OCCUPIED_DISTANCE: f64 = 0.1;

fn bound(x: f64) -> f64 {
    if x < 0.9 {
        0.0
    } else if x < 1.0 {
        (x - 0.9) * 10.0
    } else {
        (2.0 * x - 2.0).exp().min(10.0)
    }
}

impl MpeEnv {
    fn is_collision(&self, a: usize, b: usize) -> bool {
        closer_than(
            self.pos[a],
            self.pos[b],
            self.layout.agents[a].size + self.layout.agents[b].size,
        )
    }

    /// Each agent's reward components on the current state.
    pub(super) fn compute_rewards(&mut self) {
        let na = self.layout.n_agents();
        match self.cfg.kind {
            Kind::Spread => {
                // min over agents of |a - l| is the square root of the least squared distance
                // (sqrt is correctly rounded and monotone, so the value is mpe2's bit for bit):
                // one square root per landmark instead of one per (landmark, agent).
                let (agents, landmarks) = self.pos.split_at(na);
                let mut global = 0.0f64;
                for &l in landmarks {
                    let mut m2 = f64::INFINITY;
                    for &a in agents {
                        let d2 = dist2(a, l);
                        if d2 < m2 {
                            m2 = d2;
                        }
                    }
                    global -= m2.sqrt();
                }
                // Each agent's collision count: -1 per other agent it overlaps. The test is
                // symmetric (mpe2's `is_collision(j, i)` squares the same differences), so each
                // pair is measured once and counted for both.
                let sizes = &self.layout.agents;
                let mut touching = 0u64;
                for i in 0..na {
                    self.components[2 * i] = global as f32;
                    self.components[2 * i + 1] = 0.0;
                }
                for i in 0..na {
                    for j in i + 1..na {
                        if closer_than(agents[j], agents[i], sizes[j].size + sizes[i].size) {
                            self.components[2 * i + 1] -= 1.0;
                            self.components[2 * j + 1] -= 1.0;
                            touching += 1;
                        }
                    }
                }
                self.contacts += touching;
            }
            Kind::Adversary => {
                let goal = self.pos[na + self.goal];
                let mut adv = 0.0f64;
                for a in 0..self.n_adversaries {
                    adv += dist(self.pos[a], goal);
                }
                let mut good = f64::INFINITY;
                for a in self.n_adversaries..na {
                    let d = dist(self.pos[a], goal);
                    if d < good {
                        good = d;
                    }
                }
                for i in 0..na {
                    self.components[2 * i] = (-good) as f32;
                    self.components[2 * i + 1] = adv as f32;
                }
            }
            Kind::Tag => {
                let nadv = self.n_adversaries;
                let mut pairs = 0usize;
                for g in nadv..na {
                    for a in 0..nadv {
                        if self.is_collision(g, a) {
                            pairs += 1;
                        }
                    }
                }
                self.contacts += pairs as u64;
                for i in 0..na {
                    let tag = if i < nadv {
                        10.0 * pairs as f64
                    } else {
                        let mut rew = 0.0f64;
                        for a in 0..nadv {
                            if self.is_collision(a, i) {
                                rew -= 10.0;
                            }
                        }
                        rew
                    };
                    let p = self.pos[i];
                    let boundary = -bound(p[0].abs()) - bound(p[1].abs());
                    self.components[2 * i] = tag as f32;
                    self.components[2 * i + 1] = boundary as f32;
                }
            }
        }
    }

    /// The episode metrics: simple_spread `collisions` (colliding agent pairs, summed over the
    /// steps taken) and `occupied_landmarks` (landmarks with an agent within
    /// [`OCCUPIED_DISTANCE`] now); simple_tag `tags` (touching (adversary, good agent) pairs,
    /// summed over the steps taken: the count behind the +10 / -10 rewards); simple_adversary
    /// none.
    pub fn metrics(&self) -> Vec<(String, f64)> {
        match self.cfg.kind {
            Kind::Spread => {
                let na = self.layout.n_agents();
                let occupied = if self.ready {
                    self.pos[na..]
                        .iter()
                        .filter(|&&l| (0..na).any(|a| dist(self.pos[a], l) < OCCUPIED_DISTANCE))
                        .count()
                } else {
                    0
                };
                vec![
                    ("collisions".into(), self.contacts as f64),
                    ("occupied_landmarks".into(), occupied as f64),
                ]
            }
            Kind::Tag => vec![("tags".into(), self.contacts as f64)],
            Kind::Adversary => Vec::new(),
        }
    }
}
