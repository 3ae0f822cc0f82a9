"""Mutation testing of the model's physics terms: is every coefficient pinned by a test?

Each mutation of :data:`MUTATIONS` changes one term of the model in a scratch copy of the
repository (a coefficient scaled by 1.05-1.2, a term dropped or its sign flipped), then runs the
default suite there: ``cargo test --workspace`` first (Rust mutations only), then, if no Rust
test failed, the extension is rebuilt and ``pytest -x`` runs with the physics test files first.
A mutation is *killed* when a test fails; a *survivor* is a term no test pins. The table goes to
``benchmarks/results/mutations.md`` with what killed each mutation: the failing tests of the first
failing Rust test binary, or pytest's first failing test (the raw results
in ``mutations.json``, so that a rerun of some ids updates their rows).

    python benchmarks/mutations.py                 # all mutations (about an hour on 2 cores)
    python benchmarks/mutations.py --only E1 E8    # some of them (merged into the table)
    python benchmarks/mutations.py --list          # the list, without running anything

Not part of CI: one mutation costs an incremental build and up to a full suite run. The scratch
copy (``--scratch``, default ``$TMPDIR/activefiber-mutants``) keeps its own Cargo target
directory between runs; the work tree is never modified. The extension is built with the
``mutants`` Cargo profile (release without LTO, incremental) so that a rebuild takes a minute
rather than three; the tests' tolerances do not depend on LTO.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import subprocess
import sys
import sysconfig
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

from _common import header, write

REPO = Path(__file__).resolve().parents[1]
RESULTS_JSON = REPO / "benchmarks" / "results" / "mutations.json"


@dataclass(frozen=True)
class Mutation:
    id: str
    term: str
    path: str
    edits: tuple  # ((old, new), ...): each old must occur exactly once in the file

    @property
    def rust(self) -> bool:
        return self.path.endswith(".rs")


def m(id, term, path, *edits):
    return Mutation(id, term, path, tuple(edits))


QRHS = "crates/engine/src/qrhs.rs"
STEPPER = "crates/engine/src/stepper.rs"
DOMAIN = "crates/engine/src/domain.rs"
LAGR = "crates/engine/src/lagrangian.rs"
MECH = "crates/fiber/src/mechanics.rs"

MUTATIONS = (
    # the Q equation's right side (engine)
    m("E1", "alignment β (T·Q + Q·T), ×1.2", QRHS,
      ("h[p] += params.beta * tq;", "h[p] += 1.2 * params.beta * tq;")),
    m("E2", "alignment -2β S_B:T, ×1.2", STEPPER,
      ("*v += beta * tv;", "*v += 1.2 * beta * tv;")),
    m("E3", "closure terms -2 S_B:(E + βT), ×1.2", QRHS,
      ("- 2.0 * sc[p]", "- 2.4 * sc[p]")),
    m("E4", "rotational diffusion 6 D_R, ×1.2", QRHS,
      ("6.0 * params.d_r", "7.2 * params.d_r")),
    m("E5", "rotational relaxation target I/3 → 0.3 I", QRHS,
      ("let iso = if i == j { 1.0 / 3.0 } else { 0.0 };", "let iso = if i == j { 0.3 } else { 0.0 };")),
    m("E6", "flow terms ∇u·Q + Q·∇uᵀ, ×1.2", QRHS,
      ("v += gik[k][p] * qkj[k][p] + qik[k][p] * gjk[k][p];", "v += 1.2 * (gik[k][p] * qkj[k][p] + qik[k][p] * gjk[k][p]);")),
    m("E7", "advection -u·∇Q, ×1.2", QRHS,
      ("(-ac[p] - 2.0", "(-1.2 * ac[p] - 2.0")),
    m("E8", "translational diffusion κ = D_T Δt, ×1.2", "crates/engine/src/assemble.rs",
      ("let kappa = params.d_t * dt;", "let kappa = 1.2 * params.d_t * dt;")),
    # active stress
    m("E9", "active stress σ_a ∇·Q, periodic (spectral path), ×1.2", DOMAIN,
      ("let factor = sigma_a * solver.grid().size() as f64;", "let factor = 1.2 * sigma_a * solver.grid().size() as f64;")),
    m("E10", "active stress σ_a ∇·(χQ), real-space path (sphere; first periodic step), ×1.2", STEPPER,
      ("force.par_iter_mut().for_each(|v| *v *= sigma_a);", "force.par_iter_mut().for_each(|v| *v *= 1.2 * sigma_a);")),
    m("E11", "active stress outside the sphere not masked", STEPPER,
      ("mask(&s.q, inside, &mut s.masked);\n                            &s.masked", "let _ = inside;\n                            &s.q")),
    # anchoring and the exterior
    m("E12", "anchoring normal part ν nn, ×1.2", DOMAIN,
      ("nu * nn + 0.5 * (1.0 - nu) * (delta - nn)", "1.2 * nu * nn + 0.5 * (1.0 - nu) * (delta - nn)")),
    m("E13", "anchoring tangential part (1 - ν)/2 (I - nn), ×1.2", DOMAIN,
      ("nu * nn + 0.5 * (1.0 - nu) * (delta - nn)", "nu * nn + 0.6 * (1.0 - nu) * (delta - nn)")),
    m("E14", "exterior right side not reset to the anchoring", DOMAIN,
      ("if !self.inside[p] {\n                    hc[p] = ext[p];", "if !self.inside[p] && ext[p].is_nan() {\n                    hc[p] = ext[p];")),
    # the fiber's coupling (engine)
    m("E15", "tangent field prefactor π r_h², ×1.2", LAGR,
      ("tau_scale: std::f64::consts::PI * r_h * r_h,", "tau_scale: 1.2 * std::f64::consts::PI * r_h * r_h,")),
    m("E16", "tensor tangent field T = π r_h² S[τ̂τ̂ Δs], ×1.2", LAGR,
      ("self.values[6 * s + c] = w * t[i] * t[j];", "self.values[6 * s + c] = 1.2 * w * t[i] * t[j];")),
    m("E17", "fiber force on the fluid S[F], ×1.2", LAGR,
      ("        self.evaluate(q)?;\n        Ok(self.mover.spreader()", "        self.evaluate(q)?;\n        self.forces.iter_mut().for_each(|f| *f *= 1.2);\n        Ok(self.mover.spreader()")),
    m("E18", "Lagrangian velocity dX/dt = S*[u], ×1.2", LAGR,
      ("*x += dt * v;", "*x += 1.2 * dt * v;")),
    # fiber mechanics (energy and force changed together: a consistent but wrong model)
    m("F1", "stretching modulus K in energy and force, ×1.2", MECH,
      ("let s = k * (l - 1.0);", "let s = 1.2 * k * (l - 1.0);"),
      ("energy.stretching *= 0.5 * k * ds;", "energy.stretching *= 0.6 * k * ds;")),
    m("F2", "bending modulus E in energy and force, ×1.2", MECH,
      ("energy.bending *= p.e / (2.0 * ds * ds * ds);", "energy.bending *= 1.2 * p.e / (2.0 * ds * ds * ds);"),
      ("let eb = p.e / (p.ds * p.ds * p.ds);", "let eb = 1.2 * p.e / (p.ds * p.ds * p.ds);")),
    m("F3", "alignment energy -(β/2) Q:τ̂τ̂ and force, ×1.2", MECH,
      ("let w = beta / l;", "let w = 1.2 * beta / l;"),
      ("energy.alignment *= -0.5 * beta * ds;", "energy.alignment *= -0.6 * beta * ds;")),
    # grid operators and solvers
    m("G1", "Stokes symbol 1/λ, ×1.05", "crates/grid/src/stokes.rs",
      ("if lam == 0.0 { 0.0 } else { 1.0 / lam }", "if lam == 0.0 { 0.0 } else { 1.05 / lam }")),
    m("G2", "Helmholtz symbol 1 + κλ → 1 + 1.05 κλ", "crates/grid/src/helmholtz.rs",
      ("scale / (1.0 + kappa * sym.neg_laplacian(i, j, k))", "scale / (1.0 + 1.05 * kappa * sym.neg_laplacian(i, j, k))")),
    m("G3", "velocity gradient, off-diagonal stencil, ×1.05", "crates/grid/src/operators.rs",
      ("let w = 1.0 / (4.0 * h);\n                vec![", "let w = 1.05 / (4.0 * h);\n                vec![")),
    m("G4", "advection stencil, ×1.05", "crates/grid/src/operators.rs",
      ("let w = 0.5 / (2.0 * grid.h());", "let w = 0.525 / (2.0 * grid.h());")),
    # immersed boundary
    m("I1", "spreading weights, ×1.05", "crates/ib/src/spreader/spreading.rs",
      ("let scale = self.grid.h().powi(-3);", "let scale = 1.05 * self.grid.h().powi(-3);")),
    m("I2", "6-point kernel parameter K, +1%", "crates/ib/src/kernels/bkp6.rs",
      ("pub const K: f64 = 59.0 / 60.0 - 0.269_258_240_356_725_2;", "pub const K: f64 = 1.01 * (59.0 / 60.0 - 0.269_258_240_356_725_2);")),
    # closure
    m("C1", "closure contraction, off-diagonal eigenframe terms, ×1.05", "crates/closure/src/closure/point.rs",
      ("let b01 = s[0][1] * 2.0 * a01;", "let b01 = s[0][1] * 2.1 * a01;")),
    # Python: scene-derived physics
    m("P1", "fiber length from φ = π r_h² L / (4π/3), ×1.2", "python/activefiber/fiber.py",
      ("return phi * (4.0 * math.pi * radius**3 / 3.0) / (math.pi * r_h**2)",
       "return 1.2 * phi * (4.0 * math.pi * radius**3 / 3.0) / (math.pi * r_h**2)")),
    m("P2", "hydrodynamic radius: Hasimoto's periodic correction, ×1.2", "python/activefiber/ib.py",
      ("HASIMOTO = (2.837297, 4.18879)", "HASIMOTO = (1.2 * 2.837297, 4.18879)")),
)

# physics test files first, so a killed mutation stops early
PYTEST_ORDER = ("test_coupling.py", "test_stability.py", "test_simulation.py", "test_fiber.py", "test_ib.py",
                "test_grid.py", "test_sphere.py", "test_closure.py")


def sh(cmd, cwd, env, timeout):
    t0 = time.perf_counter()
    try:
        p = subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout)
        out, code = p.stdout + p.stderr, p.returncode
    except subprocess.TimeoutExpired as e:
        out, code = (e.stdout or b"").decode() if isinstance(e.stdout, bytes) else (e.stdout or ""), "timeout"
    return code, out, time.perf_counter() - t0


def first_cargo_failure(out: str) -> str:
    """The failing tests of the first failing test binary (cargo stops there), comma-separated."""
    hits = re.findall(r"^---- (\S+) stdout ----", out, re.M) or re.findall(r"^test (\S+) \.\.\. FAILED", out, re.M)
    if hits:
        return ", ".join(sorted(set(hits)))
    if "error[" in out or "could not compile" in out:
        return "(does not compile)"
    return "(cargo test failed)"


def first_pytest_failure(out: str) -> str:
    hit = re.search(r"^(?:FAILED|ERROR) (\S+)", out, re.M)
    return hit.group(1) if hit else "(pytest failed)"


class Scratch:
    """A copy of the work tree with its own target directory and extension build."""

    def __init__(self, root: Path):
        self.root = root
        # the extension was last built from mutated Rust code: rebuild before a pytest stage
        # that runs on the unmutated engine (a Python mutation)
        self.extension_mutated = True
        self.src = root / "src"
        self.env = dict(os.environ, CARGO_TARGET_DIR=str(root / "target"), PYTHONPATH=str(self.src / "python"),
                        PYTHONDONTWRITEBYTECODE="1")

    def sync(self):
        """Copy the work tree's files whose content differs (with a fresh modification time:
        Cargo decides what to rebuild by modification times, and a copy that kept the work
        tree's older time would leave a mutated build in place)."""
        skip = {"target", ".venv", ".git", "__pycache__"}
        for path in REPO.rglob("*"):
            rel = path.relative_to(REPO)
            if path.is_dir() or skip & set(rel.parts) or path.suffix in (".so", ".h5"):
                continue
            dst = self.src / rel
            data = path.read_bytes()
            if not dst.exists() or dst.read_bytes() != data:
                dst.parent.mkdir(parents=True, exist_ok=True)
                dst.write_bytes(data)

    def cargo_test(self):
        return sh(["cargo", "test", "--workspace", "--quiet"], self.src, self.env, 3600)

    def build_extension(self):
        code, out, secs = sh(["cargo", "build", "--profile", "mutants", "-p", "activefiber-py", "--features",
                              "extension-module", "--quiet"], self.src, self.env, 3600)
        if code == 0:
            ext = sysconfig.get_config_var("EXT_SUFFIX")
            shutil.copy(self.root / "target" / "mutants" / "lib_engine.so", self.src / "python" / "activefiber" / f"_engine{ext}")
        return code, out, secs

    def pytest(self):
        tests = self.src / "tests"
        first = [str(tests / f) for f in PYTEST_ORDER if (tests / f).exists()]
        rest = sorted(str(p) for p in tests.glob("test_*.py") if p.name not in PYTEST_ORDER)
        return sh([sys.executable, "-m", "pytest", "-x", "-q", "-p", "no:cacheprovider", *first, *rest],
                  self.src, self.env, 3600)


