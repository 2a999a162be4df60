# Unseen cloth C: large and stiff (evaluation only).
name: c
width: 0.60        # m (along the grid's x axis)
height: 0.40       # m
grid: [29, 20]   # vertices along width, height (>= 3 each)
mass: 0.120         # kg, whole cloth
young: 2.0e6        # Pa, MuJoCo flex elasticity (Young's modulus)
poisson: 0.3
thickness: 1.5e-3    # m
damping: 1.0e-3  # MuJoCo elasticity damping
friction: 0.8    # cloth-cloth and cloth-table sliding friction
radius: 0.003    # m, flex collision radius (the drawn cloth sits this far in front of the mesh)
