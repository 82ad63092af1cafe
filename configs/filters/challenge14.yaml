# The 14 nuPlan challenge scenario types (the same list as the devkit's
# nuplan_challenge_scenarios.yaml), with Val14's selection parameters (100 per type, 15 s apart)
# applied to whatever logs --data holds. Not the published splits: for those use val14.yaml,
# reduced_val14.yaml, test14_random.yaml, test14_hard.yaml. Unlike those, invalid goals are kept.
scenario_types:
  - starting_left_turn
  - starting_right_turn
  - starting_straight_traffic_light_intersection_traversal
  - stopping_with_lead
  - high_lateral_acceleration
  - high_magnitude_speed
  - low_magnitude_speed
  - traversing_pickup_dropoff
  - waiting_for_pedestrian_to_cross
  - behind_long_vehicle
  - stationary_in_traffic
  - near_multiple_vehicles
  - changing_lane
  - following_lane_with_lead
num_scenarios_per_type: 100
timestamp_threshold_s: 15.0
