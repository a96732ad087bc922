"""Where tensors live and how many threads compute them: the numerics every job runs under."""

from __future__ import annotations

from hjcp.core.schema import ConfigError

# Every workflow job that runs torch pins `threads: 1`; `hjcp train|calibrate|evaluate|certify` pin the same.
JOB_THREADS = 1


def pin_torch(threads: int = JOB_THREADS) -> None:
    """The numerics every job runs under. A matmul's reduction order follows the thread count, and denormals
    change results where they occur, so a job run by hand must pin both, as the workflow does, to give its bytes."""
    import torch

    torch.set_num_threads(threads)
    torch.set_flush_denormal(True)



def resolve_device(device: str | None) -> str:
    """``auto`` picks CUDA when it is available, else the CPU; ``cuda`` without a GPU is an error."""
    import torch

    device = device or "auto"
    if device == "auto":
        return "cuda" if torch.cuda.is_available() else "cpu"
    if device not in ("cpu", "cuda") and not device.startswith("cuda:"):
        raise ConfigError(f"device must be auto, cpu or cuda, got {device!r}")
    if device.startswith("cuda") and not torch.cuda.is_available():
        raise ConfigError(f"device is {device!r} but torch sees no CUDA device")
    return device
