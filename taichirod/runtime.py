"""Taichi is initialised once per process (f64, offline cache on)."""

from __future__ import annotations

import ast
import contextlib
import ctypes
import io
import os
import sys
import textwrap

import numpy as np
import taichi as ti
from taichi.lang import impl, kernel_impl
from taichi.lang.ast import ast_transformer_utils
from taichi.types import primitive_types, template

from .errors import UserError

_STATE = {"arch": None}


def _has_gpu() -> bool:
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
    if _STATE["arch"] is not None:
        return _STATE["arch"]
    if arch not in ("cpu", "gpu", "auto"):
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
    if not os.environ.get("TAICHIROD_KERNEL_DEBUG"):
        lean_frontend()
    _STATE["arch"] = "gpu" if use_gpu else "cpu"
    return _STATE["arch"]


def lean_frontend() -> bool:
    """Make Taichi's Python front end cheaper; returns whether it applied.

    Taichi walks a kernel's Python AST in every process, even when its
    compiled module comes from the offline cache, and every inlined
    `ti.func` call is walked anew. Two costs of that walk do no work for a
    run (measured on the implicit step's kernel: about half of the walk):
    the source-position text it builds for every AST node (the source line
    wrapped by `textwrap`, with a caret line under the node), kept only for
    error messages, and re-reading each function's source at every call
    site. The first keeps the file, line and function of each node (the
    caret lines are dropped); the second reads a function's source once.
    Set TAICHIROD_KERNEL_DEBUG=1 for Taichi's full messages. Applies to
    Taichi 1.7 only (the internals it replaces), and is skipped otherwise."""
    if tuple(ti.__version__[:2]) != (1, 7) or getattr(kernel_impl, "_taichirod_lean", False):
        return getattr(kernel_impl, "_taichirod_lean", False)
    original = kernel_impl._get_tree_and_ctx
    sources = {}

    def get_pos_info(self, node):
        return f'File "{self.file}", line {node.lineno + self.lineno_offset}, in {self.func.func.__name__}:\n'

    def get_tree_and_ctx(self, excluded_parameters=(), is_kernel=True, arg_features=None, args=None,
                         ast_builder=None, is_real_function=False):
        func = self.func
        if func not in sources:
            file = kernel_impl.getsourcefile(func)
            src, start_lineno = kernel_impl.getsourcelines(func)
            src = [textwrap.fill(line, tabsize=4, width=9999) for line in src]
            sources[func] = (file, src, start_lineno, textwrap.dedent("\n".join(src)))
        file, src, start_lineno, text = sources[func]
        tree = ast.parse(text)
        tree.body[0].decorator_list = []
        global_vars = kernel_impl._get_global_vars(func)
        if is_kernel or is_real_function:
            for i in self.template_slot_locations:
                global_vars[self.arguments[i].name] = args[i]
        return tree, ast_transformer_utils.ASTTransformerContext(
            excluded_parameters=excluded_parameters, is_kernel=is_kernel, func=self, arg_features=arg_features,
            global_vars=global_vars, argument_data=args, src=src, start_lineno=start_lineno, file=file,
            ast_builder=ast_builder, is_real_function=is_real_function)

    get_tree_and_ctx.__wrapped__ = original
    ast_transformer_utils.ASTTransformerContext.get_pos_info = get_pos_info
    kernel_impl._get_tree_and_ctx = get_tree_and_ctx
    kernel_impl._taichirod_lean = True
    return True


@contextlib.contextmanager
def lean_compile():
    """Compile the kernels launched inside with Taichi's advanced IR
    optimisations but without its control-flow-graph pass. The implicit
    step is one large kernel: the CFG pass is superlinear in its size
    (≈ 30 s of a cold compile) and all of the IR passes off leave LLVM
    twice the IR to turn into machine code at every process's first launch
    (3.75 against 1.68 MB cached, twice the first-launch time). The switches
    are read when a kernel is compiled, so the other kernels (RK4 included,
    bit-for-bit) keep Taichi's default passes."""
    cfg = ti.lang.impl.current_cfg()
    old = cfg.advanced_optimization, cfg.cfg_optimization
    cfg.advanced_optimization, cfg.cfg_optimization = True, False
    try:
        yield
    finally:
        cfg.advanced_optimization, cfg.cfg_optimization = old


