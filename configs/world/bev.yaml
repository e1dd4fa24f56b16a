# The synthetic BEV world (thesis 4.3.2, 4.4.1): BEV frames {I, Z, R, G, B, SDT} with
# {background, road, intersection, lane_line} labels, rendered from the real HD maps in data/real/
# through the runtime BEV projection. Format: src/data/bev/frames.py.
# `python simulate.py world=bev [size=full] [seed=1] [world.overwrite=true] [world.workers=2]`
# Values are the defaults of the dataclasses named per group ("ours": the thesis gives no value).
_target_: src.sim.bev.world.generate
_convert_: all
root: ${paths.data_dir}/bev_synth
size: ${size}              # default (CPU-sized, ~200 frames, minutes on one core) | full (GPU setting)
seed: ${seed}
overwrite: false           # true: regenerate even if root holds a dataset made with these settings
workers: 1                 # processes, one map each
progress: true
maps:                      # map name (folder in root) -> HD map file (Lanelet2 .osm / CommonRoad .xml)
  lanelet2_karlsruhe_mapping_example: ${paths.real_data_dir}/hd_maps/lanelet2_karlsruhe_mapping_example.osm
  DEU_A9-3_1_T-1: ${paths.real_data_dir}/hd_maps/DEU_A9-3_1_T-1.xml
  FRA_Anglet-1_1_T-1: ${paths.real_data_dir}/hd_maps/FRA_Anglet-1_1_T-1.xml
  DEU_Starnberg-1_1_T-1: ${paths.real_data_dir}/hd_maps/DEU_Starnberg-1_1_T-1.xml
split:                     # whole maps per split, so val / heldout places are never seen in training
  train: [lanelet2_karlsruhe_mapping_example, DEU_A9-3_1_T-1]
  val: [FRA_Anglet-1_1_T-1]
  heldout: [DEU_Starnberg-1_1_T-1]
sizes:                     # the only source of the presets (src.sim.bev.world.generate)
  default:
    drives: {train: 7, val: 5, heldout: 5}      # ours: drives per map (each ~10-20 frames); 5 + 5 val/heldout
                                                # traversals = the thesis's 10 validation sequences (4.4.1)
    frame: {grid_m: 51.2}                       # 256 x 256 at 0.2 m
  full:
    drives: {train: 40, val: 10, heldout: 10}   # ours; thesis 4.4.1 had 100 sequences at 10 Hz
    frame: {grid_m: 76.8, region_margin_m: 60.0}   # 384 x 384 at 0.2 m; ground beyond the half diagonal
frame:                     # src.sim.bev.world.FrameParams
  resolutions: [0.2, 0.4, 0.8]   # thesis 4.3.2: BEV at several resolutions, finest kept per cell
  scan_period_s: 0.5             # ours: one revolution of the four lidars (+ six images) every 0.5 s
  accumulate_s: 4.0              # thesis 4.3.2 / 4.4.1: four seconds of lidar per frame
  frame_every_s: 1.5             # ours (thesis: 10 Hz); halved near intersections
  near_intersection_m: 30.0      # ours
  sdt_clip_m: 20.0               # ours: keeps the ~10 m SD offset visible
  perturb_m: 8.0                 # thesis 4.3.1: OSM centrelines off by up to ~10 m
  region_margin_m: 45.0          # ours
  assume_markings: true          # ours: CommonRoad maps from OSM carry no line markings; paint + label the usual ones
drive:                     # src.sim.bev.drive.DriveParams
  speed_mps: [5.0, 15.0]         # ours: urban speeds
  before_s: 10.0                 # thesis 4.4.1: sequences start 10 s before the intersection
  after_s: 5.0                   # thesis 4.4.1: and end 5 s after its exit
  free_drive_s: [12.0, 20.0]     # ours: maps without intersections
  wander_m: 0.2                  # ours
lidar:                     # src.sim.bev.lidar.LidarParams (thesis 4.4.1: four lidars)
  beams: 32                      # ours: VLP-32-class
  columns: 600                   # ours: 0.6 deg azimuth steps
  max_range_m: 70.0              # ours: a VLP-32-class range (60-80 m)
  range_noise_m: 0.02            # ours
  dropout: 0.02                  # ours
cameras:                   # src.sim.bev.cameras.CameraParams (thesis 4.4.1: six cameras, 360 degrees)
  width: 160                     # ours: small images (thesis 1936 x 1216)
  height: 120
  hfov_deg: 80.0                 # ours
scene:                     # src.sim.bev.scene.SceneParams
  cell_m: 0.1                    # ours: ground raster
  curb_height_m: [0.12, 0.15]    # ours
  parked_cars_per_100m: 4.0      # ours
  trees_per_ha: 25.0             # ours
  buildings_per_ha: 6.0          # ours