def mutated(src: Path, mut: Mutation) -> tuple[str, str]:
    """(original, mutated) text of the mutation's file; exits if an edit no longer matches."""
    text = original = (src / mut.path).read_text()
    for old, new in mut.edits:
        count = text.count(old)
        if count != 1:
            raise SystemExit(f"{mut.id}: {mut.path} holds {count} copies of {old!r}; the list is out of date")
        text = text.replace(old, new)
    return original, text


def apply(src: Path, mut: Mutation) -> str:
    original, text = mutated(src, mut)
    (src / mut.path).write_text(text)
    return original


def run_one(scratch: Scratch, mut: Mutation) -> tuple[str, str, float]:
    """(stage that killed it or 'SURVIVED', first failing test, seconds)."""
    original = apply(scratch.src, mut)
    t0 = time.perf_counter()
    try:
        if mut.rust:
            code, out, _ = scratch.cargo_test()
            if code != 0:
                return "cargo test", first_cargo_failure(out), time.perf_counter() - t0
            scratch.extension_mutated = True
            code, out, _ = scratch.build_extension()
            if code != 0:
                return "build", "(extension does not build)", time.perf_counter() - t0
        elif scratch.extension_mutated:  # a Python mutation: the engine must be the unmutated one
            code, out, _ = scratch.build_extension()
            if code != 0:
                raise SystemExit(f"the unmutated extension does not build:\n{out[-3000:]}")
            scratch.extension_mutated = False
        code, out, _ = scratch.pytest()
        if code != 0:
            return "pytest", first_pytest_failure(out), time.perf_counter() - t0
        return "SURVIVED", "", time.perf_counter() - t0
    finally:
        (scratch.src / mut.path).write_text(original)


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--only", nargs="+", help="mutation ids")
    p.add_argument("--list", action="store_true", help="print the mutations and exit")
    p.add_argument("--scratch", type=Path, default=Path(tempfile.gettempdir()) / "activefiber-mutants")
    p.add_argument("--no-write", action="store_true", help="print the table only")
    args = p.parse_args(argv)
    chosen = [mu for mu in MUTATIONS if not args.only or mu.id in args.only]
    if args.list:
        for mu in chosen:
            print(f"{mu.id:4s} {mu.term}  ({mu.path})")
        return 0
    for mu in chosen:  # every edit must match the current source before anything runs
        mutated(REPO, mu)
    scratch = Scratch(args.scratch)
    scratch.sync()
    t0 = time.perf_counter()
    for stage in (scratch.cargo_test, scratch.build_extension, scratch.pytest):
        code, out, secs = stage()
        if code != 0:
            raise SystemExit(f"the unmutated suite fails in {stage.__name__} ({secs:.0f} s):\n{out[-3000:]}")
    baseline = time.perf_counter() - t0
    scratch.extension_mutated = False
    rows = []
    for mu in chosen:
        stage, test, secs = run_one(scratch, mu)
        rows.append((mu, stage, test, secs))
        print(f"{mu.id:4s} {stage:10s} {secs:6.0f} s  {mu.term}  {test}", flush=True)
    # leave the scratch extension unmutated for the next run
    if any(mu.rust for mu in chosen):
        scratch.build_extension()
    results = RESULTS_JSON
    merged = json.loads(results.read_text()) if results.exists() else {}
    for mu, stage, test, secs in rows:
        merged[mu.id] = {"stage": stage, "test": test, "seconds": round(secs)}
    if not args.no_write:
        results.write_text(json.dumps(merged, indent=1) + "\n")
    text = render(merged, baseline)
    if not args.no_write:
        write("mutations", text)
    else:
        print(text)
    return 1 if any(merged.get(mu.id, {}).get("stage") == "SURVIVED" for mu in chosen) else 0


