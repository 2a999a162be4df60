# Evaluation frames for one cloth (evaluate.py makes one per cloth a-d, from seed list
# test_seed, disjoint from every training seed): 6 configurations x 8 views of 45 deg.
name: test
configurations: 6
views: 8
randomise_physics: 0.10   # only ever applied to the training towel; a-d keep their table values
store_rgb: false
