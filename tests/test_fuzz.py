"""Hostile input: hundreds of malformed scenes and API calls, each answered by a clear error.

Each batch runs in a subprocess, so an abort (a Rust allocation failure, a panic that escapes,
a segfault) fails the test with the process's exit code instead of killing pytest; a hang fails
it by the timeout. Inside, every case must either succeed or raise one of the documented
exceptions (`SceneError`/`ValueError` for bad input, `MemoryError` for requests the machine cannot
hold, `TypeError` for arguments of the wrong kind, `NumericalError` for coincident fiber points),
with a message.
The cases are drawn from a fixed seed: the same cases on every run.
"""

import json
import subprocess
import sys
import textwrap

SCENES = textwrap.dedent(r'''
    import json, math, random, sys
    from activefiber import Scene
    from activefiber.errors import SceneError
    from activefiber.scene import SECTIONS
    import dataclasses

    rng = random.Random(2026)
    HOSTILE = [0, -1, 1e-300, 1e308, -1e308, float("nan"), float("inf"), 10**30, "", "x" * 10000,
               [], {}, [1, 2], True, None, 3.5, 2**63, -2**63, 1e-6, 1e6]
    fields = [(s, f.name) for s, cls in SECTIONS.items() for f in dataclasses.fields(cls)]
    out = {"cases": 0, "refused": 0, "valid": 0, "bad": []}
    for case in range(300):
        data = {}
        for _ in range(rng.randint(1, 4)):
            s, name = rng.choice(fields)
            value = rng.choice(HOSTILE)
            data.setdefault(s, {})[name] = value
        if rng.random() < 0.1:
            data[rng.choice(["nope", "domain"])] = rng.choice(HOSTILE)
        out["cases"] += 1
        try:
            Scene.from_dict(json.loads(json.dumps(data, default=str)) if rng.random() < 0.5 else data)
            out["valid"] += 1
        except SceneError as e:
            # every problem names a field (or is the scene-wide "nothing to simulate")
            msg = str(e)
            if "problem(s) in the scene" not in msg:
                out["bad"].append((repr(data)[:200], msg[:200]))
            out["refused"] += 1
        except Exception as e:
            out["bad"].append((repr(data)[:200], f"{type(e).__name__}: {str(e)[:200]}"))
    print(json.dumps(out))
''')

