# The training towel (seed 003's painted towel).
name: train
width: 0.50        # m (along the grid's x axis)
height: 0.34       # m
grid: [25, 17]   # vertices along width, height (>= 3 each)
mass: 0.060         # kg, whole cloth
young: 1.0e6        # Pa, MuJoCo flex elasticity (Young's modulus)
poisson: 0.3
thickness: 1.0e-3    # m
damping: 1.0e-3  # MuJoCo elasticity damping
friction: 0.8    # cloth-cloth and cloth-table sliding friction
radius: 0.003    # m, flex collision radius (the drawn cloth sits this far in front of the mesh)
