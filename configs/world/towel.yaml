# The towel scene: physics, robot, initial-position procedure, shape changes, state rule, labels.
timestep: 0.005          # s (DESIGN.md: discrete integrator, CG solver, 5 ms)
integrator: discrete
cloth_mesh: alternating  # grid: MuJoCo's grid flexcomp, every cell split along the same diagonal
                         # (a chiral sheet: folds on the image's left and right differ);
                         # alternating: neighbouring cells split along opposite diagonals, the
                         # mirror of itself about a midline crossed by an even number of cells
solver: CG
air_damping: 2.0e-3      # N s/m per vertex dof (model.dof_damping), else the cloth swings ~15 s
hang_point: [0.0, 0.0, 1.0]   # m: where the holding gripper presents the cloth to the camera
floor_z: 0.0             # m: a vertex below this means the cloth was dropped
table:
  height: 0.3            # m, top surface; the table is moved away after the lift
  half_size: [0.6, 0.6]  # m
robot:
  home: [[0.5, 0.3, 1.4], [-0.5, 0.3, 1.4]]  # m: rest position of each free gripper (0, 1), out of view
  grasp_radius: 0.03     # m: grasp fails when no cloth vertex lies within this of the target
  patch_radius: 0.025    # m: held vertices lie within this of the nearest vertex (torque needs ~6)
  patch_max: 6           # vertices per gripper (pool of connect equalities)
  patch_one_layer: true  # the patch is the nearest vertex's own layer: its vertices lie within
                         # patch_radius of it in the flat sheet too (false: any vertex within
                         # patch_radius in space, so a grasp on a corner also pinched the layer behind)
  speed: 0.6             # m/s, moves while holding cloth
  free_speed: 1.5        # m/s, moves of an empty gripper
  chase: {time: 10.0, tol: 0.001}   # s, m: scripted grasps of a vertex chase it as it swings for at
                         # most this long, until the gripper is this close (datasets' shape changes)
  rotate_speed: 180.0    # deg/s about the vertical axis
  shake: {amplitude: 0.05, frequency: 2.0, cycles: 3}   # m, Hz, periods (vertical)
  slide_step: 0.02       # m: Follow-Edge re-pinches the cloth every this distance (sliding pinch)
  slide: nearest         # how: nearest re-pinches the cloth nearest the gripper (it may leave the hem
                         # for the sheet beside it); hem keeps the hem it pinches between the fingers
                         # and slides it through them to the hem point nearest the hand. slide and
                         # slide_step act in episodes only: no dataset depends on them
  unfold_spread: 1.0     # Unfold pulls the held points apart to this fraction of their rest distance
  reach: {enabled: false, center: [0.0, 0.0, 1.0], radius: 0.9}  # optional reachability limit
# Settle: the cloth is settled when the fastest vertex moves slower than speed_tol for hold_time;
# after max_time the observation is taken anyway and `settled` is False in the step info.
# speed_tol 0.03 m/s for 0.15 s passed while a hanging cloth still swung slowly (a turning point
# of a slow twist): its corners then moved 2.5-5.7 cm between the frame and a grasp's arrival
# (scripts/grasp_miss.py, training towel, seeds 300002/6/13); at 0.01 m/s for 0.3 s, 0.5-1.4 cm
settle: {speed_tol: 0.01, hold_time: 0.3, max_time: 4.0}
limits:
  max_stretch: 0.5       # largest edge strain (len/len0 - 1) before the simulation counts as blown up
  max_speed: 30.0        # m/s: any vertex faster than this counts as blown up
initial_position:
  drop_height: 0.04      # m above the table
  drop_jitter: 0.05      # m: the sheet's centre lands uniformly within +- this of the table's, in x and y
  bump_amplitude: 0.04   # m: random smooth bumps on the flat sheet before the drop (crumpling)
  bump_waves: 3          # number of random sine waves summed
  bump_wavenumber: [4.0, 14.0]  # rad/m: range of the waves' spatial frequency
  drop_time: 0.6         # s of simulated fall and crumple on the table
  regrasp_offset: 0.25   # m: the new holder moves this far sideways before the first hand lets go
  regrasp_side: random   # 1 (+x), -1 (-x) or random: always the same side gives the hanging sheet
                         # a one-handed twist (shape changes then hide corners on one image side)
  face_camera: true      # turn the holding gripper so the sheet faces the camera (from the mesh)
  face_jitter: 30.0      # deg: random residual turn after facing
shape_change:
  probability: 0.9       # chance that the free hand changes the cloth's shape before the views
  # relative weights; cover and curl are the modes that hide corners (forward-hidden is the
  # rarest state without shape changes), forward and backward folds come out of the hang anyway
  modes: {forward: 0.5, backward: 0.5, curl: 1.0, cover: 3.0}
  fold_fraction: [0.25, 0.6]  # how far across the sheet the corner is carried (fraction of width)
  cover_fraction: [0.5, 0.8]  # cover: how far the first corner is carried (fraction of width)
  cover_margin: 0.06     # m: cover: the second corner is laid this far beyond the first
  drop: [0.05, 0.2]      # m: how far down the carried corner is laid
  depth: 0.08            # m: how far in front of / behind the sheet the corner is carried
  gap: 0.02              # m: distance from the sheet at which the corner is laid down
  tuck: 0.5              # curl: fraction of the carry pushed back under the flap
states:
  corner_tol: 0.04       # m (material): lateral vertex this close to a free corner = real corner
  held_corner_tol: 0.035 # m (material): the held point counts as a corner within this
  visibility_tol: 0.01   # m: a point is visible when no surface lies this much in front of it
  layer_gap: 0.003       # m: a surface this far behind a point counts as a layer behind it
  max_fold: 0.6          # folds reaching further than this fraction of the diagonal are unknown
labels:
  gamma: 0.35            # m: depth filter Z_EE +- gamma (chosen: half the largest cloth's diagonal)
  canny: {low: 30, high: 60, aperture: 3}   # on depth scaled to 8 bits over the 2*gamma window
  paint_width: 0.004     # m: width of the painted hem band on the cloth (~1.8 px at 0.8 m)
  paint_rgb: [0.1, 0.8, 0.15]
  cloth_rgb: [0.85, 0.82, 0.78]
  paint_hue: [40, 85]    # OpenCV hue range (0-180) segmented as paint
  paint_min_saturation: 90
  label_radius: 2        # px: a V_d pixel within this of painted pixels is physical (Y_hat)
  exact_radius: 3        # px: the same radius for the exact (mesh) labelling
  exact_sample: 0.002    # m: spacing of points sampled along the mesh border
# Success of an unfolding attempt (clothsim.scoring, from the mesh; scoring only)
success:
  corner_tol: 0.04       # m (material): a gripper holds a corner when its patch centre is this close
  min_coverage: 0.9      # projected area on the camera's image plane / flat area (issue 4: 90 %)
  resolution: 0.002      # m: rasterisation step of the projected area
env:
  max_steps: 30          # Env steps before truncation
  shape_change: true     # reset() applies the free hand's random shape change (as the datasets do)
  path_points: 8         # waypoints in the Move / Follow-Edge action's path
  workspace: [[-0.8, -0.8, 0.1], [0.8, 0.8, 1.6]]   # m: bounds of the action space's 3D targets
