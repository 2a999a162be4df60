# A small dataset: the embedded default for `make demo`.
name: small
configurations: 4        # settled configurations
views: 8                 # views per configuration (camera orbit, 360/views deg apart)
randomise_physics: 0.10  # +- fraction applied to the training towel's physics (never to a-d)
store_rgb: true
