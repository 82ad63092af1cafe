# Feature config of the CarPlanner setup (SPEC §4). Every key is optional; unknown keys are errors.
# The config's hash is stored in the cache manifest: a cache built with other values is refused.
sample_spacing: 10          # every 10th lidar_pc (0.5 s)
history_frames: 21          # H + 1, 2 s at 0.1 s
history_step_s: 0.1
future_steps: 8             # T
future_step_s: 1.0
future_eval_steps: 80       # 8 s at 10 Hz
num_agents: 48              # N
num_static: 16
agent_radius_m: 80.0
num_map_lanes: 64           # N_m1 lanes + connectors
num_map_polygons: 16        # N_m2 polygons
map_radius_m: 80.0
points_per_element: 20      # N_p
num_routes: 5               # N_lat
route_points: 80            # N_r
route_spacing_m: 1.5
route_max_elements: 16
num_lon_modes: 12           # N_lon
lon_max_distance_m: 120.0
knn_agents: 24              # K = N / 2
knn_map: 40                 # K = N_m / 2
knn_route_points: 20        # K_r = N_r / 4
raster_cell_m: 0.5
