# Unseen cloth A: most like the training towel (evaluation only).
name: a
width: 0.54        # m (along the grid's x axis)
height: 0.36       # m
grid: [27, 18]   # vertices along width, height (>= 3 each; an even number of cells along one side
                 # lets the alternating mesh be its own mirror image)
mass: 0.075         # kg, whole cloth
young: 1.0e6        # Pa, MuJoCo flex elasticity (Young's modulus)
poisson: 0.3
thickness: 1.2e-3    # m
damping: 1.0e-3  # MuJoCo elasticity damping
friction: 0.8    # cloth-cloth and cloth-table sliding friction
radius: 0.003    # m, flex collision radius (the drawn cloth sits this far in front of the mesh)