API = textwrap.dedent(r'''
    import json, random, sys
    import numpy as np
    import activefiber
    from activefiber import closure, fiber
    from activefiber.grid import PeriodicGrid
    from activefiber.ib import Spreader

    rng = random.Random(7)
    grid = PeriodicGrid(16, 1.0)

    def arrays():
        shapes = [(), (0,), (3,), (3, 16, 16), (3, 16, 16, 16), (16, 16, 16), (5, 3), (5, 3, 3),
                  (2, 16, 16, 16), (1, 3), (10**6, 3), (4, 4)]
        shape = rng.choice(shapes)
        kind = rng.choice(["zeros", "nan", "inf", "complex", "int", "object", "f32", "strided", "huge"])
        a = np.zeros(shape)
        if kind == "nan" and a.size:
            a.flat[rng.randrange(a.size)] = np.nan
        elif kind == "inf" and a.size:
            a.flat[rng.randrange(a.size)] = -np.inf
        elif kind == "complex":
            a = a + 1j
        elif kind == "int":
            a = a.astype(np.int64)
        elif kind == "object":
            a = np.array([None] * max(1, a.size), dtype=object)
        elif kind == "f32":
            a = a.astype(np.float32)
        elif kind == "strided" and a.ndim:
            a = np.repeat(a, 2, axis=-1)[..., ::2]
        elif kind == "huge":
            a = a + 1e300
        return a

    calls = [
        lambda: grid.solve_stokes(arrays()),
        lambda: grid.solve_helmholtz(arrays(), rng.choice([0.1, -1.0, float("nan"), 1e308])),
        lambda: Spreader(grid, rng.choice(["center", "faces", "face_x", "edge"]), "bkp6", arrays()),
        lambda: Spreader(grid, "faces", "bkp6", np.zeros((5, 3))).spread(arrays()),
        lambda: Spreader(grid, "center", "bkp6", np.zeros((5, 3))).interpolate(arrays()),
        lambda: closure.contract(arrays(), arrays()),
        lambda: closure.fourth_moment(arrays()),
        lambda: fiber.energy(arrays(), {"E": 1e-4, "K": 10.0, "beta": 0.0, "ds": 0.1}),
        lambda: fiber.forces(arrays(), {"E": rng.choice([1e-4, -1.0, float("nan")]), "K": 1.0, "beta": 0.0, "ds": 0.1}),
        lambda: fiber.random_conformation(rng.choice([0, 1, 2, 10**12, -5, 2.5]), rng.choice([0.05, 0.0, -1.0, float("nan")])),
        lambda: fiber.tangents(arrays()),
        lambda: fiber.stretch(arrays(), rng.choice([0.1, 0.0, float("inf")])),
        lambda: PeriodicGrid(rng.choice([0, 7, 16, 10**6, -16]), rng.choice([1.0, 0.0, float("nan"), -1.0])).nodes("center"),
        lambda: activefiber.set_num_threads(rng.choice([0, -1, 10**6, 2.5, "2", 1])),
    ]
    out = {"cases": 0, "refused": 0, "ok": 0, "bad": []}
    for case in range(240):
        i = rng.randrange(len(calls))
        out["cases"] += 1
        try:
            calls[i]()
            out["ok"] += 1
        except (ValueError, TypeError, MemoryError, activefiber.NumericalError) as e:
            # NumericalError: the documented answer to coincident fiber points
            if not str(e).strip():
                out["bad"].append((i, f"{type(e).__name__} without a message"))
            out["refused"] += 1
        except Exception as e:
            out["bad"].append((i, f"{type(e).__name__}: {str(e)[:200]}"))
    activefiber.set_num_threads(2)
    print(json.dumps(out))
''')


