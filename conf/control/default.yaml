# Tactile rollouts (vitacman.control.RolloutConfig.from_mapping). Metres, radians, newtons,
# seconds. World frame = object frame (z up, front -x); hand frame = gripper frame (z approach,
# y closing axis).
physics:
  control_hz: 50.0            # controller rate
  substeps: 10                # PhysX steps per control tick (timestep 1 / (50 * 10) s)
  gravity: true               # SAPIEN's -9.81 z on the object's links
  gravity_balance: 1.0        # revolute parts sprung against gravity (0: a drop-down door
  balance: counterbalance     #  falls open): counterbalance = -balance x gravity's torque, the
                              #  door stays where it is left; linear = a closing spring of
                              #  balance x m g r |axis x z| (vitacman.control.physics)
  part_mass: 4.0              # kg per movable part (links rescaled, inertia too); null = density
  revolute_stiffness: 0.0     # N m/rad, closing spring towards the closed state (soft-close)
  prismatic_stiffness: 0.0    # N/m
  revolute_damping: 0.5       # N m s/rad, viscous (PhysX joint drive, zero stiffness)
  revolute_friction: 0.1      # N m, Coulomb (regularised, applied as a joint force)
  prismatic_damping: 2.0      # N s/m
  prismatic_friction: 0.3     # N
  friction_velocity: 0.005    # rad/s | m/s: friction = F tanh(qvel / this)
sensor:                       # a GelSight-style marker grid on each finger pad
  rows: 10                    # markers along the pad's height (the approach axis)
  cols: 10                    # markers along its width
  pad_height: 0.018
  pad_width: 0.018
  pad_inset: 0.001            # the pad ends this far short of the fingertip
  contact_threshold: 5.0e-4   # markers this close to the handle when the fingers close: activated
  closing_step: 2.0e-4        # finger-closing search increment
  noise_std: 2.0e-5           # Gaussian noise per marker coordinate per reading
  min_markers: 4              # fewer activated markers: the grasp holds nothing (fails at once)
gel:                          # 6-DoF spring-damper hand <-> handle at the contact centre
  stiffness: 10000.0          # N/m: shear G A / t of two 2 mm silicone pads (G ~ 0.1 MPa,
                              #  ~1 cm^2 contact each); 3000 could not open a sprung door
  damping: 146.0              # N s/m (the damping ratio of 80 at 3000 N/m)
  angular_stiffness: 2.0      # N m/rad
  angular_damping: 0.05       # N m s/rad
  max_shear: 0.003            # slip above this relative displacement ...
  max_twist_deg: 20.0         # ... or this relative rotation ...
  max_force: 15.0             # ... or this force (the pinch's friction limit)
success:
  revolute_angle: 1.0471975511965976   # pi/3, as Tac-Man's evaluation
  max_fraction: 0.9           # targets capped at this fraction of the joint's range
  prismatic_fraction: 0.25    # of the travel ...
  prismatic_distance: null    # ... or this distance (m) when set
controllers:
  tacman:                     # Tac-Man's execute / recover (published thresholds)
    step: 3.0e-4              # execute step per tick (0.1-0.5 mm)
    recover_threshold: 4.0e-4 # mean marker displacement that switches to recover
    execute_ratio: 0.6        # back to execute below this fraction of the threshold
    max_recover_step: 1.0e-3  # translation applied per recover tick at most
    min_update: 1.0e-4        # a cycle's net hand motion must exceed this to update the direction
    stuck_window: 100         # ticks ...
    stuck_distance: 5.0e-3    # ... in which the hand moving less than this is stuck
  open_loop:
    step: 3.0e-4              # straight line along the initial direction
  oracle:
    step: 3.0e-4              # arc length per tick along the true joint
max_steps: 3000               # step budget (60 s at 50 Hz)
seed: ${seed}                 # marker noise
