# @package _global_
# MapLite Prior (thesis 4.3.3 "HD Map Initialization"; src/runtime/maplite2/hdmap/prior.py): fit the
# SD-relative HD map model (4.3.1) to the BEV world's train HD maps paired with their derived SD
# maps, regress mean and variance per parameter type, save a small JSON the runtime loads.
# `python train.py model=maplite_prior` (no Lightning: src/tasks/train.py runs model.fit).
# Maps, split and SD perturbation come from the BEV world config (configs/world/bev.yaml), so the
# prior never sees the val / heldout maps.
defaults:
  - override /world@synthetic: bev

model:
  name: maplite_prior
  fit:
    _target_: src.runtime.maplite2.hdmap.prior.fit_prior_from_files
    maps: ${synthetic.maps}
    train: ${synthetic.split.train}
    report:                      # fitted for information only (fit IoU printed), never regressed
      val: ${synthetic.split.val}
      heldout: ${synthetic.split.heldout}
    out: ${paths.data_dir}/maplite_prior.json
    knot_dist: 5.0               # ours: thesis 4.3.1 knot_dist (no value given)
    perturb_m: ${synthetic.frame.perturb_m}   # thesis 4.3.1: OSM centrelines off by up to ~10 m (world: 8 m)
    correlation_length_m: 50.0   # ours: src.maps.hd_to_sd default
    seeds: [0, 1, 2, 3]          # ours: SD perturbations per train map (more residual samples)
    iou_resolution_m: 0.5        # ours: raster cell of the fit IoU
    port_fit: geometric          # ours: ports at the GT road ends; "region": ports refined for the rendered
                                 # region (hdmap/fit.py doc; fit IoU up, val prior IoU 0.578 -> 0.570, so off)
    corner_round: fit            # ours, beyond the thesis (which joins ports by straight lines, 4.4.3): the
                                 # model's intersection-corner shape (hdmap/render.py: 0 = chords, 1 = circular
                                 # arcs); "fit" = the value of corner_grid with the best training fit IoU
    corner_grid: null            # null: src.runtime.maplite2.hdmap.fit.CORNER_GRID
    corner_params: true          # ours, beyond the thesis: also fit each train corner's k and regress the
                                 # per-corner type "corner" (hdmap/prior.py), so Theta holds one k per corner and
                                 # the estimator moves it; false = the global k above only (the file then
                                 # builds global-k models, as before the type existed)
