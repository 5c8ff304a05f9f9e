"""Plug-in kinds and the compile-time dispatch that makes them parameters of the one loop.

Two registries, both filled by decorators in the kind's own module:

- `CONFIGS[section][name]`: the frozen config dataclass of a kind ("observer" "gpi" ->
  `observers.gpi.GPIConfig`). The scenario loader picks the class by the section's `kind`.
- compiled implementations of *generic kernels*: a generic kernel (e.g.
  `observers.estimate`) is a Python stub made callable from numba with `generic`; a kind
  supplies its implementation for its own bundle type with `implement(generic, Bundle)`.
  A bundle is a namedtuple class owned by the kind (the arrays its kernels read), so numba
  resolves the call when it types the loop: the loop is compiled (and cached on disk) once
  per combination of bundle types, never branches on a kind code, and never imports a
  kind's module. An implementation registered for `None` is the default for any bundle.

Measured (benchmarks/README.md): dispatcher-typed (first-class function) arguments are
re-compiled in every process (numba cannot cache them), whereas namedtuple-typed dispatch
loads from the cache and inlines exactly like a direct call.
"""

from __future__ import annotations

import inspect
from collections import namedtuple

from numba import config as numba_config
from numba import types
from numba.extending import intrinsic, overload

from .errors import ConfigError

CONFIGS: dict[str, dict[str, type]] = {}
_WORK: dict[tuple[str, tuple], dict] = {}  # (kernel, classes) -> {scratch name: declaration}

# What a scratch declaration is evaluated on: the number of joints and of model
# parameters, the robot's task sizes (rows of J, floats of the tool pose), and the robot's and the surface's bundles (so that a composite kernel can
# add what the kernels it calls declare, with `work_of`).
WorkContext = namedtuple("WorkContext", "n n_params task_dim pose_size robot surface")

# Options of the compiled implementations of generic kernels (and of the loop itself):
# without numba's reference counting (NRT). With it, every array view a kernel takes
# (`work[o:o + n]`, a reshape, an array in a bundle) costs an NRT_incref/NRT_decref call
# pair that LLVM may not remove or move (numba marks them noinline): about 300 call sites
# in the A465's loop, each a barrier for the registers of the float code around it
# (benchmarks/README.md, issue 11). The rule that makes it safe: an implementation does
# not allocate (numba refuses to compile one that does) and never returns an array it was
# given or a view of one unless it is `borrow.borrowed` (no reference to count).
NO_NRT = {"cache": True, "error_model": "numpy", "_nrt": False}


@intrinsic
def _inline_into_callers(typingctx):
    """Called first in a compiled function: mark that function `alwaysinline` for LLVM.

    An implementation of a generic kernel is compiled apart (numba's IR inlining of
    overloads loses stores, see `generic`) and LLVM inlines it into the loop only if its
    cost model says so; a large one (the A465's RK4 step, the adaptive hybrid law, the GPI
    update) stays a call whose ~90 scalar arguments and status check hide the caller's
    values from the optimiser: 65 ns per step for the A465's RK4 step alone, 440 against
    377 ns called directly (issue 11, benchmarks/README.md).
    """
    def codegen(context, builder, signature, args):
        function = builder.function
        function.attributes.discard("noinline")
        function.attributes.add("alwaysinline")
        return context.get_dummy_value()

    return types.none(), codegen


# plain Python (NUMBA_DISABLE_JIT=1) has nothing to inline
inline_into_callers = (lambda: None) if numba_config.DISABLE_JIT else _inline_into_callers
_IMPLEMENTATIONS: dict[tuple[str, object], object] = {}


def register(section: str, name: str):
    """Class decorator: the config dataclass of kind `name` in scenario section `section`."""

    def add(cls):
        CONFIGS.setdefault(section, {})[name] = cls
        cls.KIND = name
        return cls

    return add


