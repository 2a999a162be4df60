# Unseen cloth B: smaller, softer, curls (evaluation only).
name: b
width: 0.30        # m (along the grid's x axis)
height: 0.24       # m
grid: [15, 12]   # vertices along width, height (>= 3 each)
mass: 0.030         # kg, whole cloth
young: 3.0e5        # Pa, MuJoCo flex elasticity (Young's modulus)
poisson: 0.3
thickness: 0.8e-3    # m
damping: 1.0e-3  # MuJoCo elasticity damping
friction: 0.8    # cloth-cloth and cloth-table sliding friction
radius: 0.003    # m, flex collision radius (the drawn cloth sits this far in front of the mesh)