class Launcher:
    """Repeated launches of one kernel with the same arrays, at the cost of
    the launch itself.

    Taichi's Python launch path looks up the kernel's specialisation and sets
    every argument at each call: ≈ 0.1–0.2 ms with eight arrays, more than a
    small rod's step. Here the arrays are set once into a kept launch
    context and each call sets only the scalar arguments. The first call
    goes through Taichi (it compiles); later ones through the kept context.
    `Launcher(kernel, args)`: `args` holds every argument in order (arrays
    and template values) with None in each scalar's place. Falls back to the plain call where
    Taichi's internals differ from the 1.7 ones it uses."""

    def __init__(self, kernel, args):
        self.kernel = kernel
        self.args = tuple(args)
        self.ready = None          # None: not built yet; False: plain calls only

    def _full(self, scalars):
        it = iter(scalars)
        return tuple(next(it) if a is None else a for a in self.args)

    def _build(self, full):
        if tuple(ti.__version__[:2]) != (1, 7):
            return False
        prim = self.kernel._primal
        key = prim.ensure_compiled(*full)
        t_kernel = prim.compiled_kernels[key]
        ctx = t_kernel.make_launch_context()
        slots, arrays, j = [], [], 0
        for a, arg in zip(full, prim.arguments):
            if isinstance(arg.annotation, template):
                continue
            if isinstance(a, ti.lang._ndarray.Ndarray):
                arrays.append(((j,), a.arr))
            elif id(arg.annotation) in primitive_types.real_type_ids:
                slots.append((j, ctx.set_arg_float, float))
            elif id(arg.annotation) in primitive_types.integer_type_ids:
                slots.append((j, ctx.set_arg_int, int))
            else:
                return False
            j += 1
        if len(slots) != sum(a is None for a in self.args) or prim.has_print:
            return False
        ret = prim.return_type
        if ret is not None and (len(ret) != 1 or ret[0] not in (ti.f64, ti.i32)):
            return False
        prog = impl.get_runtime().prog
        self.ctx, self.slots, self.arrays, self.prog = ctx, slots, arrays, prog
        self.data = prog.compile_kernel(prog.config(), prog.get_device_caps(), t_kernel)
        self.ret = None if ret is None else (ctx.get_struct_ret_float if ret[0] == ti.f64 else ctx.get_struct_ret_int)
        self.sync = kernel_impl.runtime_ops.sync
        return True

    def __call__(self, *scalars):
        if not self.ready:
            full = self._full(scalars)
            out = self.kernel(*full)
            if self.ready is None:
                try:
                    self.ready = self._build(full)
                except Exception:  # noqa: BLE001 - Taichi's internals differ: keep the plain path
                    self.ready = False
            return out
        ctx = self.ctx
        for index, arr in self.arrays:        # set at every launch: a launch consumes them
            ctx.set_arg_ndarray(index, arr)
        for (j, setter, cast), value in zip(self.slots, scalars):
            setter((j,), cast(value))
        self.prog.launch_kernel(self.data, self.ctx)
        if self.ret is None:
            return None
        self.sync()
        return self.ret((0,))


# -- host views of CPU arrays ------------------------------------------------------------------
_HOST_DTYPES = {"f64": np.float64, "i32": np.int32, "f32": np.float32}


def host_view(arr) -> np.ndarray | None:
    """A NumPy array over a Taichi ndarray's own memory, or None where there
    is no such view (a GPU, or Taichi internals other than 1.7's).

    On the CPU an ndarray lives in host memory: reading and writing it
    through a view costs a memcpy, where `to_numpy`/`from_numpy` launch a
    kernel each (≈ 0.12 ms per call, and a first launch of ≈ 0.03 s per kind
    of array in every process). Kernels run to completion before their
    launch returns on the CPU; `read`/`write` still sync first."""
    if _STATE["arch"] != "cpu":
        return None
    cached = getattr(arr, "_taichirod_view", False)
    if cached is not False:
        return cached
    view = None
    try:
        if tuple(ti.__version__[:2]) == (1, 7):
            dtype = _HOST_DTYPES.get(str(arr.dtype))
            shape = tuple(int(k) for k in arr.arr.total_shape())
            per_element = int(np.prod([int(k) for k in arr.arr.element_shape()], dtype=np.int64))
            if dtype is not None and arr.arr.element_size() == np.dtype(dtype).itemsize * per_element:
                ptr = impl.get_runtime().prog.get_ndarray_data_ptr_as_int(arr.arr)
                count = int(np.prod(shape))
                if ptr and count:
                    buf = (ctypes.c_byte * (count * np.dtype(dtype).itemsize)).from_address(ptr)
                    view = np.frombuffer(buf, dtype=dtype).reshape(shape)
    except Exception:  # noqa: BLE001 - Taichi's internals differ: use its own copies
        view = None
    try:
        arr._taichirod_view = view
    except AttributeError:
        pass
    return view


def read(arr) -> np.ndarray:
    """A NumPy copy of a Taichi ndarray (`to_numpy`, through `host_view` on the CPU)."""
    view = host_view(arr)
    if view is None:
        return arr.to_numpy()
    ti.sync()
    return view.copy()


def write(arr, values) -> None:
    """Set a Taichi ndarray from a NumPy array of its shape (`from_numpy`, through `host_view` on the CPU)."""
    view = host_view(arr)
    if view is None:
        arr.from_numpy(np.ascontiguousarray(values))
        return
    values = np.asarray(values)
    if values.shape != view.shape:
        raise ValueError(f"expected an array of shape {view.shape}, got {values.shape}")
    ti.sync()
    view[...] = values


def fill(arr, value) -> None:
    """Set every element of a Taichi ndarray to `value` (`fill`, through `host_view` on the CPU)."""
    view = host_view(arr)
    if view is None:
        arr.fill(value)
        return
    ti.sync()
    view[...] = value