def config_class(section: str, name, field: str | None = None) -> type:
    """The registered config class of `name` in `section`, or a ConfigError naming the field."""
    known = CONFIGS.get(section, {})
    if isinstance(name, str) and name in known:
        return known[name]
    raise ConfigError(field or f"{section}.kind", name,
                      f"allowed: {', '.join(repr(k) for k in known)}")


def owner_of(section: str, key: str) -> str | None:
    """The kind of `section` whose config has a field `key` (None if none has)."""
    for name, cls in CONFIGS.get(section, {}).items():
        if key in cls.__dataclass_fields__:
            return name
    return None


def _lookup(key, classes):
    """The registry key of the implementation of kernel `key` for these bundle classes:
    exact, then (for several) one for the last class alone (None, ..., class), then with the
    trailing ones replaced by None (any), down to all None. The second is a surface's own
    kernel for any robot (m > 1 constraints, `surfaces_groove`), which must win over a
    robot's kernel for any (m = 1) surface."""
    k = len(classes)
    tried = [tuple(classes[:cut]) + (None,) * (k - cut) for cut in range(k, -1, -1)]
    if k > 1 and classes[-1] is not None:
        tried.insert(1, (None,) * (k - 1) + (classes[-1],))
    for found in tried:
        if (key, found) in _IMPLEMENTATIONS:
            return (key, found)
    return None


def _bundle_class(ty):
    if isinstance(ty, types.BaseNamedTuple):
        return ty.instance_class
    return None


def generic(stub, dispatch_on=(0,), inline: str = "never", nrt: bool = False):
    """Make the Python function `stub` a generic kernel, dispatched at compile time on the
    types of its arguments at positions `dispatch_on` (kinds' bundles).

    An implementation is looked up for the bundle classes at those positions, then with the
    trailing ones replaced by None (any), down to all None (the default).
    nrt=True: implementations keep numba's reference counting (for a kernel that returns
    an array view, e.g. `robots.interface.at`, which returns it `borrow.borrowed`).
    """
    key = stub.__qualname__ + "@" + stub.__module__
    names = list(inspect.signature(stub).parameters)
    positions = tuple(dispatch_on)

    def pick(args):
        found = _lookup(key, [_bundle_class(args[i]) for i in positions])
        return None if found is None else _IMPLEMENTATIONS[found]

    # numba wants the typing function to have the stub's own parameter names
    namespace = {"pick": pick}
    exec(f"def typer({', '.join(names)}):\n    return pick(({', '.join(names)},))", namespace)
    # error_model="numpy" as the kernels: an implementation that cannot raise spares its
    # callers the reference counting of the arrays they pass. _nrt=False: no reference
    # counting at all inside an implementation (see NO_NRT)
    overload(stub, jit_options=dict(NO_NRT, _nrt=True) if nrt else NO_NRT,
             inline=inline)(namespace["typer"])
    if numba_config.DISABLE_JIT:  # plain Python (debugging, benchmarks/opcount.py): dispatch
        # on the bundles' classes at each call, as the compiler does once when it types
        def dispatch(*args):
            found = _lookup(key, [type(args[i]) if hasattr(type(args[i]), "_fields") else None
                                  for i in positions])
            return _IMPLEMENTATIONS[found](*args)

        dispatch.__name__, dispatch.__qualname__ = stub.__name__, stub.__qualname__
        dispatch.__doc__, dispatch.__module__ = stub.__doc__, stub.__module__
        stub = dispatch
    stub._generic_key = key
    stub._dispatch_arity = len(positions)
    return stub


def generic_on(*positions, inline: str = "never", nrt: bool = False):
    """Decorator form of `generic` dispatching on the arguments at `positions`."""
    return lambda stub: generic(stub, dispatch_on=positions, inline=inline, nrt=nrt)


