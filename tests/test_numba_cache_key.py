"""The numba cache is keyed on the kernel sources (sensorless._numba_cache).

numba re-validates a cached function against its own file only, so an edit to a kernel it
calls from another module must change the cache folder. The key is a hash of the modules
that define compiled code, not of every file: an edit to a plot helper keeps the cache.
Checked three ways: the key of a copy of the package under edits; an end-to-end run of
a cached caller whose callee in another module is edited (with the control that the stale
code would run if the folder were kept); and every compiled function of the package reads
its globals only from kernel sources (a constant numba freezes into compiled code from an
unkeyed module would go stale).
"""

from __future__ import annotations

import ast
import importlib
import inspect
import os
import pkgutil
import shutil
import subprocess
import sys
import textwrap
import types
from pathlib import Path

import pytest

import sensorless
from sensorless import _numba_cache

PACKAGE = Path(sensorless.__file__).parent


def test_the_key_follows_kernel_sources_only(tmp_path):
    copy = tmp_path / "sensorless"
    shutil.copytree(PACKAGE, copy, ignore=shutil.ignore_patterns("__pycache__"))
    key = _numba_cache.source_hash(copy)
    assert key == _numba_cache.source_hash(PACKAGE)
    names = {p.relative_to(copy).as_posix() for p in _numba_cache.kernel_sources(copy)}
    # the loop, a kind registered through kinds.implement (no numba import) and a robot
    assert {"loop.py", "controllers/pd_pi.py", "robots/urdf_kernels.py", "linalg.py"} <= names
    assert not names & {"plots.py", "cli.py", "compare.py", "claims.py", "provenance.py"}
    for name in ("plots.py", "cli.py", "compare.py"):  # not compiled: the cache is kept
        (copy / name).write_text((copy / name).read_text() + "\n# an edit\n")
        assert _numba_cache.source_hash(copy) == key, name
    for name in ("linalg.py", "controllers/pd_pi.py"):  # compiled into the loop: a new folder
        edited = (copy / name).read_text()
        (copy / name).write_text(edited + "\n# an edit\n")
        assert _numba_cache.source_hash(copy) != key, name
        (copy / name).write_text(edited)
    assert _numba_cache.source_hash(copy) == key


# A package of its own with the cache module and two kernel modules: `caller.call` (cached)
# calls `callee.value` from another file, and `plots.py` has no compiled code.
PROBE_INIT = "from . import _numba_cache\nFOLDER = _numba_cache.configure()\n"
CALLEE = "from numba import njit\n\n\n@njit(cache=True)\ndef value():\n    return {}\n"
CALLER = textwrap.dedent("""
    from numba import njit

    from .callee import value


    @njit(cache=True)
    def call():
        return value() + 0.5
""")
RUN = "import probe, probe.caller; print(probe.FOLDER); print(probe.caller.call())"


def _run(root, cache):
    env = {k: v for k, v in os.environ.items() if k not in ("NUMBA_DISABLE_JIT", "PYTHONPATH")}
    env.update(PYTHONPATH=str(root), NUMBA_CACHE_DIR=str(cache))
    out = subprocess.run([sys.executable, "-c", RUN], capture_output=True, text=True, env=env,
                         timeout=300, check=True).stdout.split()
    return Path(out[0]), float(out[1])


@pytest.mark.slow  # four Python processes, two compiles
def test_an_edit_to_a_kernel_a_cached_function_calls_is_not_served_stale(tmp_path):
    probe = tmp_path / "probe"
    probe.mkdir()
    shutil.copy(PACKAGE / "_numba_cache.py", probe)
    (probe / "__init__.py").write_text(PROBE_INIT)
    (probe / "caller.py").write_text(CALLER)
    (probe / "callee.py").write_text(CALLEE.format("1.0"))
    (probe / "plots.py").write_text("def plot():\n    return 1\n")
    cache = tmp_path / "cache"
    folder, value = _run(tmp_path, cache)
    assert value == 1.5 and any(folder.rglob("caller.call-*.nbi"))
    (probe / "plots.py").write_text("def plot():\n    return 2\n")
    assert _run(tmp_path, cache) == (folder, 1.5)  # no kernel changed: the same folder
    (probe / "callee.py").write_text(CALLEE.format("2.0"))
    new_folder, value = _run(tmp_path, cache)
    assert new_folder != folder and value == 2.5  # the edit is compiled in
    # control: numba alone would serve the stale caller (its own file is unchanged)
    shutil.rmtree(new_folder)
    shutil.copytree(folder, new_folder)
    assert _run(tmp_path, cache) == (new_folder, 1.5)


