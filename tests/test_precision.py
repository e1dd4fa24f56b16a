"""src.learning.precision: bf16 autocast is kept on CPUs with bf16 units and on GPUs, dropped elsewhere."""

import pytest

from src.learning.precision import cpu_has_bf16, resolve_cpu_precision


@pytest.mark.parametrize("precision, accelerator, cuda, has_bf16, want", [
    ("bf16-mixed", "cpu", False, True, "bf16-mixed"),       # AMX / AVX512-BF16: kept
    ("bf16-mixed", "cpu", False, False, "32-true"),         # emulated bf16: float32
    ("bf16-mixed", "auto", False, False, "32-true"),        # auto without CUDA is the CPU
    ("bf16-mixed", "auto", True, False, "bf16-mixed"),      # auto with CUDA trains on the GPU
    ("bf16-mixed", "gpu", False, False, "bf16-mixed"),      # asked for a GPU: not ours to change
    ("16-mixed", "cpu", False, False, "16-mixed"),          # other precisions untouched
    ("32-true", "cpu", False, False, "32-true"),
])
def test_resolve_cpu_precision(precision, accelerator, cuda, has_bf16, want):
    got, note = resolve_cpu_precision(precision, accelerator, cuda, has_bf16)
    assert got == want
    assert (note is not None) == (got != precision) and (note is None or "32-true" in note)


def test_cpu_has_bf16_is_a_bool():
    assert isinstance(cpu_has_bf16(), bool)
