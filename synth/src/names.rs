//! Fixed nuPlan names: the four map locations (with UTM zone, map version, city label and a
//! real anchor coordinate), the 75 scenario tag types, log-name formatting.

use carp_ingest::proj::UtmZone;

/// One of the four nuPlan map locations.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Location {
    /// Map location name (`log.map_version`).
    pub name: &'static str,
    /// Map version folder.
    pub version: &'static str,
    /// City label (`log.location`).
    pub city: &'static str,
    /// EPSG of the projected CRS (nuplan-format §2.2).
    pub epsg: u32,
    /// Anchor longitude of the synthetic map centre, degrees.
    pub lon: f64,
    /// Anchor latitude, degrees.
    pub lat: f64,
    /// Typical ground elevation for ego_pose.z, metres.
    pub elevation: f64,
    /// True where traffic drives on the left (Singapore).
    pub left_hand: bool,
}

impl Location {
    /// The UTM zone of this location.
    pub fn zone(&self) -> UtmZone {
        UtmZone::from_epsg(self.epsg).unwrap_or(UtmZone {
            zone: 11,
            north: true,
        })
    }
}

/// The four locations. Anchors: Las Vegas strip (≈ 664 509 E, 3 998 007 N in 11N), Boston
/// Seaport, Pittsburgh Hazelwood, Singapore one-north.
pub const LOCATIONS: [Location; 4] = [
    Location {
        name: "us-nv-las-vegas-strip",
        version: "9.15.1915",
        city: "las_vegas",
        epsg: 32611,
        lon: -115.1722,
        lat: 36.1128,
        elevation: 610.0,
        left_hand: false,
    },
    Location {
        name: "us-ma-boston",
        version: "9.12.1817",
        city: "boston",
        epsg: 32619,
        lon: -71.0450,
        lat: 42.3460,
        elevation: 5.0,
        left_hand: false,
    },
    Location {
        name: "us-pa-pittsburgh-hazelwood",
        version: "9.17.1937",
        city: "pittsburgh",
        epsg: 32617,
        lon: -79.9450,
        lat: 40.4070,
        elevation: 230.0,
        left_hand: false,
    },
    Location {
        name: "sg-one-north",
        version: "9.17.1964",
        city: "singapore",
        epsg: 32648,
        lon: 103.7870,
        lat: 1.2990,
        elevation: 20.0,
        left_hand: true,
    },
];

/// Looks a location up by its map name.
pub fn location(name: &str) -> Option<Location> {
    LOCATIONS.iter().copied().find(|l| l.name == name)
}

/// The scenario types of the devkit's scenario mapping as listed in nuplan-format §1.8.
/// (The doc says "75 types" but names 73; this is the named list, verbatim.)
pub const SCENARIO_TYPES: &[&str] = &[
    "accelerating_at_crosswalk",
    "accelerating_at_stop_sign",
    "accelerating_at_stop_sign_no_crosswalk",
    "accelerating_at_traffic_light",
    "accelerating_at_traffic_light_with_lead",
    "accelerating_at_traffic_light_without_lead",
    "behind_bike",
    "behind_long_vehicle",
    "behind_pedestrian_on_driveable",
    "behind_pedestrian_on_pickup_dropoff",
    "changing_lane",
    "changing_lane_to_left",
    "changing_lane_to_right",
    "changing_lane_with_lead",
    "changing_lane_with_trail",
    "crossed_by_bike",
    "crossed_by_vehicle",
    "following_lane_with_lead",
    "following_lane_with_slow_lead",
    "following_lane_without_lead",
    "high_lateral_acceleration",
    "high_magnitude_jerk",
    "high_magnitude_speed",
    "low_magnitude_speed",
    "medium_magnitude_speed",
    "near_barrier_on_driveable",
    "near_construction_zone_sign",
    "near_high_speed_vehicle",
    "near_long_vehicle",
    "near_multiple_bikes",
    "near_multiple_pedestrians",
    "near_multiple_vehicles",
    "near_pedestrian_at_pickup_dropoff",
    "near_pedestrian_on_crosswalk",
    "near_pedestrian_on_crosswalk_with_ego",
    "near_trafficcone_on_driveable",
    "on_all_way_stop_intersection",
    "on_carpark",
    "on_intersection",
    "on_pickup_dropoff",
    "on_stopline_crosswalk",
    "on_stopline_stop_sign",
    "on_stopline_traffic_light",
    "on_traffic_light_intersection",
    "starting_high_speed_turn",
    "starting_left_turn",
    "starting_low_speed_turn",
    "starting_protected_cross_turn",
    "starting_protected_noncross_turn",
    "starting_right_turn",
    "starting_straight_stop_sign_intersection_traversal",
    "starting_straight_traffic_light_intersection_traversal",
    "starting_u_turn",
    "starting_unprotected_cross_turn",
    "starting_unprotected_noncross_turn",
    "stationary",
    "stationary_at_crosswalk",
    "stationary_at_traffic_light_with_lead",
    "stationary_at_traffic_light_without_lead",
    "stationary_in_traffic",
    "stopping_at_crosswalk",
    "stopping_at_stop_sign_no_crosswalk",
    "stopping_at_stop_sign_with_lead",
    "stopping_at_stop_sign_without_lead",
    "stopping_at_traffic_light_with_lead",
    "stopping_at_traffic_light_without_lead",
    "stopping_with_lead",
    "traversing_crosswalk",
    "traversing_intersection",
    "traversing_narrow_lane",
    "traversing_pickup_dropoff",
    "traversing_traffic_light_intersection",
    "waiting_for_pedestrian_to_cross",
];

