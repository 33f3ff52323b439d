"""The XLA CPU compiler setting the package chooses: the earlier fusion emitters, which
compile the package's programs faster (docs/usage.md, "Compile time").

XLA's CPU backend (jaxlib 0.10) compiles each fused computation with its MLIR "fusion
emitters" by default. The package's programs are hundreds of small fusions inside while
loops (diffrax's adaptive solves and their checkpointed reverse passes, the barrier's small
factorizations), and for those the emitters that XLA keeps behind
`--xla_cpu_use_fusion_emitters=false` compile markedly faster with the same results. Measured
on the 2-core development machine, back to back (experiments/benchmarks/compile.py
--emitters records the user-facing rows): tests/test_compile_once.py plus test_sim_closed_loop.py 255 / 204
user-s with XLA's default against 156 / 140 with this setting; a certified refine's
rollout gradient compiled in 8.9 s against 5.5 s, its results equal to 3e-17 relative.

So `configure`, called when JAX is first configured (`tsfm_jax._config`, before JAX's
backends start as long as nothing has computed yet: XLA reads XLA_FLAGS once, when they do),
appends that flag to XLA_FLAGS, except:

- `TSFM_JAX_FAST_COMPILE=0` in the environment: XLA's default emitters;
- XLA_FLAGS already names `xla_cpu_use_fusion_emitters`: the user's choice is kept;
- `JAX_DISABLE_MOST_OPTIMIZATIONS` on (XLA's cheap compile): with both, the fixed-step
  integrator's reverse pass through a split batch came out wrong by 5e-7 relative
  (tests/test_sim_split.py's gradients against the default emitters, which agree to 4e-16;
  with XLA's optimizations on, the earlier emitters agree to 2e-16), so the two are not
  combined;
- jaxlib outside the releases where this was measured (`JAXLIB`): XLA aborts the process on
  a flag it does not know, so the flag is set only where it exists.

If JAX's backends are already running when tsfm_jax is imported, the flag changes nothing in
this process (XLA has read its flags); processes started from it inherit XLA_FLAGS as set,
like a notebook kernel's or a `tsfm-jax` subprocess's. GPU and TPU backends ignore the flag:
it concerns the CPU backend only.
"""

from __future__ import annotations

import os

ENV = "TSFM_JAX_FAST_COMPILE"
FLAG = "--xla_cpu_use_fusion_emitters=false"
#: jaxlib (major, minor) releases where FLAG exists and was measured
JAXLIB = ((0, 10),)


def _jaxlib_version() -> tuple[int, int] | None:
    try:
        import jaxlib

        major, minor = str(jaxlib.__version__).split(".")[:2]
        return int(major), int(minor)
    except (ImportError, ValueError, AttributeError):
        return None


def from_environment() -> bool:
    """$TSFM_JAX_FAST_COMPILE as a switch (unset: on); ValueError naming the variable when it
    is neither 0 nor 1. Needs no JAX: checked at `import tsfm_jax`."""
    env = os.environ.get(ENV, "").strip()
    if env not in ("", "0", "1"):
        raise ValueError(f"{ENV}: must be 0 (XLA's default CPU emitters) or 1, got {env!r}")
    return env != "0"


def _cheap_compile() -> bool:
    """JAX_DISABLE_MOST_OPTIMIZATIONS on, as JAX's config has it (JAX reads the variable at
    import; `configure` runs once JAX is imported)."""
    import jax

    return bool(jax.config.values.get("jax_disable_most_optimizations", False))


def wanted() -> bool:
    """Whether `configure` would add FLAG (module docstring): switched on, not the user's own
    choice, not XLA's cheap compile, a jaxlib where the flag is known to exist."""
    if not from_environment():
        return False
    if "xla_cpu_use_fusion_emitters" in os.environ.get("XLA_FLAGS", ""):
        return False
    if _cheap_compile():
        return False
    return _jaxlib_version() in JAXLIB


def configure() -> bool:
    """Append FLAG to XLA_FLAGS (module docstring); True when it was appended."""
    if not wanted():
        return False
    flags = os.environ.get("XLA_FLAGS", "").strip()
    os.environ["XLA_FLAGS"] = f"{flags} {FLAG}".strip()
    return True
