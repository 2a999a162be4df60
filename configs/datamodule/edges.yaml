_target_: edgenet.datamodule.EdgeDataModule
_convert_: all
dataset_dir: ${dataset_dir}
mode: crops               # set by the model config: patches (local) or crops (global, own)
preprocess: ${preprocess}
seed: ${seed}
val_fraction: 0.2         # of the training towel's configurations (never cloths a-d)
max_configurations: null  # read only the first n configurations of the dataset
max_views: null
train_configurations: null  # dataset-size studies (Fig. 12 bottom): first n training configurations, same validation
patch: ${oc.select:model.net.patch,50}
crop: 160                 # training crop (global / own)
batch_size: 8
train_batches: 100        # batches per epoch
val_patches: 8192         # local: fixed validation patches (natural class mix)
val_frames: 16            # global / own: whole validation frames per epoch
with_edges: false         # own model: V_d as a second input channel
scale: null               # e.g. [0.6, 1.25]: random zoom of training crops / patches (V_d re-run)
relief: false             # with scale: depth relief about Z_EE scaled by the same factor (a cloth s x the size)
relabel_radius: ${world.labels.label_radius}   # px: a zoomed crop's re-run V_d takes the label of a painted pixel this near
extra_dirs: []            # more training-towel datasets, training only, e.g. [data/states_train_s1]
num_workers: 0
progress: true