# Public functions the batch above does not call: the grid's own spreading and interpolation,
# the sphere domain, the kernels and radii of ib, the fiber's helpers, the analysis statistics and
# the run-file readers, each with wrong shapes, dtypes, non-finite values and bad sizes.
API_MORE = textwrap.dedent(r'''
    import json, os, random, tempfile
    import numpy as np
    import activefiber
    from activefiber import analysis, fiber, ib, output
    from activefiber.grid import PeriodicGrid, SphereDomain

    rng = random.Random(11)
    grid = PeriodicGrid(16, 4.0)
    tmp = tempfile.mkdtemp()
    with open(os.path.join(tmp, "text.h5"), "w") as f:
        f.write("not a run")
    BAD = [0, -1, 0.0, -2.5, float("nan"), float("inf"), 1e308, 1e-300, 10**12, "x", None]

    def arrays():
        shape = rng.choice([(), (0,), (3,), (0, 3), (5, 3), (5, 4), (50, 3), (3, 16, 16, 16), (16, 16, 16), (2, 5, 3)])
        a = np.zeros(shape) + rng.choice([0.0, 0.3])
        kind = rng.choice(["plain", "nan", "inf", "complex", "int", "f32", "object"])
        if kind == "nan" and a.size:
            a.flat[rng.randrange(a.size)] = np.nan
        elif kind == "inf" and a.size:
            a.flat[rng.randrange(a.size)] = np.inf
        elif kind == "complex":
            a = a + 1j
        elif kind == "int":
            a = a.astype(np.int64)
        elif kind == "f32":
            a = a.astype(np.float32)
        elif kind == "object":
            a = np.array(["a"] * max(1, a.size), dtype=object)
        return a

    kinds = ["center", "faces", "face_x", "edge", ""]
    calls = [
        lambda: grid.spread(arrays(), arrays(), rng.choice(kinds)),
        lambda: grid.interpolate(arrays(), arrays(), rng.choice(kinds)),
        lambda: SphereDomain(grid, rng.choice([1.0] + BAD), rng.choice([1.75] + BAD)),
        lambda: SphereDomain(PeriodicGrid(16, 4.0), 1.0, 1.75, inset=rng.choice(BAD), tikhonov=rng.choice(BAD)),
        lambda: ib.kernel(rng.choice(["bkp6", "peskin4", "", "gauss", 3])),
        lambda: ib.point_force_velocity(grid, arrays(), arrays(), arrays()),
        lambda: ib.hydrodynamic_radius(rng.choice(["bkp6", "nope"])),
        lambda: fiber.sym6(arrays()),
        lambda: fiber.ghost_points(arrays()),
        lambda: fiber.second_differences(arrays(), rng.choice([0.1] + BAD)),
        lambda: fiber.min_nonneighbour_distance(arrays(), rng.choice([0.1] + BAD)),
        lambda: fiber.fiber_length(rng.choice(BAD), rng.choice([0.05] + BAD), rng.choice([1.0] + BAD)),
        lambda: fiber.n_segments(rng.choice([1.0] + BAD), rng.choice([0.1] + BAD)),
        lambda: fiber.euler_time_step_limit(rng.choice(BAD), rng.choice([1.0] + BAD), rng.choice([1e-4] + BAD)),
        lambda: fiber.relax(arrays(), {"E": 1e-4, "K": 1.0, "beta": 0.0, "ds": 0.1}, max_steps=5),
        lambda: analysis.displacement_correlation(arrays(), arrays(), rng.choice([10, 0, -3, 2.5])),
        lambda: analysis.persistence_length(arrays()),
        lambda: analysis.suspension_order(arrays(), "sym6", 0),
        lambda: output.open_run(rng.choice([os.path.join(tmp, "missing.h5"), os.path.join(tmp, "text.h5"), tmp])),
        lambda: output.recover(rng.choice([os.path.join(tmp, "missing.h5"), os.path.join(tmp, "text.h5"), tmp]),
                               os.path.join(tmp, "out.h5")),
    ]
    out = {"cases": 0, "refused": 0, "ok": 0, "bad": []}
    called = set()
    for case in range(300):
        i = rng.randrange(len(calls))
        called.add(i)
        out["cases"] += 1
        try:
            calls[i]()
            out["ok"] += 1
        except (ValueError, TypeError, MemoryError, OSError, activefiber.NumericalError) as e:
            # OSError: a run file that does not exist or is a directory
            if not str(e).strip():
                out["bad"].append((i, f"{type(e).__name__} without a message"))
            out["refused"] += 1
        except Exception as e:
            out["bad"].append((i, f"{type(e).__name__}: {str(e)[:200]}"))
    out["called"] = len(called) == len(calls)
    print(json.dumps(out))
''')


