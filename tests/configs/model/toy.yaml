_target_: tests.toy.ToyRegressor
name: toy
dim: 4
lr: 0.05
