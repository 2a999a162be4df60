# Unseen cloth D: small, squarish (evaluation only).
name: d
width: 0.30        # m (along the grid's x axis)
height: 0.30       # m
grid: [15, 15]   # vertices along width, height (>= 3 each)
mass: 0.045         # kg, whole cloth
young: 6.0e5        # Pa, MuJoCo flex elasticity (Young's modulus)
poisson: 0.3
thickness: 1.2e-3    # m
damping: 1.0e-3  # MuJoCo elasticity damping
friction: 0.8    # cloth-cloth and cloth-table sliding friction
radius: 0.003    # m, flex collision radius (the drawn cloth sits this far in front of the mesh)