def render(merged: dict, baseline: float) -> str:
    """The table of every mutation of the list with a recorded result (ids not run are listed)."""
    rows = [(mu, merged.get(mu.id)) for mu in MUTATIONS]
    done = [r for r in rows if r[1]]
    survived = [r for r in done if r[1]["stage"] == "SURVIVED"]
    lines = [header("Mutations of the model's physics terms", "Each row: one term changed in a scratch copy, "
                    "then `cargo test --workspace` (Rust mutations; the failing tests of the first failing test "
                    "binary are listed) and, if no Rust test failed, `pytest -x` until its first failing test "
                    "(`python benchmarks/mutations.py`; rows of a partial rerun are merged from "
                    "`mutations.json`). Seconds include the incremental builds."), "",
             f"Last baseline (unmutated: cargo test, extension build, pytest): {baseline:.0f} s. "
             f"{len(done)} of {len(rows)} mutations run: {len(done) - len(survived)} killed, {len(survived)} survived.", "",
             "| id | term changed | file | killed by | failing tests | s |", "|---|---|---|---|---|---:|"]
    for mu, r in rows:
        if not r:
            lines.append(f"| {mu.id} | {mu.term} | `{mu.path}` | not run | | |")
        elif r["stage"] == "SURVIVED":
            lines.append(f"| {mu.id} | {mu.term} | `{mu.path}` | **SURVIVED** | | {r['seconds']} |")
        else:
            lines.append(f"| {mu.id} | {mu.term} | `{mu.path}` | {r['stage']} | `{r['test']}` | {r['seconds']} |")
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    sys.exit(main())
