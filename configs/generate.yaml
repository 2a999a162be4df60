# python -m clothsim.generate [cloth=b] [data=paper] [workers=2] [seed=0] [out=...]
defaults:
  - world: towel
  - cloth: train
  - camera: kinect_one
  - data: small
  - _self_
seed: 0
workers: 1
max_retries: 5           # a blown-up configuration is retried with a new seed this many times
out: data/${data.name}_${cloth.name}_s${seed}   # relative to where you run it
contact_sheet: {samples: 8}
hydra:
  run:
    dir: outputs/generate/${now:%Y-%m-%d_%H-%M-%S}
  job:
    chdir: false
