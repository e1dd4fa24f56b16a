# MapLite closed loop (thesis 3.4): `python simulate.py world=maplite [world.km=2] [seed=1]`
# A real OSM network is the SD map, the true roads are it displaced by a smooth random field; the
# stack drives to random destinations from a GPS start. Writes experiments/results/maplite_sim.{json,png}.
defaults:
  - /maplite@scenario: world
  - /maplite@stack: stack
  - _self_

_target_: src.sim.maplite.generate.simulate_world
_convert_: all
root: ${paths.results_dir}
seed: ${seed}
km: 2.0                      # ours: distance of random-destination driving
min_goal_distance: 400.0     # ours: random goals at least this far (map frame)
max_time: 1.0e9              # ours: simulated seconds at most
