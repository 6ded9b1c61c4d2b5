"""Taichi is initialised once per process (f64, offline cache on)."""

from __future__ import annotations

import contextlib
import io
import os
import sys

_STATE = {"arch": None}


def _has_gpu() -> bool:
    import taichi as ti

    ti.set_logging_level(ti.ERROR)     # the probes log "[W] libcuda.so lib not found" otherwise
    for arch in (ti.cuda, ti.vulkan, ti.metal):
        try:
            if ti.lang.misc.is_arch_supported(arch):
                return True
        except Exception:  # noqa: BLE001 - probing only
            pass
    return False


def init_taichi(arch: str = "cpu") -> str:
    """Initialise Taichi once; later calls return the arch already in use.

    `arch` is "cpu", "gpu" or "auto". "gpu" falls back to the CPU with a
    one-line warning when no GPU is present. Returns "cpu" or "gpu".
    """
    import taichi as ti

    if _STATE["arch"] is not None:
        return _STATE["arch"]
    if arch not in ("cpu", "gpu", "auto"):
        from .errors import UserError

        raise UserError(f"--arch: expected one of cpu, gpu, auto, got {arch!r}")
    use_gpu = False
    if arch in ("gpu", "auto"):
        use_gpu = _has_gpu()
        if not use_gpu and arch == "gpu":
            print("taichirod: warning: no GPU found (CUDA, Vulkan or Metal): running on the CPU", file=sys.stderr)
    kwargs = dict(default_fp=ti.f64, default_ip=ti.i32, offline_cache=True, log_level=ti.WARN)
    cache = os.environ.get("TAICHIROD_CACHE")
    if cache:
        kwargs["offline_cache_file_path"] = cache
    with contextlib.redirect_stdout(io.StringIO()):   # ti.init prints its arch to stdout
        ti.init(arch=ti.gpu if use_gpu else ti.cpu, **kwargs)
    _STATE["arch"] = "gpu" if use_gpu else "cpu"
    return _STATE["arch"]


@contextlib.contextmanager
def lean_compile():
    """Compile the kernels launched inside without Taichi's advanced IR
    optimisations. The implicit step is one large kernel: those passes take
    ~25 s on it (superlinear in its size) and make it no faster (measured:
    the same steps/s). The switch is read when a kernel is compiled, so the
    other kernels (RK4 included, bit-for-bit) keep the default passes."""
    import taichi as ti

    cfg = ti.lang.impl.current_cfg()
    old = cfg.advanced_optimization
    cfg.advanced_optimization = False
    try:
        yield
    finally:
        cfg.advanced_optimization = old
