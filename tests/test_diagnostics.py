"""The per-frame diagnostics: the engine computes them (``_engine.DIAGNOSTICS`` names them once),
the run file holds exactly the scene's groups, the docs list exactly those names, and each value
written equals its recomputation from the same frame's stored state."""

import re
from pathlib import Path

import numpy as np
import pytest

from activefiber import Scene, Simulation, _engine, fiber as fib, open_run
from activefiber.grid import PeriodicGrid
from activefiber.ib import Spreader
from activefiber.simulation import DIAGNOSTIC_GROUPS, DIAGNOSTICS_WALL

DOCS = Path(__file__).resolve().parents[1] / "docs" / "output.md"


def test_the_output_docs_list_exactly_the_diagnostics():
    row = next(line for line in DOCS.read_text().splitlines() if line.startswith("| `/diagnostics/<name>`"))
    documented = {w for w in re.findall(r"`([^`]+)`", row.split("|")[3]) if re.fullmatch(r"[a-z_]+", w)}
    names = {n for names in DIAGNOSTIC_GROUPS.values() for n in names} | set(DIAGNOSTICS_WALL)
    assert documented == names, (documented - names, names - documented)
    assert set(DIAGNOSTIC_GROUPS) == {"always", "fiber", "suspension", "constraint", "adaptive"}


def scene(tmp_path, domain, **sections):
    data = Scene.builtin("periodic-suspension" if domain == "periodic" else "quickstart").to_dict()
    data["domain"].update({"n": 16} if domain == "periodic" else {"n": 16, "length": 4.0})
    data["fiber"].update(enabled=True, relax_steps=20, **({"length": 3.0} if domain == "periodic" else {}))
    data["suspension"].update(beta=0.2)
    data["time"].update(steps=6, t_end=0.0)
    data["output"].update(path=str(tmp_path / f"{domain}.h5"), every=2, checkpoint_every=6, fields="full")
    for section, values in sections.items():
        data[section].update(values)
    return Scene.from_dict(data)


@pytest.mark.parametrize("domain, sections", [("periodic", {"suspension": {"beta": 0.2, "sigma_b": 0.3}}),
                                              ("sphere", {"time": {"adaptive": True, "adaptive_levels": 2}})])
def test_every_diagnostic_written_equals_its_recomputation_from_the_frame(tmp_path, domain, sections):
    sc = scene(tmp_path, domain, **sections)
    sim = Simulation(sc, cache_dir=tmp_path / "cache")
    sim.run()
    inside = sim.inside if sim.inside is not None else np.ones((16,) * 3, bool)
    d = sc.domain
    grid = PeriodicGrid(d.n, d.length)
    params = fib.FiberParams(E=sc.fiber.E, K=sc.fiber.K, beta=sc.suspension.beta, ds=sc.fiber.ds_over_h * d.h)
    with open_run(sim.path) as run:
        expected_groups = ["always", "fiber", "suspension"] + (["constraint"] if domain == "periodic" else ["adaptive"])
        names = {n for g in expected_groups for n in DIAGNOSTIC_GROUPS[g]} | set(DIAGNOSTICS_WALL)
        assert set(run.names("diagnostics")) == names
        assert run.frames == 4
        for i in range(run.frames):
            q, u, x = run.field("Q")[i], run.field("u")[i], run.fiber[i]
            value = {name: run.diagnostic(name)[i] for name in names}
            # the suspension's order over the fluid, from NumPy's eigenvalues of the frame's Q
            full = np.moveaxis(q[[0, 1, 2, 1, 3, 4, 2, 4, 5]].reshape(3, 3, *q.shape[1:]), (0, 1), (-2, -1))
            s = 0.5 * (3 * np.linalg.eigvalsh(full)[..., -1] - 1)
            assert value["order_mean"] == pytest.approx(s[inside].mean(), abs=1e-12)
            assert value["order_max"] == pytest.approx(s[inside].max(), abs=1e-12)
            assert value["max_u"] == np.abs(u).max()
            # the fiber's stretch from its points, and its energy from the frame's X and Q
            stretch = np.linalg.norm(np.diff(x, axis=0), axis=1) / params.ds - 1
            for name, v in (("stretch_max", stretch.max()), ("stretch_min", stretch.min()), ("stretch_mean", stretch.mean())):
                assert value[name] == pytest.approx(v, abs=1e-12), name
            mid = np.ascontiguousarray(0.5 * (x[1:] + x[:-1]))
            q_mid = Spreader(grid, "center", d.kernel, mid).interpolate(np.ascontiguousarray(q))
            parts = fib.energy(x, params, np.ascontiguousarray(q_mid), parts=True)
            stretching = 0.5 * params.K * np.sum(stretch**2) * params.ds
            assert value["fiber_stretching"] == pytest.approx(stretching, rel=1e-10)
            for part in ("bending", "stretching", "alignment"):
                assert value[f"fiber_{part}"] == pytest.approx(parts[part], rel=1e-10, abs=1e-15), part
            assert value["fiber_energy"] == pytest.approx(sum(parts.values()), rel=1e-10)
            assert abs(value["fiber_alignment"]) > 0  # β = 0.2: the alignment term is there
        if domain == "sphere":
            dt = run.diagnostic("dt")
            assert np.all((dt > 0) & (run.diagnostic("dt_min") <= dt + 1e-15))
        else:
            assert np.all(run.diagnostic("flow_iterations")[1:] >= 3)  # three steps per frame, at least one solve each
