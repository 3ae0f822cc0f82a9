"""A cut run file: the error names its intact frames, and `activefiber recover` copies them.

The expectations are computed here from the uncut original (opened by plain h5py), not by the
code under test: a frame survives a cut at byte c if every chunk holding part of its row, in every
per-frame dataset, ends at or before c; a checkpoint survives if its slot is valid, counts no more
frames than survive and all its data ends before c.
"""

import hashlib
import subprocess
import sys

import h5py
import numpy as np
import pytest

from activefiber import Scene, Simulation, open_run
from activefiber.output import DamagedRunError, recover

#: Per-frame groups of the run file (docs/output.md), listed here independently of the package.
PER_FRAME = ("frames", "fiber", "tracers", "fields", "diagnostics", "timings")
#: Wall-clock series: they differ between two runs of the same scene.
CLOCKS = ("timings/", "diagnostics/seconds_per_step")

FRACTIONS = [0.999, 0.95, 0.8, 0.5, 0.05]


def scene(path):
    """A periodic suspension with a fiber and tracers, 13 frames, checkpoints at steps 0, 8, 16, 24."""
    d = Scene.builtin("periodic-suspension").to_dict()
    d["domain"]["n"] = 16
    d["time"].update(steps=24, t_end=0.0, dt=0.002)
    d["fiber"].update(enabled=True, length=3.0, relax_steps=0)
    d["suspension"]["beta"] = 0.2
    d["tracers"]["count"] = 20
    d["output"].update(path=str(path), every=2, checkpoint_every=8, fields="midplane")
    return Scene.from_dict(d)


@pytest.fixture(scope="module")
def original(tmp_path_factory):
    path = tmp_path_factory.mktemp("original") / "run.h5"
    return Simulation(scene(path), cache_dir=False).run()


def per_frame_datasets(f):
    names = ["time"] + [f"{g}/{n}" for g in PER_FRAME if g in f for n in f[g]]
    return {name: f[name] for name in names}


def chunk_ends_by_row(ds):
    """For each row of a chunked dataset, the largest end (offset + size) of a chunk holding
    part of it, by enumerating every stored chunk."""
    ends = np.zeros(ds.shape[0], dtype=np.int64)
    for j in range(ds.id.get_num_chunks()):
        info = ds.id.get_chunk_info(j)
        lo = info.chunk_offset[0]
        hi = min(lo + ds.chunks[0], ds.shape[0])
        ends[lo:hi] = np.maximum(ends[lo:hi], info.byte_offset + info.size)
    return ends


def datasets_below(group):
    """Every dataset below ``group`` (a checkpoint slot keeps the carried pieces in a subgroup)."""
    found = []
    group.visititems(lambda _, obj: found.append(obj) if isinstance(obj, h5py.Dataset) else None)
    return found


def data_end(ds):
    """Where a dataset's data ends in the file (0 for none stored outside its header)."""
    if ds.chunks is None:
        offset = ds.id.get_offset()
        return 0 if offset is None else offset + ds.id.get_storage_size()
    return int(chunk_ends_by_row(ds).max(initial=0))


def expected(original, cut):
    """(frames recorded, frames wholly before byte ``cut``, step of the newest checkpoint that
    survives or None), from the uncut file."""
    with h5py.File(original, "r") as f:
        series = per_frame_datasets(f)
        frames = min(ds.shape[0] for ds in series.values())
        ends = np.max([chunk_ends_by_row(ds)[:frames] for ds in series.values()], axis=0)
        intact = int(np.argmax(ends > cut)) if np.any(ends > cut) else frames
        meta = f["checkpoint/meta"][...]
        surviving = [int(meta[s, 1]) for s in range(2)
                     if meta[s, 0] == 1 and meta[s, 2] <= intact and data_end(f["checkpoint/meta"]) <= cut
                     and all(data_end(ds) <= cut for ds in datasets_below(f[f"checkpoint/slot{s}"]))]
        headers = []
        f.visititems(lambda name, obj: headers.append(h5py.h5o.get_info(obj.id).addr))
        headers_past_cut = max(headers) >= cut
    return frames, intact, max(surviving, default=None), headers_past_cut


def cut_copy(original, tmp_path, fraction):
    data = original.read_bytes()
    cut = tmp_path / f"cut{fraction}.h5"
    cut.write_bytes(data[: int(fraction * len(data))])
    return cut


