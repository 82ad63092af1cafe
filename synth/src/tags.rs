//! Scenario tags fired by simple rules on the ego's situation at each lidar_pc (the real
//! miners are not public; these rules only use types from the devkit list, §1.8), and the
//! miner model that decides which of the fired tags a frame's `scenario_tag` rows hold.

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

/// How long after entering a junction connector the `starting_*` turn tags keep firing, s
/// (longer than the 0.5 s sample spacing, so a turn's start can be a sample).
pub const START_HOLD_S: f64 = 2.0;

/// Tags of one frame; `since_entry_s` is the time since the ego entered its current junction
/// connector (for the "starting_*" events).
pub fn tags_for(f: &Facts, since_entry_s: Option<f64>) -> Vec<&'static str> {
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
        let entered = since_entry_s.is_some_and(|s| s < START_HOLD_S);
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

/// Tags that name what the ego is doing or waiting for (a manoeuvre or an event), as opposed
/// to the context it does it in (speed band, nearby objects, the kind of road).
const MANOEUVRES: &[&str] = &[
    "accelerating_at_traffic_light",
    "accelerating_at_traffic_light_with_lead",
    "accelerating_at_traffic_light_without_lead",
    "behind_bike",
    "behind_long_vehicle",
    "changing_lane",
    "changing_lane_to_left",
    "changing_lane_to_right",
    "changing_lane_with_lead",
    "high_lateral_acceleration",
    "starting_high_speed_turn",
    "starting_left_turn",
    "starting_low_speed_turn",
    "starting_protected_cross_turn",
    "starting_protected_noncross_turn",
    "starting_right_turn",
    "starting_straight_traffic_light_intersection_traversal",
    "stopping_at_traffic_light_with_lead",
    "stopping_at_traffic_light_without_lead",
    "stopping_with_lead",
    "waiting_for_pedestrian_to_cross",
];

/// Frames per miner slot: the primary tag rotates once per slot (0.5 s at 20 Hz, the default
/// sample spacing, so successive samples of one situation take turns among its tags).
pub const SLOT_FRAMES: usize = 10;

/// The tags a frame's `scenario_tag` rows hold, from the tags that `fired` there (the miner
/// model). The devkit gives a lidar_pc the alphabetically last of its tags as its scenario
/// type, so writing every fired tag would make `traversing_*`, `stationary_in_traffic` and
/// `near_*` shadow every turn, lane change and speed band. Instead the frame gets a primary
/// tag, rotating per [`SLOT_FRAMES`] over the fired manoeuvres (over the fired context tags
/// when no manoeuvre fired), plus every fired tag that sorts before it, so the frame keeps
/// several tags and the devkit's rule recovers the primary. `slot` is `frame / SLOT_FRAMES`.
pub fn written_tags(fired: &[&'static str], slot: usize) -> Vec<&'static str> {
    let mut all: Vec<&'static str> = fired.to_vec();
    all.sort_unstable();
    all.dedup();
    let manoeuvres: Vec<&'static str> = all
        .iter()
        .copied()
        .filter(|t| MANOEUVRES.contains(t))
        .collect();
    let tier = if manoeuvres.is_empty() {
        &all
    } else {
        &manoeuvres
    };
    let Some(&primary) = tier.get(slot % tier.len().max(1)) else {
        return all;
    };
    all.into_iter().filter(|&t| t <= primary).collect()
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
        let f = Facts {
            junction_turn: Some(Turn::Left),
            signalised: true,
            far_turn: true,
            ..base()
        };
        let t = tags_for(&f, Some(0.0));
        assert!(t.contains(&"starting_left_turn"));
        assert!(t.contains(&"starting_protected_cross_turn"));
        let held = tags_for(&f, Some(START_HOLD_S - 0.05));
        assert!(held.contains(&"starting_left_turn"));
        let again = tags_for(&f, Some(START_HOLD_S));
        assert!(!again.contains(&"starting_left_turn"));
        assert!(again.contains(&"on_intersection"));
    }

    /// The devkit's type of a frame: the alphabetically last of its tags.
    fn devkit_type(tags: &[&'static str]) -> &'static str {
        tags.iter().copied().max().unwrap()
    }

    #[test]
    fn a_turn_start_is_the_frames_type_despite_traversing_intersection() {
        let f = Facts {
            junction_turn: Some(Turn::Left),
            signalised: true,
            far_turn: true,
            v: 4.0,
            ..base()
        };
        let fired = tags_for(&f, Some(0.5));
        // written unmined, "traversing_traffic_light_intersection" would always win
        assert_eq!(devkit_type(&fired), "traversing_traffic_light_intersection");
        // mined: the three fired manoeuvres take turns, one per slot
        let types: Vec<&str> = (0..3)
            .map(|slot| devkit_type(&written_tags(&fired, slot)))
            .collect();
        assert_eq!(
            types,
            [
                "starting_left_turn",
                "starting_low_speed_turn",
                "starting_protected_cross_turn"
            ]
        );
        assert_eq!(devkit_type(&written_tags(&fired, 3)), "starting_left_turn");
        // the frame keeps the fired tags that sort before its primary
        let w = written_tags(&fired, 1);
        assert!(w.contains(&"on_intersection") && w.contains(&"starting_left_turn"));
        assert!(!w.contains(&"traversing_intersection"));
    }

    #[test]
    fn context_tags_rotate_when_no_manoeuvre_fired() {
        // fast, lane following, a fast neighbour: three context tags, no manoeuvre
        let f = Facts {
            v: 15.0,
            near_fast: 1,
            ..base()
        };
        let fired = tags_for(&f, None);
        let mut sorted = fired.clone();
        sorted.sort_unstable();
        assert_eq!(
            sorted,
            [
                "following_lane_without_lead",
                "high_magnitude_speed",
                "near_high_speed_vehicle"
            ]
        );
        let types: Vec<&str> = (0..3)
            .map(|slot| devkit_type(&written_tags(&fired, slot)))
            .collect();
        assert_eq!(types, sorted);
        assert_eq!(written_tags(&fired, 0), ["following_lane_without_lead"]);
    }
}
