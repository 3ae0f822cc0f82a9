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


def flip_bit(path, dataset, row):
    """Flip one bit in the middle of the chunk holding ``row`` of ``dataset`` (found by plain
    h5py), as a failing disk or a bad copy would; returns the chunk's byte range."""
    with h5py.File(path, "r") as f:
        ds = f[dataset]
        info = ds.id.get_chunk_info_by_coord((row,) + (0,) * (ds.ndim - 1))
    data = bytearray(path.read_bytes())
    data[info.byte_offset + info.size // 2] ^= 0x10
    path.write_bytes(bytes(data))
    return info.byte_offset, info.size


def test_every_frame_dataset_and_checkpoint_carries_a_checksum(original):
    with h5py.File(original, "r") as f:
        checkpoint = datasets_below(f["checkpoint"])  # both slots, the carried pieces included
        assert len(checkpoint) > 2 + 2 * 4, [ds.name for ds in checkpoint]
        datasets = list(per_frame_datasets(f).values()) + checkpoint
        assert all(ds.fletcher32 for ds in datasets), [ds.name for ds in datasets if not ds.fletcher32]


def test_a_flipped_bit_is_damage_naming_the_frame_and_recover_keeps_the_frames_that_verify(original, tmp_path):
    bad = tmp_path / "flipped.h5"
    bad.write_bytes(original.read_bytes())
    flip_bit(bad, "fiber/X", 6)
    digest = hashlib.sha256(bad.read_bytes()).hexdigest()
    with open_run(bad) as run:
        assert run.frames == 13  # the metadata is intact: the file opens
        np.testing.assert_array_equal(run.tracers, open_run(original).tracers)  # other data reads
        with pytest.raises(DamagedRunError, match=r"fiber/X frame 6 fails its checksum.*activefiber recover"):
            run.fiber
    out = tmp_path / "recovered.h5"
    survived = recover(bad, out)
    with h5py.File(original, "r") as f:  # the checkpoints the file holds whose frames all verify
        meta = f["checkpoint/meta"][...]
    kept = sorted(int(meta[s, 1]) for s in range(2) if meta[s, 0] == 1 and meta[s, 2] <= 6)
    assert survived.intact == 6 and [ck["step"] for ck in survived.checkpoints] == kept
    with open_run(out) as run:
        assert run.frames == 6
    assert_frames_equal_bitwise(out, original, 6)
    assert hashlib.sha256(bad.read_bytes()).hexdigest() == digest  # the damaged file is never modified


def test_resume_skips_a_checkpoint_that_fails_its_checksum(original, tmp_path):
    bad = tmp_path / "flipped.h5"
    bad.write_bytes(original.read_bytes())
    with h5py.File(original, "r") as f:
        meta = f["checkpoint/meta"][...]
    newest = int(np.argmax(meta[:, 1]))
    flip_bit(bad, f"checkpoint/slot{newest}/q", 0)
    from activefiber.output import RunWriter
    from activefiber._salvage import layout_of

    with h5py.File(original, "r") as f:
        layout, text = layout_of(f), f.attrs["scene"]
    with pytest.warns(UserWarning, match=rf"checkpoint/slot{newest}/q row 0 fails its checksum.*step {int(meta[newest, 1])} is skipped"):
        w = RunWriter(bad, layout, text, "v", resume=True)
    assert w.checkpoint["step"] == int(meta[1 - newest, 1])
    w.close()


def test_a_run_file_rewritten_with_an_older_superblock_reads_and_resumes(original, tmp_path):
    old = tmp_path / "old.h5"
    with h5py.File(original, "r") as src, h5py.File(old, "w", libver="earliest") as dst:
        for key, value in src.attrs.items():
            dst.attrs[key] = value
        for name in src:
            src.copy(src[name], dst, name=name)
    assert old.read_bytes()[8] == 0  # superblock version 0: SWMR writing needs 3
    with open_run(old) as a, open_run(original) as b:
        assert a.frames == b.frames and a.fiber.tobytes() == b.fiber.tobytes()
    truncated = Simulation(scene(old), output=old, resume=True, cache_dir=False)
    truncated.run()
    with open_run(old) as a, open_run(original) as b:
        assert a.frames == 13
        assert a.fiber.tobytes() == b.fiber.tobytes() and a.field("Q_mid").tobytes() == b.field("Q_mid").tobytes()


@pytest.mark.parametrize("damage", ["no format_version", "empty layout"])
def test_files_missing_part_of_the_format_are_refused_by_open_run_resume_and_recover(original, tmp_path, damage):
    from activefiber.output import RunFormatError

    path = tmp_path / "partial.h5"
    if damage == "no format_version":
        path.write_bytes(original.read_bytes())
        with h5py.File(path, "r+") as f:
            del f.attrs["format_version"]
        match = "format_version attribute is missing"
    else:
        with h5py.File(path, "w", libver="latest") as f:
            f.attrs.update(format="activefiber-run", format_version=2, scene=scene(path).to_toml())
            f.create_group("frames")
        match = "lacks frames/step, checkpoint/meta, checkpoint/slot0, checkpoint/slot1, time"
    with pytest.raises(RunFormatError, match=match):
        open_run(path)
    with pytest.raises(RunFormatError, match=match):
        Simulation(scene(path), output=path, resume=True, cache_dir=False).run()
    with pytest.raises(RunFormatError, match=match):
        recover(path, tmp_path / "out.h5")
    p = subprocess.run([sys.executable, "-m", "activefiber", "run", str(tmp_path / "s.toml"), "-o", str(path), "--resume"],
                       capture_output=True, text=True, timeout=120, cwd=tmp_path,
                       input=None) if (tmp_path / "s.toml").write_text(scene(path).to_toml()) else None
    assert p.returncode == 2 and match.split(" ")[0] in p.stderr and "Traceback" not in p.stderr, p.stderr