def implement(stub, *bundle_classes, work=None):
    """Decorator: `impl` (a Python function with the stub's parameter names) is the
    compiled implementation of the generic kernel `stub` for the given bundle classes
    (fewer than the stub dispatches on, or None: any).

    work: the implementation's scratch declaration, the floats it uses (itself and in the
    kernels it passes scratch to) as a function of a `WorkContext`: one function for the
    array named `work` (a bundle's field or the kernel's argument), or a dict {field name:
    function} for several. The kernels do not check bounds (numba), so `loop.check_scratch`
    refuses at prepare a bundle whose arrays are smaller than what its kernels declare.
    """
    if len(bundle_classes) > stub._dispatch_arity:  # it would never be picked
        raise TypeError(f"{stub.__name__} dispatches on {stub._dispatch_arity} bundle(s), "
                        f"not {len(bundle_classes)}")
    classes = tuple(bundle_classes) + (None,) * (stub._dispatch_arity - len(bundle_classes))

    def add(impl):
        _IMPLEMENTATIONS[(stub._generic_key, classes)] = impl
        if work is not None:
            _WORK[(stub._generic_key, classes)] = work if isinstance(work, dict) else {"work": work}
        return impl

    return add


def work_of(stub, context, *bundles, field="work") -> int:
    """Floats of scratch `field` that the implementation of `stub` the loop compiles for
    `bundles` (the arguments it dispatches on) declares in `context`; 0 if it declares none."""
    found = _lookup(stub._generic_key, [type(b) for b in bundles])
    declared = _WORK.get(found, {}).get(field) if found is not None else None
    return 0 if declared is None else int(declared(context))


def implementation(stub, *bundle_classes):
    """The Python implementation registered for exactly these classes, or None."""
    classes = tuple(bundle_classes) + (None,) * (stub._dispatch_arity - len(bundle_classes))
    return _IMPLEMENTATIONS.get((stub._generic_key, classes))


def _refuse_foreign(section, kind, cls, data):
    """ConfigError for the first key of `data` that is not a field of `cls` (naming the kind
    it belongs to, if any)."""
    fields = cls.__dataclass_fields__
    for key, value in data.items():
        if key in fields:
            continue
        owner = owner_of(section, key)
        if owner is not None:
            raise ConfigError(f"{section}.{key}", value,
                              f"a setting of {section} kind '{owner}', not of '{kind}'")
        import difflib
        close = difflib.get_close_matches(str(key), list(fields), n=1)
        hint = f"did you mean '{section}.{close[0]}'?" if close else \
            f"known keys: {', '.join(fields)}"
        raise ConfigError(f"{section}.{key}", value, f"unknown key; {hint}")


class KindConfig:
    """Base of the config dataclasses of a section with kinds (observer, controller).

    `SECTION` names the section, `DEFAULT_KIND` its default. Calling the section's base
    class (or any kind's class) with `kind=...` gives an instance of that kind's registered
    class; settings that kind does not have are refused with a ConfigError naming the kind
    they belong to. Every subclass validates its own fields in `__post_init__`.
    """

    SECTION = ""
    DEFAULT_KIND = ""

    def __new__(cls, *args, **kwargs):
        kind = kwargs.get("kind")
        if kind is None:
            if getattr(cls, "KIND", None) is not None:
                return object.__new__(cls)
            kind = cls.DEFAULT_KIND
        target = config_class(cls.SECTION, kind)
        if target is cls:
            return object.__new__(cls)
        _refuse_foreign(cls.SECTION, kind, target, kwargs)
        obj = object.__new__(target)
        if not isinstance(obj, cls):  # Python calls __init__ only on instances of cls
            obj.__init__(*args, **kwargs)
        return obj


def with_kind(config, kind, **changes):
    """`config` as kind `kind`: the settings both kinds have are kept, `changes` applied."""
    import dataclasses
    target = config_class(config.SECTION, kind)
    keep = {f.name: getattr(config, f.name) for f in dataclasses.fields(config)
            if f.name in target.__dataclass_fields__ and f.name != "kind"}
    keep.update(changes)
    return target(kind=kind, **keep)
