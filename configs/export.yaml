# python export.py model=<name> ckpt_path=/path/to/best.ckpt [output_path=...]
defaults:
  - _self_
  - paths: default
  - hydra: default
  # models that need data settings (e.g. svm's feature config) select their data group, and
  # models that train with their own trainer select it (bev_deeplab: cpu_bf16); export uses neither
  - data: null
  - trainer: null
  - model: lgprnet

task_name: export
ckpt_path: ???
# default: next to the checkpoint, same name with .onnx
output_path: null
opset: 17
# max |onnxruntime - torch| accepted on random inputs (ARCHITECTURE.md "Data flow": models reach the car as ONNX)
atol: 1.0e-4
