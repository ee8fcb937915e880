"""The fast kernel's machine code, saved once numba has it and loaded by later processes without
importing numba. ``import numba`` alone is 0.15-0.2 s of a process (every typing and lowering module),
more than the replay of a typical log; running code that numba compiled needs only llvmlite's linker
and numba's three C extensions (its helper functions, the NRT allocator, the function wrapper).

The image is the object code of numba's own cache entry (the same machine code, so the same bits
out), with the names of its Python entry point and Environment and the exact argument types it was
compiled for. It is used only when everything it depends on is unchanged: the kernel's sources, the
Python, numba's and llvmlite's files, the CPU, and no NUMBA_* setting; and only for arguments of those
exact types. Anything else returns None and the caller runs numba as ever (which saves a new image)."""

from __future__ import annotations

import contextlib
import importlib
import importlib.machinery
import importlib.util
import marshal
import os
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

_HERE = Path(__file__).resolve().parent
# What the compiled code depends on: the kernel, the codes it compares against, its argument types.
_SOURCES = ("_fast_kernel.py", "codes.py", "kernel_args.py")
_FORMAT = 2
_EXTENSIONS = ("_helperlib", "core.runtime._nrt_python", "_dynfunc")
# The installed files that identify a numba and an llvmlite (a reinstall or upgrade rewrites them).
_INSTALLED = {
    "numba": ("__init__.py", "_version.py", "_helperlib.*", "_dynfunc.*", "core/runtime/_nrt_python.*"),
    "llvmlite": ("__init__.py", "_version.py", "binding/libllvmlite.*"),
}
_loaded: dict[str, tuple[Callable[..., Any], tuple] | None] = {}


def signature(value: Any) -> Any:
    """The exact type of an argument as the compiled code takes it: arrays by dtype, dimensions,
    contiguity, alignment and writability; tuples element by element; scalars by their Python type."""
    if isinstance(value, tuple):
        return (type(value).__qualname__, tuple(signature(v) for v in value))
    if type(value) is np.ndarray:
        f = value.flags
        return ("array", value.dtype.str, value.ndim, f.c_contiguous, f.f_contiguous, f.aligned, f.writeable)
    return type(value).__qualname__


def _dependencies() -> tuple | None:
    """Everything the image is valid for, or None (numba or llvmlite not installed, NUMBA_* set)."""
    if any(k.startswith("NUMBA_") for k in os.environ):
        return None  # numba's settings (cache dir, CPU, optimisation) change what it compiles
    sources = tuple((_HERE / name).read_bytes() for name in _SOURCES)
    files = []
    for package, names in _INSTALLED.items():
        spec = importlib.util.find_spec(package)
        if spec is None or spec.origin is None:
            return None
        root = Path(spec.origin).parent
        for name in names:
            found = sorted(root.glob(name))
            if not found:
                return None
            files += [(str(f), f.stat().st_size, f.stat().st_mtime_ns) for f in found]
    return (_FORMAT, sys.version, sources, tuple(files))


def _llvmlite() -> Any:
    return importlib.import_module("llvmlite.binding")  # (untyped: no stubs, no py.typed)


def _host() -> tuple:
    ll = _llvmlite()
    return (ll.get_process_triple(), ll.get_host_cpu_name(), ll.get_host_cpu_features().flatten())


def _paths(name: str) -> list[Path]:
    """Where the image of ``name`` is kept: beside numba's in-tree cache, else the user's cache."""
    file = f"_fast_kernel.{name}.{sys.implementation.cache_tag}.image"
    user = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "ddr_replay"
    return [_HERE / "__pycache__" / file, user / file]


def save(name: str, dispatcher: Any, args: tuple) -> None:
    """Save the image of numba ``dispatcher`` (after a call with ``args`` ran numba's code). Quietly
    nothing where the image would not be exact: several overloads, a cache miss that numba could not
    store, symbols numba resolves at run time, or no writable folder."""
    with contextlib.suppress(Exception):  # an image is an optimisation: never a failure of the run
        deps = _dependencies()
        if deps is None or len(dispatcher.overloads) != 1:
            return
        cres = next(iter(dispatcher.overloads.values()))
        if cres.reload_init or cres.objectmode:
            return
        codegen = cres.target_context.codegen()
        try:
            libdata = cres.library.serialize_using_object_code()
        except RuntimeError:  # loaded from numba's cache: its object code was handed to the linker
            cache = dispatcher._cache
            stored = cache._cache_file.load(cache._index_key(cres.signature.args, codegen))
            if stored is None:
                return
            libdata = stored[0]
        _name, kind, (object_code, shared_bitcode) = libdata
        if kind != "object" or not _resolvable(shared_bitcode):
            return
        image = {
            "deps": deps,
            "host": _host(),
            "magic": codegen.magic_tuple(),
            "signature": tuple(signature(a) for a in args),
            "wrapper": cres.fndesc.llvm_cpython_wrapper_name,
            "env": cres.target_context.get_env_name(cres.fndesc),
            "module": cres.fndesc.modname,
            "object": object_code,
        }
        import tempfile

        for path in _paths(name):
            with contextlib.suppress(OSError):
                path.parent.mkdir(parents=True, exist_ok=True)
                fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
                try:
                    if hasattr(os, "fchmod"):  # (a cache as numba's: readable by all)
                        os.fchmod(fd, 0o644)
                    with os.fdopen(fd, "wb") as f:
                        marshal.dump(image, f)  # (plain values only: nothing runs when read)
                    os.replace(tmp, path)
                finally:
                    with contextlib.suppress(FileNotFoundError):
                        os.unlink(tmp)
                return


