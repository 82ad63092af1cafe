//! Pedestrians: crossers that wait at a junction corner, cross on the crosswalk during the
//! pedestrian scramble and stroll along the sidewalk; strollers walking sidewalks to and fro.

use crate::geom::{P, Polyline};
use crate::rng::Rng;
use crate::world::{Junction, WALK_S};

/// What a crosser is doing.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum CrossState {
    /// Waiting at the kerb for the walk phase.
    Waiting,
    /// On the crosswalk, metres done.
    Crossing(f64),
    /// On the sidewalk: signed distance walked outward, and whether returning.
    Strolling(f64, f64, bool),
}

/// One pedestrian.
#[derive(Debug, Clone)]
pub enum Ped {
    /// Crosses at junction `j`, crossing `k`.
    Crosser {
        /// Junction index.
        j: usize,
        /// Crossing index.
        k: usize,
        /// At the `from` end (false) or the `to` end (true).
        side: bool,
        /// State.
        state: CrossState,
        /// Walking speed.
        speed: f64,
        /// Kerb-side jitter so waiting pedestrians do not stack.
        jitter: [f64; 2],
        /// Own random stream.
        rng: Rng,
    },
    /// Walks a sidewalk polyline back and forth.
    Stroller {
        /// Sidewalk index.
        walk: usize,
        /// Arc length.
        s: f64,
        /// Signed speed.
        v: f64,
    },
}

impl Ped {
    /// Advances by `dt` at time `t`.
    pub fn step(&mut self, junctions: &[Junction], sidewalks: &[Polyline], t: f64, dt: f64) {
        match self {
            Ped::Crosser {
                j,
                k,
                side,
                state,
                speed,
                rng,
                ..
            } => {
                let (a, b, _) = junctions[*j].crossings[*k];
                let len = crate::geom::dist(a, b);
                *state = match *state {
                    CrossState::Waiting => match junctions[*j].walk_elapsed(t) {
                        Some(e) if e < 1.0 => {
                            *speed = (len / (WALK_S - 2.0)).max(1.2) + rng.range(0.0, 0.2);
                            CrossState::Crossing(0.0)
                        }
                        _ => CrossState::Waiting,
                    },
                    CrossState::Crossing(x) => {
                        let x = x + *speed * dt;
                        if x >= len {
                            *side = !*side;
                            CrossState::Strolling(0.0, rng.range(4.0, 25.0), false)
                        } else {
                            CrossState::Crossing(x)
                        }
                    }
                    CrossState::Strolling(x, far, back) => {
                        let step = 1.3 * dt;
                        if !back {
                            if x + step >= far {
                                CrossState::Strolling(far, far, true)
                            } else {
                                CrossState::Strolling(x + step, far, false)
                            }
                        } else if x - step <= 0.0 {
                            CrossState::Waiting
                        } else {
                            CrossState::Strolling(x - step, far, true)
                        }
                    }
                };
            }
            Ped::Stroller { walk, s, v } => {
                let len = sidewalks[*walk].len();
                *s += *v * dt;
                if *s > len || *s < 0.0 {
                    *v = -*v;
                    *s = s.clamp(0.0, len);
                }
            }
        }
    }

    /// Position, heading, speed.
    pub fn pose(&self, junctions: &[Junction], sidewalks: &[Polyline]) -> (P, f64, f64) {
        match self {
            Ped::Crosser {
                j,
                k,
                side,
                state,
                speed,
                jitter,
                ..
            } => {
                let (a, b, u) = junctions[*j].crossings[*k];
                let (from, to) = if *side { (b, a) } else { (a, b) };
                let h_cross = (to[1] - from[1]).atan2(to[0] - from[0]);
                match *state {
                    CrossState::Waiting => {
                        ([from[0] + jitter[0], from[1] + jitter[1]], h_cross, 0.0)
                    }
                    CrossState::Crossing(x) => (
                        [from[0] + x * h_cross.cos(), from[1] + x * h_cross.sin()],
                        h_cross,
                        *speed,
                    ),
                    CrossState::Strolling(x, _, back) => {
                        let h = u[1].atan2(u[0]);
                        let p = [
                            from[0] + x * u[0] + jitter[0],
                            from[1] + x * u[1] + jitter[1],
                        ];
                        (p, if back { h + std::f64::consts::PI } else { h }, 1.3)
                    }
                }
            }
            Ped::Stroller { walk, s, v } => {
                let (p, h) = sidewalks[*walk].at(*s);
                (
                    p,
                    if *v < 0.0 {
                        h + std::f64::consts::PI
                    } else {
                        h
                    },
                    v.abs(),
                )
            }
        }
    }

    /// True while on a crosswalk.
    pub fn on_crosswalk(&self) -> bool {
        matches!(
            self,
            Ped::Crosser {
                state: CrossState::Crossing(_),
                ..
            }
        )
    }
}
