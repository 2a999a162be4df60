# Samples for model=corner_state: two lateral points per frame of the training towel's dataset.
_target_: unfolding.statetrain.CornerStateData
dataset_dir: ${dataset_dir}
extra_dirs: []            # more training-towel datasets, e.g. [data/paper_train_s1]
extra_split: true         # their configurations join the train/val split; false: they all train and
                          # the validation configurations are dataset_dir's (scores stay comparable)
input: ${model.input}
seed: ${seed}
val_fraction: 0.2         # of the training towel's configurations (never cloths a-d)
batch_size: 64
max_configurations: null
progress: true