def load(name: str) -> tuple[Callable[..., Any], tuple] | None:
    """(the compiled entry point of ``name``, the argument types it takes), or None when there is no
    valid image (the caller runs numba). Loaded once per process."""
    if name not in _loaded:
        _loaded[name] = None
        with contextlib.suppress(Exception):
            _loaded[name] = _load(name)
    return _loaded[name]


def _load(name: str) -> tuple[Callable[..., Any], tuple] | None:
    if "numba" in sys.modules:
        return None  # numba is set up already: its own dispatch costs nothing more
    deps = _dependencies()
    if deps is None:
        return None
    image = None
    for path in _paths(name):
        with contextlib.suppress(OSError), path.open("rb") as f:
            image = marshal.load(f)
            break
    if image is None or image["deps"] != deps or image["host"] != _host():
        return None
    ll = _llvmlite()
    helper, nrt, dynfunc = (_extension(e) for e in _EXTENSIONS)
    _add_symbols(ll, helper, nrt, dynfunc)
    ll.initialize_native_target()
    ll.initialize_native_asmprinter()
    triple, cpu, features = image["magic"]
    # numba's JIT target machine (JITCPUCodegen): the engine only links the object code it made
    target = ll.Target.from_triple(triple)
    reloc = "static" if target.name.startswith("x86") else "pic" if target.name.startswith("ppc") else "default"
    tm = target.create_target_machine(cpu=cpu, features=features, reloc=reloc, codemodel="jitdefault", jit=True)
    module = ll.parse_assembly("")
    module.triple = triple
    engine = ll.create_mcjit_compiler(module, tm)
    engine.add_object_file(ll.ObjectFileRef.from_data(image["object"]))
    engine.finalize_object()
    address = engine.get_function_address(image["wrapper"])
    env_address = engine.get_global_value_address(image["env"])
    if not address or not env_address:
        return None
    import ctypes

    env = dynfunc.Environment({"__name__": image["module"]})  # (nopython code reads no globals)
    fn = dynfunc.make_function(sys.modules[__name__], name, f"compiled {name}", address, env, (engine, tm, module))
    (ctypes.c_void_p * 1).from_address(env_address)[0] = id(env)
    _keep.append((engine, env, fn))
    return fn, image["signature"]


_keep: list[tuple] = []  # the linked code and its Environment live as long as the process


def _extension(name: str) -> Any:
    """numba's C extension ``numba.NAME`` without numba's package (whose import is the cost avoided).
    Registered under its own name, so that a later ``import numba`` uses this one module."""
    full = f"numba.{name}"
    if full in sys.modules:
        return sys.modules[full]
    spec = importlib.util.find_spec("numba")
    assert spec is not None and spec.origin is not None
    *folders, leaf = name.split(".")
    folder = Path(spec.origin).parent.joinpath(*folders)
    suffixes = importlib.machinery.EXTENSION_SUFFIXES
    file = next(folder / (leaf + s) for s in suffixes if (folder / (leaf + s)).is_file())
    loader = importlib.machinery.ExtensionFileLoader(full, str(file))
    module_spec = importlib.util.spec_from_file_location(full, file, loader=loader)
    assert module_spec is not None
    module = importlib.util.module_from_spec(module_spec)
    loader.exec_module(module)
    sys.modules[full] = module
    return module


def _symbols(helper: Any, nrt: Any, dynfunc: Any) -> dict[str, int]:
    """The symbols numba gives the linker (numba.core.base._load_global_helpers and NRT's set-up)."""
    import builtins

    out = {"_Py_NoneStruct": id(None)}
    for table in (helper.c_helpers, dynfunc.c_helpers):
        out.update({"numba_" + py_name: address for py_name, address in table.items()})
    for obj in builtins.__dict__.values():
        if isinstance(obj, type) and issubclass(obj, BaseException):
            out[f"PyExc_{obj.__name__}"] = id(obj)
    for py_name, address in nrt.c_helpers.items():
        out[py_name if py_name.startswith("_") else "NRT_" + py_name] = address
    return out


def _add_symbols(ll: Any, helper: Any, nrt: Any, dynfunc: Any) -> None:
    nrt.memsys_use_cpython_allocator()
    for name, address in _symbols(helper, nrt, dynfunc).items():
        ll.add_symbol(name, address)


def _resolvable(shared_bitcode: bytes) -> bool:
    """Whether every function and variable the code declares is one the loader gives the linker
    (``_symbols``) or one the process has (Python's C API, the C library): a symbol the linker cannot
    resolve ends the process there, it raises nothing. (Those numba resolves at run time, or compiles
    for the runtime itself, are neither: numba keeps such code.)"""
    import ctypes

    module = _llvmlite().parse_bitcode(shared_bitcode)
    declared = {f.name for f in module.functions if f.is_declaration}
    declared |= {g.name for g in module.global_variables if g.is_declaration}
    given = _symbols(*(_extension(e) for e in _EXTENSIONS))
    process = ctypes.CDLL(None)
    return all(n.startswith("llvm.") or n in given or hasattr(process, n) for n in declared)
