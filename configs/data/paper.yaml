# Seed 003 scale: 1600 frames = 40 configurations x 40 views of 9 deg (seed 004's bins).
name: paper
configurations: 40
views: 40
randomise_physics: 0.10
store_rgb: true
