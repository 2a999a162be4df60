# Kinect One (Kinect v2) time-of-flight depth camera, facing the robot (seed 003 Fig. 8).
width: 512             # px
height: 424            # px
fx: 365.5              # px; Kinect v2 depth intrinsics are fx ~ fy ~ 365 px (70.6 x 60 deg FOV)
fy: 365.5              # MuJoCo renders a symmetric frustum from fovy, so fx = fy and the
                       # principal point is the image centre: cx = (width-1)/2, cy = (height-1)/2
min_range: 0.5         # m, below this the sensor reports 0 (Microsoft spec)
max_range: 4.5         # m, beyond this the sensor reports 0
# Pose in the robot (world) frame: the camera looks horizontally at the vertical axis through the
# presenting gripper, from `distance` metres away, at `height` metres.
pose:
  distance: 0.8        # m from the vertical axis through hang_point
  height: 0.72         # m above the world origin
  azimuth: -90.0       # deg: camera position angle about +z (-90 puts it on the -y side, facing +y)
  look_at_height: 0.72 # m: height of the point it looks at on the axis
noise:
  enabled: true
  # Axial noise sigma(z) = c0 + c1*z + c2*z^2 (metres, z in metres): the quadratic fit of
  # Fankhauser et al., "Kinect v2 for mobile robot navigation: evaluation and modeling", ICAR 2015
  # (about 1.3 mm at 1 m, growing with distance); the incidence-angle term is left out.
  axial: [1.5e-3, -0.5e-3, 0.3e-3]
  # Time-of-flight mixed ("flying") pixels and dropouts at depth discontinuities, as reported for
  # Kinect v2 by Fankhauser et al. 2015 and Lachat et al., ISPRS 2015. The probabilities are
  # chosen here (not measured) so that silhouettes fray by about a pixel as in real frames.
  discontinuity: 0.03  # m: a pixel whose 3x3 neighbourhood spans more depth than this is at an edge
  p_flying: 0.25       # at an edge: depth replaced by a mix of the near and far neighbours
  p_dropout: 0.15      # at an edge: reported as 0 (missing)
  p_random_dropout: 0.0    # anywhere: isolated missing pixels (off by default; they make spurious Canny rings)
  quantum: 1.0e-3      # m: Kinect v2 reports integer millimetres
