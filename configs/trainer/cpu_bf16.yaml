# The default trainer with bfloat16 autocast: on a CPU, convolutions run on its bf16 units (AMX /
# AVX512-BF16 where present; elsewhere they are slower, so only a model that measured it selects
# this); on a GPU, bf16 needs Ampere or newer.
defaults:
  - default
precision: bf16-mixed
