# Primary config of vitacman-demo: the whole pipeline on procedural objects, one report.
#   make demo                      (= vitacman-demo; ~20 min on 2 CPU cores, no download)
#   vitacman-demo demo.force=true  (rebuild every stage instead of reusing finished ones)
#   vitacman-demo seed=1           (another seed: its own folder)
#   vitacman-demo 'demo.train.overrides=["trainer.max_time=00:00:10:00"]'   (any stage option;
#       each override a quoted string)
# Every stage is a vitacman entry point run with the overrides below; the report lists the
# exact commands. Stage folders live under demo.root and are reused when re-run unchanged.
defaults:
  - paths: default
  - hydra: default
  - _self_
  - experiment: null

task_name: demo
seed: 0

demo:
  root: ${paths.output_dir}/demo/seed${seed}
  force: false                 # true: run every stage again
  quiet: true                  # each stage's own output to <stage>/stage.log (false: console)
  jobs: 1                      # stages run side by side, each once the stages it reads are
                               # done (e.g. 2: two trainings at once on 2 cores; each stage's
                               # process gets cores / jobs threads)
  until: null                  # a stage's name (e.g. select_no_normal): the chain stops after
                               # it and the report shows the stages that ran
  assets:                      # vitacman-assets: the eight categories, paper split
    source: procedural         # or partnet_mobility: the real objects of partnet_dir
    partnet_dir: null          # (source=partnet_mobility) one folder per object
    per_category: 3            # (source=procedural) objects of each category
    # the storage furniture with flap doors (bottom- or top-hinged), as table_direction_cpu's
    # recipe has it (kept on val: docs/results/direction_cpu.md)
    overrides: ["assets/storage_furniture=varied"]
  dataset:                     # vitacman-build
    overrides: [dataset=smoke, dataset.views_per_object=6, dataset.max_objects_per_split_category=null]
  train:                       # vitacman-train, one run per model
    data: own                  # the nets' training views: own (the dataset stage's),
                               # procedural (demo.procedural's objects only) or both; the
                               # val studies and the tables use the dataset stage's views
    models: [flownet, flownet_no_normal, flowbot3d]
    experiment: flownet_smoke
    num_points: 1024           # the training density; the direction methods use it too
    passes: 1                  # deals of a view's points each net's flow is averaged over
    nets: 1                    # nets of each model, or {model: n} (> 1: an ensemble whose
                               # flows are averaged; net i trains with seed + 1000 i)
    overrides: []              # experiment=flownet_smoke stops at trainer.max_time (3 min)
    model_overrides: {}        # more overrides for one model's run: {flownet: [...]}
  procedural:                  # demo.train.data procedural or both: these objects, rendered
    per_category: 10           # (table_direction_cpu's objects and views at the same seed)
    overrides: ["assets/storage_furniture=varied"]
    dataset_overrides: [dataset=small, dataset.views_per_object=20, "dataset.splits=[train,val]"]
  select:                      # vitacman-eval -m hparams_search=<search>: one Optuna study per
    searches:                  # method on the val split; the direction and rollout stages
      vitacman: direction_estimator            # take the winners (eval.hparams_from)
      no_normal: direction_estimator_no_normal
    overrides: []
  direction_val:               # the direction table on the val split with the chosen settings
    enabled: false             # (true: a stage; decide a lever on it with
    overrides: []              # demo.until=direction_val before the held-out split is scored)
  direction:                   # vitacman-eval eval=direction
    overrides: [eval.diagnose_flow=true]
    shards: 1                  # > 1: that many processes side by side, each a contiguous block
                               # of the views, merged into one table (the same as one process)
  direction_extra:             # the direction table on these categories of the test split
    categories: []             # (e.g. [box, kitchen_pot]: outside the eight); []: no stage
    overrides: []
  partnet:                     # real PartNet-Mobility objects scored with the same nets (an
    # extra table; no stage where the folder is absent)
    dir: ${oc.env:VITACMAN_PARTNET_DIR,${paths.root_dir}/../shared/assets/partnet_mobility}
    dataset_overrides: [dataset=small, dataset.views_per_object=20, dataset.n_shards=1]
    overrides: [eval.diagnose_flow=true]
  detector:                    # the part detector on the chain's objects (detector_dataset,
    enabled: false             # train_detector, detection: COCO mAP on the held-out split)
    data: own                  # its training views: own (detector_dataset's), procedural
                               # (detector.procedural's objects; checkpoint chosen on their
                               # val) or both (val: detector_dataset's)
    experiment: detector_cpu   # vitacman-train experiment=...
    dataset_overrides: [dataset=small, dataset.views_per_object=8,
                        "dataset.coco_movable=[hinge_door,slider_drawer,hinge_lid,slider_lid]"]
    overrides: []              # vitacman-train overrides
    eval_overrides: [eval.progress=false]   # the held-out split's detection stage
    val_overrides: [eval.progress=false]    # the val split's (detection_val)
    procedural:                # data procedural or both
      per_category: 24
      overrides: ["assets/storage_furniture=varied"]
      dataset_overrides: [dataset=small, dataset.views_per_object=12, dataset.joint_mode=uniform,
                          "dataset.splits=[train,val]",
                          "dataset.coco_movable=[hinge_door,slider_drawer,hinge_lid,slider_lid]"]
  rollout:                     # vitacman-eval eval=rollout: every method's direction, Tac-Man and
    enabled: true              # false: no rollout stage
    end_to_end: false          # true: each part again from the trained detector's masks
                               # (e2e:<method> rows; needs demo.detector.enabled)
    name: rollout              # open loop, plus the true direction rotated by 30 and 60 deg
    shards: 1                  # > 1: a multirun of this many shards (joblib), merged
    variants: {}               # more rollout stages: <name>_<key>, with these overrides added
    partnet: false             # true: also roll out the demo.partnet objects (partnet_<name>)
    overrides:
      - eval.max_parts=3
      - eval.controllers=[tacman,open_loop]
      - eval.oracle_rotated_deg=[30,60]
      - eval.control.controllers.tacman.step=5.0e-4
