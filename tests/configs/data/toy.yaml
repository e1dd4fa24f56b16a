_target_: tests.helpers.toy.ToyDataModule
n: 256
dim: 4
batch_size: 32
