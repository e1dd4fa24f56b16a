_target_: tests.toy.ToyDataModule
n: 256
dim: 4
batch_size: 32
