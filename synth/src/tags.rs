//! Scenario tags fired by simple rules on the ego's situation at each lidar_pc (the real
//! miners are not public; these rules only use types from the devkit list, §1.8).

use carp_ingest::log::Category;

use crate::world::{Light, Turn};

/// The vehicle ahead of the ego on its path.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LeadFact {
    /// Bumper gap, m.
    pub gap: f64,
    /// Its speed.
    pub v: f64,
    /// Its category.
    pub cat: Category,
    /// Its length.
    pub length: f64,
}

/// What the rules look at for one frame.
#[derive(Debug, Clone, PartialEq)]
pub struct Facts {
    /// Ego speed, m/s.
    pub v: f64,
    /// Ego longitudinal acceleration.
    pub a: f64,
    /// Lateral acceleration from the linked pose.
    pub lat_acc: f64,
    /// During a lane change: Some(true) when moving left.
    pub lane_change_left: Option<bool>,
    /// Turn class while on a junction connector.
    pub junction_turn: Option<Turn>,
    /// The current connector is signalised.
    pub signalised: bool,
    /// The current junction turn crosses oncoming traffic.
    pub far_turn: bool,
    /// Vehicle ahead.
    pub lead: Option<LeadFact>,
    /// Light of the next connector and distance to the stop line.
    pub light_ahead: Option<(Light, f64)>,
    /// Vehicles within 30 m.
    pub near_vehicles: usize,
    /// Long vehicles within 20 m.
    pub near_long: usize,
    /// Vehicles faster than 15 m/s within 30 m.
    pub near_fast: usize,
    /// Bicycles within 20 m.
    pub near_bikes: usize,
    /// Pedestrians within 20 m.
    pub near_peds: usize,
    /// Pedestrians on a crosswalk within 25 m.
    pub peds_on_crosswalk: usize,
    /// Traffic cones within 20 m.
    pub near_cones: usize,
    /// Barriers within 20 m.
    pub near_barriers: usize,
    /// Construction signs within 20 m.
    pub near_czone: usize,
    /// Ego centre on a crosswalk.
    pub ego_on_crosswalk: bool,
    /// fid of the element under the ego.
    pub elem_fid: i64,
}

