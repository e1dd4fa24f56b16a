_target_: tests.helpers.toy.ToyRegressor
name: toy
dim: 4
lr: 0.05
