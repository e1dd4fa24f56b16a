"""Training precision on the CPU: keep bf16 autocast only where the CPU has bf16 units.

``trainer=cpu_bf16`` (the BEV segmenter's CPU default, thesis 4.3.2) trains about 2.4x faster per step
than float32 on a CPU with AMX or AVX512-BF16, and several times slower on one without, where the
kernels emulate bf16. ``train.py`` therefore falls back to float32 there and says so."""

from __future__ import annotations


def cpu_has_bf16() -> bool:
    """Whether this CPU runs bf16 matrix work natively (AMX tiles or AVX512-BF16)."""
    import torch

    checks = [getattr(torch.cpu, name, None) for name in ("_is_amx_tile_supported", "_is_avx512_bf16_supported")]
    return any(bool(check()) for check in checks if callable(check))


def resolve_cpu_precision(precision, accelerator: str, cuda_available: bool, has_bf16: bool) -> tuple[str, str | None]:
    """(precision to train with, note or None): bf16 precisions on a CPU without bf16 units become
    '32-true'; everything else is returned unchanged."""
    precision = str(precision)
    on_cpu = accelerator == "cpu" or (accelerator == "auto" and not cuda_available)
    if precision.startswith("bf16") and on_cpu and not has_bf16:
        return "32-true", (f"trainer.precision={precision} on a CPU without AMX / AVX512-BF16 would emulate bf16 "
                           "(several times slower): training in 32-true instead")
    return precision, None