# Scene files as a slip of the hand or a broken tool leaves them: the built-in scenes' text with a
# character deleted, inserted or doubled, a line moved above every header, tables nested
# thousands deep, a value replaced by a hostile one, a file cut short, binary bytes, nothing.
# Each is loaded from a file, as `activefiber run FILE` does.
SCENE_FILES = textwrap.dedent(r'''
    import json, os, random, tempfile
    from activefiber import Scene
    from activefiber.errors import SceneError
    from activefiber.scene import builtin_names
    from importlib import resources

    rng = random.Random(34)
    texts = [resources.files("activefiber").joinpath("scenes", f"{n}.toml").read_text() for n in builtin_names()]
    INSERT = ["[", "]", "=", '"', "{", "}", ".", "\n", "#", "\x00", "é", "'", ",", "0", "-", "e", " "]
    HOSTILE = ["nan", "inf", "-inf", "1e400", "0x10", '"x"', "[]", "{}", "true", "1979-05-27", "9" * 400, '"' + "y" * 5000 + '"']

    def mutate(text):
        kind = rng.randrange(9)
        lines = text.splitlines()
        if kind == 0 and text:
            i = rng.randrange(len(text))
            return text[:i] + text[i + 1:], "delete"
        if kind == 1:
            i = rng.randrange(len(text) + 1)
            return text[:i] + rng.choice(INSERT) + text[i:], "insert"
        if kind == 2 and lines:
            i = rng.randrange(len(lines))
            return "\n".join(lines[:i + 1] + [lines[i]] + lines[i + 1:]), "double"
        if kind == 3:
            fields = [l for l in lines if "=" in l and not l.startswith("#")]
            return (rng.choice(fields) + "\n" + text) if fields else "", "above headers"
        if kind == 4:
            depth = rng.choice([10, 1000, 20000])
            return rng.choice(["[" + ".".join(["t"] * depth) + "]\nx = 1", "a = " + "{b = " * depth + "1" + "}" * depth,
                               "a = " + "[" * depth + "]" * depth]), "nested"
        if kind == 5:
            fields = [i for i, l in enumerate(lines) if "=" in l and not l.startswith("#")]
            if fields:
                i = rng.choice(fields)
                lines[i] = lines[i].split("=")[0] + "= " + rng.choice(HOSTILE)
            return "\n".join(lines), "hostile value"
        if kind == 6:
            return text[: rng.randrange(len(text) + 1)], "cut"
        if kind == 7:
            return bytes(rng.randrange(256) for _ in range(rng.randrange(1, 300))), "binary"
        return rng.choice(["", "\n", "# nothing\n", 'name = "x"\n']), "empty"

    tmp = tempfile.mkdtemp()
    out = {"cases": 0, "refused": 0, "valid": 0, "bad": [], "kinds": {}}
    for case in range(300):
        text, kind = mutate(rng.choice(texts))
        path = os.path.join(tmp, f"case{case}.toml")
        with open(path, "wb") as f:
            f.write(text if isinstance(text, bytes) else text.encode("utf-8", "surrogatepass"))
        out["cases"] += 1
        out["kinds"][kind] = out["kinds"].get(kind, 0) + 1
        try:
            Scene.load(path)
            out["valid"] += 1
        except SceneError as e:
            out["refused"] += 1
            msg = str(e)
            unnamed = [p for p in e.problems if p[0] is None and "nothing to simulate" not in p[2]]
            if "problem(s) in the scene" not in msg or unnamed or len(msg) > 20000:
                out["bad"].append((kind, msg[:300]))
        except Exception as e:
            out["bad"].append((kind, f"{type(e).__name__}: {str(e)[:200]}"))
    print(json.dumps(out))
''')


def run_batch(code):
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, f"the batch process died (exit {p.returncode}): {p.stderr[-2000:]}"
    return json.loads(p.stdout.strip().splitlines()[-1])


def test_300_malformed_scenes_are_each_refused_with_a_scene_error_or_accepted():
    out = run_batch(SCENES)
    assert out["cases"] == 300 and out["bad"] == [], out["bad"][:5]
    assert out["refused"] > 200  # the draw is hostile: nearly every case has a bad field


def test_240_malformed_api_calls_each_raise_a_documented_error_or_succeed():
    out = run_batch(API)
    assert out["cases"] == 240 and out["bad"] == [], out["bad"][:5]
    assert out["refused"] > 120


def test_300_malformed_calls_of_the_other_public_functions_each_raise_a_documented_error_or_succeed():
    out = run_batch(API_MORE)
    assert out["cases"] == 300 and out["called"] and out["bad"] == [], out["bad"][:5]
    assert out["refused"] > 150


def test_300_mutated_scene_files_are_each_refused_naming_the_file_or_a_field_or_accepted():
    out = run_batch(SCENE_FILES)
    assert out["cases"] == 300 and out["bad"] == [], out["bad"][:5]
    assert len(out["kinds"]) == 9 and out["refused"] > 100, out