def _compiled_functions():
    """(module, Python function) of every function numba compiles from the package: jitted
    functions, overload and intrinsic definitions, and the kinds' implementations."""
    from numba.core.dispatcher import Dispatcher
    from numba.core.extending import _Intrinsic

    from sensorless import kinds

    for info in pkgutil.walk_packages(sensorless.__path__, "sensorless."):
        if not info.name.endswith("__main__"):
            importlib.import_module(info.name)
    found = {}
    for name, module in list(sys.modules.items()):
        if not name.startswith("sensorless"):
            continue
        for value in vars(module).values():
            if isinstance(value, Dispatcher):
                found[value.py_func] = None
            elif isinstance(value, _Intrinsic):
                found[value._defn] = None
    for impl in kinds._IMPLEMENTATIONS.values():
        found[getattr(impl, "py_func", impl)] = None
    return [f for f in found if getattr(f, "__module__", "").startswith("sensorless")]


def _top_level_bindings(path):
    """{name: ('assigned', None) | ('imported', (module, name))} of a module's top level."""
    tree = ast.parse(path.read_text())
    out = {}
    package = ".".join(["sensorless", *path.relative_to(PACKAGE).with_suffix("").parts])
    if path.name != "__init__.py":
        package = package.rpartition(".")[0]
    for node in tree.body:
        if isinstance(node, ast.ImportFrom):
            base = package
            for _ in range(node.level - 1):
                base = base.rpartition(".")[0]
            source = (f"{base}.{node.module}" if node.module else base) if node.level else node.module
            for alias in node.names:
                out[alias.asname or alias.name] = ("imported", (source, alias.name))
        else:
            targets = [t for n in ast.walk(node) if isinstance(n, (ast.Assign, ast.AnnAssign, ast.AugAssign))
                       for t in (n.targets if isinstance(n, ast.Assign) else [n.target])]
            for target in targets:
                for leaf in ast.walk(target):
                    if isinstance(leaf, ast.Name):
                        out.setdefault(leaf.id, ("assigned", None))
    return out


def _names(code):
    names = set(code.co_names)
    for const in code.co_consts:
        if isinstance(const, types.CodeType):
            names |= _names(const)
    return names


@pytest.mark.slow  # imports every module of the package
def test_every_compiled_function_reads_globals_from_kernel_sources_only():
    keyed = {p.resolve() for p in _numba_cache.kernel_sources()}
    functions = _compiled_functions()
    assert len(functions) > 100
    bindings = {}
    wrong = []
    for function in functions:
        path = Path(inspect.getsourcefile(function)).resolve()
        if path not in keyed:
            wrong.append(f"{function.__module__}.{function.__qualname__} is compiled from an unkeyed file")
            continue
        for name in _names(function.__code__):
            if name not in function.__globals__:
                continue  # an attribute name or a builtin
            value = function.__globals__[name]
            if isinstance(value, types.ModuleType):
                origin = getattr(value, "__file__", None)
                if value.__name__.startswith("sensorless") and Path(origin).resolve() not in keyed:
                    wrong.append(f"{function.__qualname__} reads module {value.__name__}")
                continue
            # follow the name through `from X import name` to the module that binds it
            module, attr = function.__module__, name
            while module.startswith("sensorless"):
                file = Path(sys.modules[module].__file__).resolve()
                if file not in keyed:
                    wrong.append(f"{function.__qualname__} reads {attr} from {module}")
                    break
                if file not in bindings:  # parsed once per file (not per name looked up)
                    bindings[file] = _top_level_bindings(file)
                table = bindings[file]
                how, source = table.get(attr, ("assigned", None))
                if how == "assigned":
                    break
                module, attr = source
                if f"{module}.{attr}" in sys.modules:  # `from . import submodule`
                    break
    assert not wrong, "\n".join(wrong)


# Two processes saving new signatures of one cached function at once: numba's save reads the
# index, picks a free data-file name and writes both back. RACE widens that window (a sleep
# between reading and writing the index) and starts both compiles together (a barrier).
RACE = textwrap.dedent("""
    import os, sys, time
    from numba.core import caching
    read = caching.IndexDataCacheFile._load_index
    def slow_read(self):
        index = read(self)
        time.sleep(3.0)  # between reading the index and writing it back
        return index
    caching.IndexDataCacheFile._load_index = slow_read
    import probe
    if os.environ.get("PROBE_NO_LOCK"):  # control: numba's own save, the same folder
        from numba.core import config
        config.CACHE_DIR = os.environ["PROBE_FOLDER"]
    else:
        assert str(probe.FOLDER) == os.environ["PROBE_FOLDER"]
    import probe.kern
    me, other = sys.argv[1], sys.argv[2]
    open(os.path.join(os.environ["PROBE_BARRIER"], me), "w").close()
    while not os.path.exists(os.path.join(os.environ["PROBE_BARRIER"], other)):
        time.sleep(0.05)
    probe.kern.f(1 if me == "int" else 1.0)
""")
PROBE_INIT_CONTROL = ("import os\nfrom . import _numba_cache\n"
                      "FOLDER = None if os.environ.get('PROBE_NO_LOCK') else _numba_cache.configure()\n")
