# Test14-random (PlanTF, Cheng et al. 2023, "Rethinking Imitation-based Planner for Autonomous Driving").
# Source: https://github.com/jchengai/planTF/blob/334cd7536e94eae8317e7833ddbf08e9e5319784/config/scenario_filter/test14-random.yaml
# (data: token and type lists as published there, keys in the nuplan-devkit ScenarioFilter format).
# Test14 runs on the nuPlan test split (PlanTF uses the devkit's nuplan_challenge builder,
# data_root nuplan-v1.1/test): carp ingest --data $NUPLAN_DATA_ROOT/nuplan-v1.1/test --filter configs/filters/test14_random.yaml ...
# The source publishes no token list for Test14-random: the split is this type list,
# 20 per type (equal-step), 15 s apart, over the test logs.
_target_: nuplan.planning.scenario_builder.scenario_filter.ScenarioFilter
_convert_: 'all'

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
scenario_tokens: null
log_names: null
map_names: null
num_scenarios_per_type: 20
limit_total_scenarios: null
timestamp_threshold_s: 15
ego_displacement_minimum_m: null
ego_start_speed_threshold: null
ego_stop_speed_threshold: null
speed_noise_tolerance: null
expand_scenarios: false
remove_invalid_goals: true
shuffle: false