/// Tags of one frame; `prev` is the previous frame's facts (for "starting_*" events).
pub fn tags_for(f: &Facts, prev: Option<&Facts>) -> Vec<&'static str> {
    let mut t = vec![];
    let stopped = f.v < 0.2;
    let lead_close = |r: f64| f.lead.is_some_and(|l| l.gap < r);
    let red_within = |r: f64| {
        f.light_ahead
            .is_some_and(|(l, d)| l != Light::Green && d < r)
    };
    if stopped {
        t.push("stationary");
        if f.near_vehicles >= 5 {
            t.push("stationary_in_traffic");
        }
        if red_within(30.0) {
            t.push(if lead_close(12.0) {
                "stationary_at_traffic_light_with_lead"
            } else {
                "stationary_at_traffic_light_without_lead"
            });
            if f.peds_on_crosswalk > 0 {
                t.push("waiting_for_pedestrian_to_cross");
            }
        }
    } else {
        if f.a < -0.8 && red_within(60.0) {
            t.push(if lead_close(30.0) {
                "stopping_at_traffic_light_with_lead"
            } else {
                "stopping_at_traffic_light_without_lead"
            });
        }
        if f.a < -0.8 && lead_close(25.0) {
            t.push("stopping_with_lead");
        }
        let at_light = f
            .light_ahead
            .is_some_and(|(l, d)| l == Light::Green && d < 30.0)
            || (f.signalised && f.junction_turn.is_some());
        if f.a > 0.5 && f.v < 6.0 && at_light {
            t.push("accelerating_at_traffic_light");
            t.push(if lead_close(20.0) {
                "accelerating_at_traffic_light_with_lead"
            } else {
                "accelerating_at_traffic_light_without_lead"
            });
        }
    }
    if let Some(turn) = f.junction_turn {
        t.push("on_intersection");
        t.push("traversing_intersection");
        if f.signalised {
            t.push("on_traffic_light_intersection");
            t.push("traversing_traffic_light_intersection");
        }
        let entered = prev.is_some_and(|p| p.junction_turn.is_none());
        if entered {
            match turn {
                Turn::Left => t.push("starting_left_turn"),
                Turn::Right => t.push("starting_right_turn"),
                Turn::Straight if f.signalised => {
                    t.push("starting_straight_traffic_light_intersection_traversal")
                }
                Turn::Straight => {}
            }
            if turn != Turn::Straight {
                t.push(if f.far_turn {
                    "starting_protected_cross_turn"
                } else {
                    "starting_protected_noncross_turn"
                });
                t.push(if f.v > 6.0 {
                    "starting_high_speed_turn"
                } else {
                    "starting_low_speed_turn"
                });
            }
        }
    }
    if let Some(left) = f.lane_change_left {
        t.push("changing_lane");
        t.push(if left {
            "changing_lane_to_left"
        } else {
            "changing_lane_to_right"
        });
        if lead_close(30.0) {
            t.push("changing_lane_with_lead");
        }
    } else if f.junction_turn.is_none() && f.v > 2.0 {
        match f.lead {
            Some(l) if l.gap < 30.0 => {
                t.push("following_lane_with_lead");
                if l.v < 0.6 * f.v.max(1.0) || l.v < 4.0 {
                    t.push("following_lane_with_slow_lead");
                }
            }
            Some(l) if l.gap < 50.0 => {}
            _ => t.push("following_lane_without_lead"),
        }
    }
    if let Some(l) = f.lead {
        if l.length > 8.0 && l.gap < 25.0 {
            t.push("behind_long_vehicle");
        }
        if l.cat == Category::Bicycle && l.gap < 20.0 {
            t.push("behind_bike");
        }
    }
    if f.v >= 14.0 {
        t.push("high_magnitude_speed");
    } else if f.v >= 5.5 {
        t.push("medium_magnitude_speed");
    } else if f.v > 0.3 && f.v < 2.5 {
        t.push("low_magnitude_speed");
    }
    if f.lat_acc.abs() > 1.8 {
        t.push("high_lateral_acceleration");
    }
    if f.light_ahead.is_some_and(|(_, d)| d < 6.0) {
        t.push("on_stopline_traffic_light");
    }
    if f.near_vehicles >= 6 {
        t.push("near_multiple_vehicles");
    }
    if f.near_long > 0 {
        t.push("near_long_vehicle");
    }
    if f.near_fast > 0 {
        t.push("near_high_speed_vehicle");
    }
    if f.near_bikes >= 2 {
        t.push("near_multiple_bikes");
    }
    if f.near_peds >= 3 {
        t.push("near_multiple_pedestrians");
    }
    if f.peds_on_crosswalk > 0 {
        t.push("near_pedestrian_on_crosswalk");
        if f.ego_on_crosswalk {
            t.push("near_pedestrian_on_crosswalk_with_ego");
        }
    }
    if f.ego_on_crosswalk {
        t.push("traversing_crosswalk");
    }
    if f.near_cones > 0 {
        t.push("near_trafficcone_on_driveable");
    }
    if f.near_barriers > 0 {
        t.push("near_barrier_on_driveable");
    }
    if f.near_czone > 0 {
        t.push("near_construction_zone_sign");
    }
    t
}

#[cfg(test)]
mod tests {
    use super::*;

    fn base() -> Facts {
        Facts {
            v: 10.0,
            a: 0.0,
            lat_acc: 0.0,
            lane_change_left: None,
            junction_turn: None,
            signalised: false,
            far_turn: false,
            lead: None,
            light_ahead: None,
            near_vehicles: 0,
            near_long: 0,
            near_fast: 0,
            near_bikes: 0,
            near_peds: 0,
            peds_on_crosswalk: 0,
            near_cones: 0,
            near_barriers: 0,
            near_czone: 0,
            ego_on_crosswalk: false,
            elem_fid: 1,
        }
    }

    #[test]
    fn stationary_at_red_without_lead() {
        let f = Facts {
            v: 0.0,
            light_ahead: Some((Light::Red, 3.0)),
            ..base()
        };
        let t = tags_for(&f, None);
        assert!(t.contains(&"stationary"));
        assert!(t.contains(&"stationary_at_traffic_light_without_lead"));
        assert!(t.contains(&"on_stopline_traffic_light"));
        assert!(!t.contains(&"following_lane_without_lead"));
    }

    #[test]
    fn left_turn_fires_once_on_entry() {
        let prev = base();
        let f = Facts {
            junction_turn: Some(Turn::Left),
            signalised: true,
            far_turn: true,
            ..base()
        };
        let t = tags_for(&f, Some(&prev));
        assert!(t.contains(&"starting_left_turn"));
        assert!(t.contains(&"starting_protected_cross_turn"));
        let again = tags_for(&f, Some(&f));
        assert!(!again.contains(&"starting_left_turn"));
        assert!(again.contains(&"on_intersection"));
    }
}