LOADS = ("import os\n"
         "from numba.core import config\n"
         "config.CACHE_DIR = os.environ['PROBE_FOLDER']\n"
         "import probe, probe.kern\n"
         "print(probe.kern.f(1), probe.kern.f(1.0), len(probe.kern.f.stats.cache_hits))")


def _race(tmp_path, lock, script=RACE, roles=(("int", "float"), ("float", "int"))):
    """Run `script` in two processes at once on a fresh cache (with the package's cache
    configuration, or numba's own as the control): (what a third process then loads,
    each racer's stdout)."""
    root = tmp_path / ("locked" if lock else "unlocked")
    probe = root / "probe"
    probe.mkdir(parents=True)
    shutil.copy(PACKAGE / "_numba_cache.py", probe)
    (probe / "__init__.py").write_text(PROBE_INIT_CONTROL)
    (probe / "kern.py").write_text("from numba import njit\n\n\n@njit(cache=True)\ndef f(x):\n    return x + 1\n")
    env = {k: v for k, v in os.environ.items() if k not in ("NUMBA_DISABLE_JIT", "PYTHONPATH")}
    env.update(PYTHONPATH=str(root), NUMBA_CACHE_DIR=str(root / "cache"))
    folder = subprocess.run([sys.executable, "-c", "import probe, sys; print(probe.FOLDER)"],
                            env=env, capture_output=True, text=True, check=True, timeout=300)
    env.update(PROBE_FOLDER=folder.stdout.strip(), PROBE_BARRIER=str(root))
    if not lock:
        env["PROBE_NO_LOCK"] = "1"
    procs = [subprocess.Popen([sys.executable, "-c", script, me, other], env=env,
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
             for me, other in roles]
    said = []
    for proc in procs:
        stdout, stderr = proc.communicate(timeout=300)
        assert proc.returncode == 0, stderr
        said.append(stdout.strip())
    out = subprocess.run([sys.executable, "-c", LOADS], env={**env, "PROBE_NO_LOCK": "1"},
                         capture_output=True, text=True, check=True, timeout=300).stdout.split()
    return out, said


@pytest.mark.slow  # six Python processes
def test_concurrent_saves_keep_every_signature(tmp_path):
    assert _race(tmp_path, lock=True)[0] == ["2", "2.0", "2"]  # both loaded from the cache
    # control: without the lock one save overwrites the other's index entry (and data file)
    assert _race(tmp_path, lock=False)[0][2] != "2"


# Two processes asking for one new signature at once (xdist workers needing the same loop,
# the warm-up and a worker): the compile is made 2 s long, so that the second asks while
# the first compiles.
ONCE = textwrap.dedent("""
    import os, sys, time
    from numba.core import compiler
    compile_extra = compiler.compile_extra
    def slow_compile(*args, **kwargs):
        time.sleep(2.0)
        return compile_extra(*args, **kwargs)
    compiler.compile_extra = slow_compile
    import probe
    if os.environ.get("PROBE_NO_LOCK"):  # control: numba's own behaviour, the same folder
        from numba.core import config
        config.CACHE_DIR = os.environ["PROBE_FOLDER"]
    import probe.kern
    me, other = sys.argv[1], sys.argv[2]
    open(os.path.join(os.environ["PROBE_BARRIER"], me), "w").close()
    while not os.path.exists(os.path.join(os.environ["PROBE_BARRIER"], other)):
        time.sleep(0.01)
    probe.kern.f(1.0)
    print("loaded" if probe.kern.f.stats.cache_hits else "compiled")
""")


@pytest.mark.slow  # six Python processes
def test_a_signature_two_processes_need_at_once_is_compiled_once(tmp_path):
    roles = (("a", "b"), ("b", "a"))
    loads, said = _race(tmp_path, lock=True, script=ONCE, roles=roles)
    assert sorted(said) == ["compiled", "loaded"]  # the second waited and loaded it
    assert loads == ["2", "2.0", "1"]  # the third process finds the float signature only
    # control: numba alone compiles it in both
    assert _race(tmp_path, lock=False, script=ONCE, roles=roles)[1] == ["compiled", "compiled"]
