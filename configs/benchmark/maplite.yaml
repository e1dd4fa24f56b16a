# MapLite benchmark (thesis 3.4.3-3.4.4): `python evaluate.py benchmark=maplite`
# Table 3.2 (reference driver, MapLite, four ablations; two runs of a ~1.2 km test route each),
# Fig. 3-5 (map RMSE before/after registration), the random-destination test (>= 16 km, >= 100
# intersections), a picture of one run. Writes experiments/results/maplite.{json,md} and figures.
defaults:
  - /maplite@scenario: world
  - /maplite@stack: stack
  - _self_

name: maplite
_target_: src.evaluation.maplite.run_benchmark
_convert_: all
output: ${paths.results_dir}/maplite.json
seed: 0
route_length: [1000.0, 1500.0]   # 3.4.4: a 1.2 km test route ...
route_min_intersections: 8       # ... with ten intersections (ours: at least 8 on this map)
random_km: 16.0                  # 3.4.4: 16.1 km ...
random_min_intersections: 100    # ... with 107 intersection traversals
random_seed_offsets: [0, 1000, 2000]  # ours: the random-destination test also from seed + 1000, + 2000 (goal
                                 # sequence, start and sensor noise); 0 is the one reported as random_destinations
min_goal_distance: 400.0         # ours
ablations: [reference, maplite, no_registration, no_variational_planner, neither, no_smart_replanning]
full_replan_latency_s: 0.1       # 3.3.4: route planning latency without fast_update (100 ms)
fast_update_latency_s: 0.0015    # 3.3.4: with fast_update (1.5 ms)
perception_latency_s: 0.02       # ours: registration 3.5 ms + variational planner 15 ms (results/bench_maplite.json)
workers: 2                       # processes for independent runs