/// Days since 1970-01-01 of a proleptic Gregorian date (Hinnant's `days_from_civil`).
pub fn days_from_civil(y: i64, m: i64, d: i64) -> i64 {
    let y = if m <= 2 { y - 1 } else { y };
    let era = if y >= 0 { y } else { y - 399 } / 400;
    let yoe = y - era * 400;
    let mp = (m + 9) % 12;
    let doy = (153 * mp + 2) / 5 + d - 1;
    let doe = yoe * 365 + yoe / 4 - yoe / 100 + doy;
    era * 146_097 + doe - 719_468
}

/// A log's calendar start (UTC) and naming pieces.
#[derive(Debug, Clone, PartialEq)]
pub struct LogClock {
    /// Year, month, day, hour, minute, second.
    pub ymdhms: [i64; 6],
    /// Vehicle id, e.g. `veh-35`.
    pub vehicle: String,
    /// First segment number of the name.
    pub seg_start: u32,
    /// Second segment number of the name.
    pub seg_end: u32,
}

impl LogClock {
    /// nuPlan-style log name, e.g. `2021.05.12.22.00.38_veh-35_01008_01518`.
    pub fn log_name(&self) -> String {
        let [y, mo, d, h, mi, s] = self.ymdhms;
        format!(
            "{y:04}.{mo:02}.{d:02}.{h:02}.{mi:02}.{s:02}_{}_{:05}_{:05}",
            self.vehicle, self.seg_start, self.seg_end
        )
    }

    /// `log.date`, `YYYY-MM-DD`.
    pub fn date(&self) -> String {
        let [y, mo, d, ..] = self.ymdhms;
        format!("{y:04}-{mo:02}-{d:02}")
    }

    /// Start as Unix microseconds.
    pub fn unix_us(&self) -> i64 {
        let [y, mo, d, h, mi, s] = self.ymdhms;
        ((days_from_civil(y, mo, d) * 86_400) + h * 3600 + mi * 60 + s) * 1_000_000
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn unix_time_of_a_known_date() {
        // date -u -d '2021-05-12 22:00:38' +%s  ->  1620856838
        let c = LogClock {
            ymdhms: [2021, 5, 12, 22, 0, 38],
            vehicle: "veh-35".into(),
            seg_start: 1008,
            seg_end: 1518,
        };
        assert_eq!(c.unix_us(), 1_620_856_838_000_000);
        assert_eq!(c.log_name(), "2021.05.12.22.00.38_veh-35_01008_01518");
        assert_eq!(c.date(), "2021-05-12");
    }

    #[test]
    fn tag_list_is_sorted_and_unique() {
        let mut v = SCENARIO_TYPES.to_vec();
        v.sort();
        v.dedup();
        // 73 names are written out in nuplan-format §1.8 (checked by a script against the doc).
        assert_eq!(v.len(), 73);
        assert_eq!(v, SCENARIO_TYPES.to_vec());
    }
}
