# Tactile rollouts: manipulation success from visual initialisation (vitacman.eval.rollout).
#   vitacman-eval eval=rollout                                  # the held-out split, all parts
#   vitacman-eval eval=rollout eval.max_parts=4 eval.controllers=[tacman,open_loop]
#   vitacman-eval eval=rollout eval.grasp=handle                # ground-truth handle grasp
#   vitacman-eval -m eval=rollout eval.num_shards=4 'eval.shard=range(4)'   # shards by object
#   vitacman-eval eval=rollout eval.methods.vitacman.checkpoint=.../best.ckpt   # learned methods
#   vitacman-eval eval=rollout eval.perception.enabled=true \
#       eval.perception.detector.checkpoint=.../best.ckpt    # end to end from the rendered view
defaults:
  - /method@methods.flowbot3d: flowbot3d      # direction methods (network ones need checkpoints,
  - /method@methods.normal_only: normal_only  #  else they are listed as not run)
  - /method@methods.no_normal: no_normal
  - /method@methods.vitacman: vitacman
  - /method@methods.oracle: oracle
  - /control@control: default                 # sensor, gel, physics, controllers, success
  - /gripper@gripper: default                 # the gripper and grasp-selection settings

name: rollout
assets_index: ${paths.data_dir}/assets/procedural/seed_${seed}/index.json   # vitacman-assets
split: test                 # the index's split whose objects are rolled out (null: all)
categories: null            # only these categories' objects (null: all of the split's)
fronts_only: false          # true: only the protocol's front classes (no knob, button, tray)
grasp: view                 # view: the grasp stage on the rendered view | handle: ground truth
controllers: [tacman, open_loop, oracle]     # each has its settings in control.controllers
oracle_rotated_deg: [0, 15, 30, 45, 60, 75, 90]   # the true direction rotated by these angles
error_bins_deg: [0, 7.5, 22.5, 37.5, 52.5, 67.5, 82.5, 97.5]  # success-vs-error plot bins (deg)
max_parts: null             # at most this many parts, taken round robin over category x joint
                            #  kind (vitacman.eval.rollout.select_parts); null: all
shard: 0                    # this job's shard: every num_shards-th part of that order ...
num_shards: 1               # ... out of this many (merged at the end of a multirun)
protocol: {}                # the direction benchmark's main-set criteria (vitacman.eval.protocol;
                            #  its defaults = conf/eval/direction.yaml's): the tables score the
                            #  main set, the other sets' part counts are listed
progress: true
hparams_from: []            # optimization_results.yaml of val studies (vitacman.eval.selection)
render:                     # vitacman.sim.RenderSettings of the view and the GIF
  width: 320
  height: 240
  shader: default
camera:                     # vitacman.sim.CameraSampling of the view (one per part, seeded)
  azimuth_deg: [-30.0, 30.0]
  elevation_deg: [10.0, 30.0]
  distance: [1.0, 1.3]
  lookat_jitter: 0.02
view:                       # vitacman.sim.ViewSettings of the rendered view
  max_points: 16384
  min_visible_points: 100
perception:                 # end to end (vitacman.eval.perceived): each part again, its masks
  enabled: false            #  from the view's colour and depth: rows e2e:<method>
  methods: [vitacman]       # the direction methods rolled out end to end (learned: checkpoints)
  detector:                 # a detector config (conf/detector/): learned with checkpoint, or
    name: learned           #  ground_truth (boxes of the part-id images: the masks alone)
    checkpoint: null        # vitacman-train model=detector ... best.ckpt
  mask:                     # the mask stage (conf/mask/): region, or sam2 with sam2.checkpoint
    name: region
  match_iou: 0.5            # a detected part is the part at this mask IoU
  handle_overlap: 0.5       # a paired handle is the part's with this share on its true handle
  handle_tolerance: 0.015   # m: a grasp point farther from the true handle is off it
  min_pair_ratio: 0.8       # the pairing's accepted handle overlap (vitacman-infer's)
  direction_too_far_deg: 60 # a failed rollout that began farther off fails at the direction
gif:
  enabled: true             # rollout.gif of the first tacman rollout: the scene and both pads'
  width: 640                #  markers with their displacement arrows (x5), this many pixels for
  height: 480               #  the scene, a height / 2 wide column for the pads
  every: 20                 # a frame every this many control ticks
  fps: 10