def assert_frames_equal_bitwise(recovered, original, frames):
    with h5py.File(recovered, "r") as a, h5py.File(original, "r") as b:
        sa, sb = per_frame_datasets(a), per_frame_datasets(b)
        assert sorted(sa) == sorted(sb)
        for name in sa:
            assert sa[name].shape[0] == frames, name
            assert sa[name].dtype == sb[name].dtype, name
            assert sa[name][...].tobytes() == sb[name][:frames].tobytes(), name


@pytest.mark.parametrize("fraction", FRACTIONS)
def test_cut_file_names_its_intact_frames_and_recovers_them_bitwise(original, tmp_path, fraction):
    cut = cut_copy(original, tmp_path, fraction)
    size = cut.stat().st_size
    digest = hashlib.sha256(cut.read_bytes()).hexdigest()
    frames, intact, checkpoint, headers_past_cut = expected(original, size)
    assert intact < frames  # every cut loses something: the test is not vacuous
    with pytest.raises(DamagedRunError) as err:
        open_run(cut)
    message = str(err.value)
    out = tmp_path / "recovered.h5"
    if "metadata is lost" in message:
        assert headers_past_cut and "nothing can be recovered" in message
        with pytest.raises(DamagedRunError, match="nothing can be recovered"):
            recover(cut, out)
        assert not out.exists()
    elif intact == 0 and checkpoint is None:
        assert f"none of its {frames} frames intact" in message
    else:
        what = f"frame 0 intact of {frames}" if intact == 1 else f"frames 0..{intact - 1} intact of {frames}"
        assert what in message and "activefiber recover" in message
        assert (f"checkpoint at step {checkpoint} " in message) if checkpoint is not None \
            else ("no checkpoint survives" in message)
        survived = recover(cut, out)
        assert survived.intact == intact
        with open_run(out) as run:
            assert run.frames == intact
        assert_frames_equal_bitwise(out, original, intact)
    assert hashlib.sha256(cut.read_bytes()).hexdigest() == digest  # the damaged file is never modified


def test_the_cuts_cover_recovery_with_and_without_checkpoint_and_lost_metadata(original):
    size = original.stat().st_size
    cases = {f: expected(original, int(f * size)) for f in FRACTIONS}
    assert cases[0.999][2] is not None  # a checkpoint survives: the resume test below uses it
    assert cases[0.8][1] > 0 and cases[0.8][2] is None  # frames survive, no checkpoint
    assert cases[0.05][1] == 0 and cases[0.05][3]  # metadata past the cut


def test_a_recovered_file_resumes_to_the_uncut_run_bit_for_bit(original, tmp_path):
    cut = cut_copy(original, tmp_path, 0.999)
    out = tmp_path / "recovered.h5"
    survived = recover(cut, out)
    assert survived.checkpoints and survived.checkpoints[-1]["step"] == 16
    Simulation(scene(original), output=out, resume=True, cache_dir=False).run()
    with open_run(out) as a, open_run(original) as b:
        assert a.frames == b.frames == 13
        np.testing.assert_array_equal(a.steps, b.steps)
        for name in sorted(per_frame_datasets(a.f)):
            if not name.startswith(CLOCKS):
                assert a.f[name][...].tobytes() == b.f[name][...].tobytes(), name


def test_recover_command_line_exit_codes_and_messages(original, tmp_path):
    def recover_cli(*args):
        p = subprocess.run([sys.executable, "-m", "activefiber", "recover", *map(str, args)],
                           capture_output=True, text=True, timeout=120)
        return p.returncode, p.stderr.strip()

    cut = cut_copy(original, tmp_path, 0.999)
    code, err = recover_cli(cut, "-o", tmp_path / "r.h5")
    assert code == 0 and "frames 0..11 intact of 13" in err and "--resume" in err, err
    code, err = recover_cli(cut, "-o", tmp_path / "r.h5")
    assert code == 2 and "exists" in err and "--overwrite" in err and len(err.splitlines()) == 1, err
    code, err = recover_cli(cut, "-o", cut)
    assert code == 2 and "never modified" in err, err
    code, err = recover_cli(cut_copy(original, tmp_path, 0.05), "-o", tmp_path / "lost.h5")
    assert code == 2 and "nothing can be recovered" in err and len(err.splitlines()) == 1, err
    (tmp_path / "text.h5").write_text("not a run")
    code, err = recover_cli(tmp_path / "text.h5")
    assert code == 2 and "not an activefiber run file" in err, err
    code, err = recover_cli(tmp_path / "missing.h5")
    assert code == 2 and "no such run file" in err, err
